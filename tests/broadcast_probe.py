"""Test helper process: feeds /formation/states to an agent (uav2 of paper_cyclic) and
prints, as JSON, the command it answers for a baseline broadcast and for two variants
in which one other vehicle has moved. Exits 1 if the agent never answers."""

import json
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped

from formation_core.dynamics import hover_state
from formation_interfaces.msg import VehicleStates
from formation_ros import qos
from formation_ros.conversions import vehicle_states

AGENTS = ['uav1', 'uav2', 'uav3']


def main() -> int:
    rclpy.init()
    node = rclpy.create_node('probe')
    answers: dict[int, list[float]] = {}
    node.create_subscription(WrenchStamped, '/uav2/cmd', lambda m: answers.__setitem__(
        round((m.header.stamp.sec * 1e9 + m.header.stamp.nanosec) / 1e7),
        [m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]), qos.STATE)
    pub = node.create_publisher(VehicleStates, '/formation/states', qos.STATE)
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() == 0 or node.count_publishers('/uav2/cmd') == 0:
        if time.monotonic() > deadline:
            return 1
        rclpy.spin_once(node, timeout_sec=0.1)
    base = hover_state(np.array([[1.0, 0.0, 1.0], [0.0, 0.5, 1.0], [0.0, -0.5, 0.9]]))
    variants = {'baseline': base}
    for name, row in (('moved_uav3', 2), ('moved_uav1', 0)):
        moved = base.copy()
        moved[row, 0:2] += (0.7, -0.4)
        variants[name] = moved
    result = {}
    for tick, (name, states) in enumerate(variants.items()):
        pub.publish(vehicle_states(AGENTS, states, np.zeros(3, dtype=np.uint8), tick * 10_000_000))
        deadline = time.monotonic() + 30
        while tick not in answers:
            if time.monotonic() > deadline:
                return 1
            rclpy.spin_once(node, timeout_sec=0.1)
        result[name] = answers[tick]
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
