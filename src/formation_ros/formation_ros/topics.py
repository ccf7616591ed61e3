"""Topic names. Per-vehicle topics are relative, under the namespace ``/<agent>``."""

CLOCK = '/clock'
REFERENCE = '/formation/reference'
EVENTS = '/formation/events'
HEALTH = '/formation/health'
MARKERS = '/formation/markers'
"""visualization_msgs/MarkerArray: vehicles, labels and graph edges for 3D views"""
STATES = '/formation/states'
"""formation_interfaces/VehicleStates: every vehicle's state each tick (the broadcast)"""
SHAPE = '/formation/shape'
"""formation_interfaces/FormationChange: shape changes accepted by the leader node"""

ODOM = 'odom'
"""nav_msgs/Odometry, published by the simulator for each vehicle."""
CMD = 'cmd'
"""geometry_msgs/WrenchStamped: collective thrust (force.z) and body torques."""
CENTROID_INPUT = 'centroid_input'
"""formation_interfaces/CentroidInput injected by the leader node."""


def vehicle_topic(agent: str, name: str) -> str:
    """Absolute name of a per-vehicle topic: ``/<agent>/<name>``."""
    return f'/{agent}/{name}'
