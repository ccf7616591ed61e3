"""Topic names. Per-vehicle topics are relative, under the namespace ``/<agent>``."""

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
