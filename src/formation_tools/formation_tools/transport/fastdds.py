"""The Fast DDS profile of a flight: quick acknowledgement of the samples a node waits on
before it exits, discovery of more than ~30 processes on one host, and (``formation fly
--heartbeat``) quick re-sends of lost samples.

Acknowledgements. A node ends by waiting (bounded) until every subscriber has
acknowledged its publishers' last samples (formation_ros/spin.py), and a Fast DDS reader
acknowledges only when the writer's heartbeat asks: every 3 s by default, or with every
sample once a writer's history is full. The simulator's last sample is the run_complete
event, on a writer whose history (100 events) is never full, so every flight ended with
the simulator waiting out one whole heartbeat period (measured: 3.00 s of its 3.01 s
shutdown, twice). The profile gives the low-rate writers whose samples end a run
(:data:`QUICK_ACK_TOPICS`) a :data:`QUICK_ACK_HEARTBEAT` heartbeat; a writer heartbeats
only while a sample is unacknowledged, so a writer that publishes a few samples a second
costs a few heartbeats a second. The per-tick streams keep Fast DDS's 3 s: at their rate
a short period costs CPU for good (below).

Re-sends. Every stream of the system is reliable, and a reliable Fast DDS writer re-sends
a lost sample only when the reader answers the writer's heartbeat, sent every 3 s by
default: on a lossy wire one lost packet stalls a lockstep tick for up to 3 s, longer
than the simulator's 2 s command timeout (measured: 20 % packet loss between two network
namespaces lost and crashed vehicles with the defaults and held the paper scenario with a
20 ms heartbeat; docs/faults.md). ``--heartbeat SECONDS`` gives every data writer that
period and no NACK response delay, every data reader no heartbeat response delay. It is
not the default: readers acknowledge only when a heartbeat asks, so a writer with a new
sample every tick always has one unacknowledged and heartbeats at that period for good;
on one host that cost CPU for nothing (``bench/bench_heartbeat.py``: 3 agents, 100 ms:
2.26 against 1.32 ms of CPU per tick).

Discovery. With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (what ``formation fly`` uses)
rmw_fastrtps turns multicast off and announces each participant to the unicast discovery
ports of participant ids 0..31 on 127.0.0.1 only (``maxInitialPeersRange = 32``). A
participant whose id is 32 or more is heard by the first 32 (they answer it), but two such
participants never hear each other: in a 32-agent flight (36 participants) the agents that
started last never matched their neighbours (bench/soak.py: 3 of 4 such flights not ready
after 120 s). For such flights the profile adds a UDPv4 transport of a larger range; rmw
adds its own shared-memory and UDP transports after it, so data still goes through shared
memory.

Short-lived participants (``ros2`` verbs, their daemon, ``formation graph``) take their
data over UDP only (:func:`visitor_profile`). Every such process ends without DDS teardown
(formation_ros/spin.py) and the next one takes the same participant id, so the same
shared-memory port name; it finds the old port a zombie and makes a new one, while a
long-lived peer still holds the old mapping. Fast DDS's watchdog notices a dead listener
only when it died waiting or processing a buffer; one that died in between looks alive
for good, the peer keeps filling a port nobody reads, and every later process with that id
never hears that peer (seen once: the CLI daemon matched the simulator's endpoints, over
UDP metatraffic, but never got its ``ros_discovery_info``, so ``ros2 node list`` lacked
``/sim`` for the whole flight). A participant that announces only UDP unicast locators has
no shared-memory port to go stale: its peers send it UDP, which a new process on the same
port simply receives.

The QoS policies ROS sets (history, depth, reliability, durability, ...) still come from
each endpoint's ROS profile: rmw_fastrtps applies them over the XML defaults.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path

from formation_ros import topics
from formation_tools.transport import fastdds_shm
from formation_tools.transport.environment import DISCOVERY_RANGE_ENV

LOSSY_HEARTBEAT = 0.02
"""[s] the heartbeat period measured to hold the paper scenario under 20 % packet loss
(what docs/faults.md and ``--heartbeat`` suggest; Fast DDS's own: 3 s)"""
LOCALHOST_PEERS = 32
"""participant ids rmw_fastrtps_cpp announces to under LOCALHOST (its maxInitialPeersRange)"""
SPARE_PEERS = 32
"""room for the participants that join a flight's domain later (ros2 CLI calls, a daemon,
nodes started by hand from another shell)"""
SHM_HEALTH_CHECK_MS = 10_000
"""[ms] how long a participant waits for a peer's shared-memory port to answer its health
check before it takes the port for a dead one and makes a new one of that name, which the
peer never reads (Fast DDS's default: 1000). With 40 processes starting on two cores some
members got no node names from some peers (test_fastdds's 40-process test: 2 of 5 runs
failed with the default, 9 of 9 passed with this, 2026-12-17, AMD EPYC host)"""
PARAMETER_EVENTS = '/parameter_events'
"""rclpy's topic of every node's parameter changes"""
QUICK_ACK_TOPICS = (topics.EVENTS, topics.HEALTH, topics.SHAPE, topics.GAINS, PARAMETER_EVENTS,
                    topics.CLOCK, topics.MARKERS, topics.TF)
"""writers of a few samples a second at most (events, diagnostics, runtime changes, rclpy's
parameter events, the simulator's clock and display streams), given QUICK_ACK_HEARTBEAT
by name (rmw_fastrtps loads the data writer profile named as a writer's topic)"""
QUICK_ACK_HEARTBEAT = 0.05
"""[s] heartbeat period of the QUICK_ACK_TOPICS writers"""
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
"""the variable Fast DDS 2.x (Jazzy) reads its XML profile from"""
USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML')
"""a user's own Fast DDS configuration: never replaced"""
PROFILE_FILE = 'fastdds_profile.xml'


def user_configuration(env: Mapping[str, str]) -> list[str]:
    """The variables of ``env`` that hold the user's own Fast DDS configuration."""
    return [name for name in USER_PROFILE_ENVS if env.get(name)]


def peers_range(participants: int) -> int:
    """maxInitialPeersRange for ``participants`` processes of a flight plus the spare."""
    return participants + SPARE_PEERS


def needs_peers(participants: int, discovery_range: str) -> bool:
    """Whether a flight of ``participants`` processes needs the larger discovery range (to
    discover itself, and be discovered by a few more joining later)."""
    return discovery_range == 'LOCALHOST' and participants + SPARE_PEERS // 4 > LOCALHOST_PEERS


def _duration(seconds: float) -> str:
    whole = int(seconds)
    return f'<sec>{whole}</sec><nanosec>{round((seconds - whole) * 1e9)}</nanosec>'


def profile_xml(peers: int | None, heartbeat: float | None = None) -> str:
    """The Fast DDS XML profile: given ``heartbeat`` [s], that period for every writer with
    no response delays (else Fast DDS's own); given ``peers``, a participant whose UDPv4
    transport announces to that many participant ids and whose shared-memory transport waits
    SHM_HEALTH_CHECK_MS for a busy peer's port."""
    participant = '' if peers is None else f'''  <transport_descriptors>
    <transport_descriptor>
      <transport_id>formation_udp_many_peers</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>{peers}</maxInitialPeersRange>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>formation_shm_patient</transport_id>
      <type>SHM</type>
      <healthy_check_timeout_ms>{SHM_HEALTH_CHECK_MS}</healthy_check_timeout_ms>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="formation_many_peers" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>formation_shm_patient</transport_id>
        <transport_id>formation_udp_many_peers</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
'''
    endpoints = '''  <data_writer profile_name="formation_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>{period}</heartbeatPeriod>
      <nackResponseDelay>{zero}</nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="formation_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay>{zero}</heartbeatResponseDelay>
    </times>
  </data_reader>
'''.format(period=_duration(heartbeat or 0.0), zero=_duration(0.0)) if heartbeat else ''
    # a named profile replaces the default one for its writer: it keeps --heartbeat's
    # zero NACK response delay, and the shorter of the two periods
    quick = min(QUICK_ACK_HEARTBEAT, heartbeat or QUICK_ACK_HEARTBEAT)
    nack = f'\n      <nackResponseDelay>{_duration(0.0)}</nackResponseDelay>' if heartbeat else ''
    endpoints += ''.join(f'''  <data_writer profile_name="{topic}">
    <times>
      <heartbeatPeriod>{_duration(quick)}</heartbeatPeriod>{nack}
    </times>
  </data_writer>
''' for topic in QUICK_ACK_TOPICS)
    what = [f'the last samples of {len(QUICK_ACK_TOPICS)} low-rate topics acknowledged within '
            f'{quick * 1e3:g} ms']
    what += [f'reliable streams re-send a lost sample within {heartbeat * 1e3:g} ms'] if heartbeat else []
    what += [] if peers is None else [f'discovery of {peers} participant ids on one host']
    return f'''<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by formation (formation_tools/transport/fastdds.py): {"; ".join(what) or "Fast DDS defaults"} -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
{participant}{endpoints}</profiles>
'''


def configure(participants: int, discovery_range: str, run_dir: Path, env: dict[str, str],
              heartbeat: float | None = None) -> tuple[Path | None, str]:
    """Write the profile into ``run_dir`` and point ``env`` at it (quick acknowledgements;
    more peers and a ``heartbeat`` [s] where the flight needs them); returns (its path or
    None, a warning when the user's own Fast DDS configuration stays in force although the
    flight asks for more). Under the user's own configuration a flight that asks for
    nothing more gets no profile and no warning: it only ends up to 3 s later."""
    peers = peers_range(participants) if needs_peers(participants, discovery_range) else None
    own = user_configuration(os.environ)
    if own and peers is None and heartbeat is None:
        return None, ''
    if own:
        wants = [f'raises the UDPv4 maxInitialPeersRange above {participants} (else processes '
                 f'beyond the {LOCALHOST_PEERS}th on this host will not discover each other under '
                 f'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)'] if peers else []
        wants += [f'sets the {heartbeat * 1e3:g} ms heartbeat asked for'] if heartbeat else []
        return None, f'your {", ".join(own)} stays in force: see that it ' + ' and '.join(wants)
    path = run_dir / PROFILE_FILE
    path.write_text(profile_xml(peers, heartbeat))
    env[PROFILE_ENV] = str(path)
    return path, ''


def visitor_profile_xml(discovery_range: str) -> str:
    """The Fast DDS profile of a short-lived participant: user data over UDP unicast only
    (on 127.0.0.1 under ``LOCALHOST``, any interface otherwise), no shared-memory port."""
    address = '<address>127.0.0.1</address>' if discovery_range == 'LOCALHOST' else ''
    return f'''<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by formation (formation_tools/transport/fastdds.py): a visitor's data over UDP -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="formation_visitor" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4>{address}</udpv4></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
'''


def visitor_profile(env: Mapping[str, str] | None = None) -> Path | None:
    """The profile file a short-lived participant of this environment should load (written
    once per user and discovery range), or None when the user's own Fast DDS configuration
    is in force (``env``: default os.environ)."""
    given: Mapping[str, str] = os.environ if env is None else env
    if user_configuration(given):
        return None
    discovery_range = given.get(DISCOVERY_RANGE_ENV, '') or 'SUBNET'
    directory = Path(tempfile.gettempdir()) / f'formation-fastdds-{os.getuid()}'
    directory.mkdir(mode=0o700, exist_ok=True)
    path = directory / f'visitor-{discovery_range.lower()}.xml'
    text = visitor_profile_xml(discovery_range)
    if not path.is_file() or path.read_text() != text:
        spare = path.with_suffix(f'.{os.getpid()}.tmp')
        spare.write_text(text)
        spare.replace(path)  # atomic: a concurrent reader sees the old or the new file
    return path


@contextmanager
def as_visitor() -> Iterator[None]:
    """Create the participant inside this block to make it a visitor (:func:`visitor_profile`);
    the process's environment is as before afterwards."""
    path = visitor_profile()
    if path is None:
        yield
        return
    os.environ[PROFILE_ENV] = str(path)
    try:
        yield
    finally:
        os.environ.pop(PROFILE_ENV, None)


@dataclass(frozen=True)
class FastDDS:
    """Fast DDS (rmw_fastrtps_cpp) as a :class:`formation_tools.transport.Transport`."""

    rmw: str = 'rmw_fastrtps_cpp'
    configuration_envs: tuple[str, ...] = (PROFILE_ENV,)

    def configure(self, participants: int, discovery_range: str, run_dir: Path, env: dict[str, str],
                  heartbeat: float | None = None) -> tuple[Path | None, str]:
        """The profile of the flight (:func:`configure`)."""
        return configure(participants, discovery_range, run_dir, env, heartbeat)

    def as_visitor(self) -> AbstractContextManager[None]:
        """UDP only (:func:`as_visitor`)."""
        return as_visitor()

    def held(self) -> frozenset[str]:
        """The shared-memory locks this process holds."""
        return fastdds_shm.held_locks()

    def clean_stale(self) -> None:
        """Dead processes' shared-memory files."""
        fastdds_shm.clean_dead()

    def release(self, keep: frozenset[str]) -> None:
        """This process's shared-memory files beyond ``keep``."""
        fastdds_shm.release_own(keep=keep)
