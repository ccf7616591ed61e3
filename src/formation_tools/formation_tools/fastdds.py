"""Discovery of many processes on one host: a Fast DDS profile for flights of more than ~30.

With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (what ``formation fly`` uses) rmw_fastrtps
turns multicast off and announces each participant to the unicast discovery ports of
participant ids 0..31 on 127.0.0.1 only (``maxInitialPeersRange = 32``). A participant
whose id is 32 or more is heard by the first 32 (they answer it), but two such
participants never hear each other: in a 32-agent flight (36 participants) the agents
that started last never matched their neighbours (bench/soak.py: 3 of 4 such flights
not ready after 120 s). A profile with a UDPv4 transport of a larger range makes every
participant announce itself to enough ports; rmw adds its own shared-memory and UDP
transports after it, so data still goes through shared memory.
"""

from __future__ import annotations

import os
from pathlib import Path

LOCALHOST_PEERS = 32
"""participant ids rmw_fastrtps_cpp announces to under LOCALHOST (its maxInitialPeersRange)"""
SPARE_PEERS = 32
"""room for the participants that join a flight's domain later (ros2 CLI calls, a daemon,
nodes started by hand from another shell)"""
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'
"""the variable Fast DDS 2.x (Jazzy) reads its XML profile from"""
USER_PROFILE_ENVS = (PROFILE_ENV, 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML')
"""a user's own Fast DDS configuration: never replaced"""
PROFILE_FILE = 'fastdds_profile.xml'


def peers_range(participants: int) -> int:
    """maxInitialPeersRange for ``participants`` processes of a flight plus the spare."""
    return participants + SPARE_PEERS


def needs_profile(participants: int, discovery_range: str) -> bool:
    """Whether a flight of ``participants`` processes needs the profile to discover itself
    (and be discovered by a few more joining later)."""
    return discovery_range == 'LOCALHOST' and participants + SPARE_PEERS // 4 > LOCALHOST_PEERS


def profile_xml(peers: int) -> str:
    """The Fast DDS XML profile: the default participant gets a UDPv4 transport announcing
    to ``peers`` participant ids."""
    return f'''<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by formation fly: discovery of more than {LOCALHOST_PEERS} processes on one host
     under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (formation_tools/discovery.py) -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>formation_udp_many_peers</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>{peers}</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="formation_many_peers" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>formation_udp_many_peers</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
'''


def configure(participants: int, discovery_range: str, run_dir: Path,
              env: dict[str, str]) -> tuple[Path | None, str]:
    """Write the profile into ``run_dir`` and point ``env`` at it when a flight needs it;
    returns (its path or None, a warning when the user's own Fast DDS configuration stays
    in place although the flight needs more than it may give)."""
    if not needs_profile(participants, discovery_range):
        return None, ''
    own = [name for name in USER_PROFILE_ENVS if os.environ.get(name)]
    if own:
        return None, (f'{participants} processes on one host with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: '
                      f'your {", ".join(own)} stays in force; unless it raises the UDPv4 '
                      f'maxInitialPeersRange above {participants}, processes beyond the '
                      f'{LOCALHOST_PEERS}th will not discover each other')
    path = run_dir / PROFILE_FILE
    path.write_text(profile_xml(peers_range(participants)))
    env[PROFILE_ENV] = str(path)
    return path, ''
