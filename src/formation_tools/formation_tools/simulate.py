"""``formation simulate``: the in-process engine, logged like a distributed run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formation_core.engine import Engine
from formation_core.scenario import Scenario
from formation_core.tracking import centroid_reference
from formation_log.writer import RunLogWriter
from formation_ros import qos, topics
from formation_ros.conversions import (centroid_message, odometry, reference_pose,
                                       vehicle_states, wrench)
from formation_tools.run_metadata import run_metadata

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
STATES_TYPE = 'formation_interfaces/msg/VehicleStates'
CENTROID_TYPE = 'formation_interfaces/msg/CentroidInput'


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
        log.add_topic(topics.STATES, STATES_TYPE, [qos.STATE])
        status = np.zeros(scenario.n_agents, dtype=np.uint8)
        leader_input = None
        if scenario.leader is not None and scenario.reference is not None:
            leader_input = topics.vehicle_topic(scenario.leader, topics.CENTROID_INPUT)
            log.add_topic(topics.REFERENCE, POSE_TYPE, [qos.LATCHED])
            log.add_topic(leader_input, CENTROID_TYPE, [qos.STATE])
        mode = scenario.tracking.mode
        dt = scenario.timing.control_dt
        for record in Engine(scenario).run():
            ns = record.tick * period
            for i, agent in enumerate(scenario.agents):
                log.write_message(topics.vehicle_topic(agent, topics.ODOM),
                                  odometry(agent, record.states[i], ns), ns)
                log.write_message(topics.vehicle_topic(agent, topics.CMD),
                                  wrench(agent, record.thrust[i], record.torque[i], ns), ns)
            log.write_message(topics.STATES, vehicle_states(list(scenario.agents), record.states,
                                                            status, ns), ns)
            if leader_input is not None:
                log.write_message(topics.REFERENCE, reference_pose(record.reference[0], ns), ns)
                # as the leader node sends it: consensus mode carries the next tick's w^d
                sample = (scenario.reference.sample((record.tick + 1) * dt) if mode == 'consensus'
                          else record.reference)
                w_ref, w_ref_rate = centroid_reference(sample, scenario.gains.lam, mode)
                log.write_message(leader_input, centroid_message(
                    mode, record.centroid_input, record.shared.w.mean(axis=0), w_ref, w_ref_rate,
                    scenario.gains.centroid_saturation, ns), ns)
    return path
