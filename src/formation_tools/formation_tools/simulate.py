"""``formation simulate``: the in-process engine, logged like a distributed run."""

from __future__ import annotations

from pathlib import Path

from formation_core.engine import Engine
from formation_core.scenario import Scenario
from formation_log.writer import RunLogWriter
from formation_ros import qos, topics
from formation_ros.conversions import odometry, reference_pose, wrench
from formation_tools.run_metadata import run_metadata

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'


def simulate(scenario: Scenario, out_dir: Path) -> Path:
    """Run the scenario in process and write ``out_dir/run.mcap``; returns its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / 'run.mcap'
    period = scenario.timing.control_period_ns
    with RunLogWriter(path, scenario.logging.compression, scenario.logging.chunk_size) as log:
        log.add_metadata('formation', run_metadata(scenario, 'simulate'))
        for agent in scenario.agents:
            log.add_topic(topics.vehicle_topic(agent, topics.ODOM), ODOMETRY_TYPE, [qos.STATE])
            log.add_topic(topics.vehicle_topic(agent, topics.CMD), WRENCH_TYPE, [qos.STATE])
        if scenario.reference is not None:
            log.add_topic(topics.REFERENCE, POSE_TYPE, [qos.LATCHED])
        for record in Engine(scenario).run():
            ns = record.tick * period
            for i, agent in enumerate(scenario.agents):
                log.write_message(topics.vehicle_topic(agent, topics.ODOM),
                                  odometry(agent, record.states[i], ns), ns)
                log.write_message(topics.vehicle_topic(agent, topics.CMD),
                                  wrench(agent, record.thrust[i], record.torque[i], ns), ns)
            if record.reference is not None:
                log.write_message(topics.REFERENCE, reference_pose(record.reference[0], ns), ns)
    return path
