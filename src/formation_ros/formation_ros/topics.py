"""Topic names. Per-vehicle topics are relative, under the namespace ``/<agent>``."""

from __future__ import annotations

from typing import TYPE_CHECKING

from formation_core.events import LEADER, agent_node

if TYPE_CHECKING:
    from formation_core.scenario import Scenario

CLOCK = '/clock'
TF = '/tf'
"""tf2_msgs/TFMessage: world -> <agent>/base_link of every vehicle (display rate)"""
REFERENCE = '/formation/reference'
EVENTS = '/formation/events'
HEALTH = '/formation/health'
MARKERS = '/formation/markers'
"""visualization_msgs/MarkerArray: vehicles, labels and graph edges for 3D views"""
STATES = '/formation/states'
"""formation_interfaces/VehicleStates: every vehicle's true state each tick, for the log,
the analysis and the views (no agent listens to it)"""
SHAPE = '/formation/shape'
"""formation_interfaces/FormationChange: shape changes accepted by the leader node"""
GAINS = '/formation/gains'
"""formation_interfaces/GainsChange: gain changes accepted by the leader node (~/set_gains)"""

ODOM = 'odom'
"""nav_msgs/Odometry: the vehicle's own state as its estimator gives it (simulator -> agent)"""
STATUS = 'status'
"""diagnostic_msgs/DiagnosticArray: the vehicle's status (flying, failsafe, crashed), on change"""
MOTORS = 'motors'
"""sensor_msgs/JointState: the vehicle's four rotor speeds [rad/s] as ``velocity`` of joints
rotor1-rotor4, every tick (simulator; ``vehicle.model: rotors`` only)"""
CMD = 'cmd'
"""geometry_msgs/WrenchStamped: collective thrust (force.z) and body torques (agent -> simulator)"""
CONSENSUS = 'consensus'
"""formation_interfaces/ConsensusState: the agent's sample for its out-neighbours and the leader"""
CENTROID_INPUT = 'centroid_input'
"""formation_interfaces/CentroidInput injected by the leader node (leader -> leader agent)"""


def vehicle_topics(rotors: bool) -> tuple[str, ...]:
    """Every per-vehicle topic of a run (relative names); ``rotors``: its vehicle model has rotors."""
    out = (ODOM, CMD, CONSENSUS, STATUS)
    return out + (MOTORS,) if rotors else out


def vehicle_topic(agent: str, name: str) -> str:
    """Absolute name of a per-vehicle topic: ``/<agent>/<name>``."""
    return f'/{agent}/{name}'


def node_name(namespace: str, name: str) -> str:
    """The full name of a node as the ROS graph lists it: ``/<ns>/<name>``, ``/<name>`` in
    the root namespace."""
    return namespace.rstrip('/') + '/' + name


RECORDER = '/recorder'
"""the recorder node's full name"""
LIVE = '/live'
"""the live view's node (formation fly --live)"""


def recorded_topics(scenario: Scenario) -> list[str]:
    """Topics the recorder must have subscribed before the simulator may start (so that it
    records tick 0 of each): ``formation fly`` checks them, and a hand-started simulator
    with a recorder in its params file (``recorded_topics``) waits for them."""
    out = [CLOCK, HEALTH, EVENTS, STATES, MARKERS, TF]
    for agent in scenario.agents:
        out += [vehicle_topic(agent, t) for t in vehicle_topics(scenario.vehicle.has_rotors)]
    if scenario.has_leader_node:
        out += [REFERENCE, vehicle_topic(scenario.leader or '', CENTROID_INPUT)]
    return out


def consensus_subscriptions(scenario: Scenario) -> dict[str, tuple[str, ...]]:
    """Node (full name) -> the agents whose consensus topic it subscribes to: each agent its
    in-neighbours over every topology phase, the leader node (where there is one) the agents
    it observes. The one rule of who hears whom, which ``formation fly`` waits for, ``formation
    graph`` checks and the parameters file hands each node."""
    out = {agent_node(a): scenario.phases.in_neighbours(a) for a in scenario.agents}
    if scenario.has_leader_node:
        out[LEADER] = scenario.leader_listens_to
    return out


def consensus_listeners(scenario: Scenario) -> dict[str, list[str]]:
    """Agent -> full names of the nodes subscribed to its consensus topic
    (:func:`consensus_subscriptions` turned around)."""
    out: dict[str, list[str]] = {a: [] for a in scenario.agents}
    for node, senders in consensus_subscriptions(scenario).items():
        for sender in senders:
            out[sender].append(node)
    return out
