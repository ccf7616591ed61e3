"""``formation simulate``: the in-process engine, logged like a distributed run.

The log holds the topics of a lockstep ``formation fly`` with the same contents: the
true states, each vehicle's odometry, status, commands and consensus samples, the
leader's messages, the markers and the events, so the analysis gives both the same
verdict. Log times are wall-clock nanoseconds from the start of the simulation plus
the simulation time, as a recording of a flight at infinite speed would have them.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from formation_core.dynamics import POSITION, ROTORS
from formation_core.engine import Engine
from formation_core.events import sim_event
from formation_core.fleet import CRASHED, FLYING, Status
from formation_core.scenario import Scenario
from formation_log.writer import RunLogWriter
from formation_ros import conversions as C
from formation_ros import qos, topics
from formation_ros.params import LOCKSTEP_CLOCK_PERIOD, MARKER_PERIOD_TICKS
from formation_tools.foxglove import write_layout
from formation_tools.run_metadata import SIMULATE, run_metadata

TYPES = {
    topics.ODOM: ('nav_msgs/msg/Odometry', qos.STREAM),
    topics.CMD: ('geometry_msgs/msg/WrenchStamped', qos.STREAM),
    topics.MOTORS: ('sensor_msgs/msg/JointState', qos.STREAM),
    topics.CONSENSUS: ('formation_interfaces/msg/ConsensusState', qos.STREAM),
    topics.STATUS: ('diagnostic_msgs/msg/DiagnosticArray', qos.STATUS),
    topics.STATES: ('formation_interfaces/msg/VehicleStates', qos.STREAM),
    topics.EVENTS: ('formation_interfaces/msg/Event', qos.EVENTS),
    topics.MARKERS: ('visualization_msgs/msg/MarkerArray', qos.DISPLAY),
    topics.TF: ('tf2_msgs/msg/TFMessage', qos.DISPLAY),
    topics.CLOCK: ('rosgraph_msgs/msg/Clock', qos.CLOCK),
    topics.REFERENCE: ('geometry_msgs/msg/PoseStamped', qos.STREAM),
    topics.CENTROID_INPUT: ('formation_interfaces/msg/CentroidInput', qos.STREAM),
}


def simulate(scenario: Scenario, out_dir: Path) -> Path:
    """Run the scenario in process and write ``out_dir/run.mcap``; returns its path."""
    from rosgraph_msgs.msg import Clock as ClockMsg
    out_dir.mkdir(parents=True, exist_ok=True)
    write_layout(scenario, out_dir)
    path = out_dir / 'run.mcap'
    timing, agents = scenario.timing, list(scenario.agents)
    period = timing.control_period_ns
    epoch = time.time_ns()
    leader_topic = None
    with RunLogWriter(path, scenario.logging.compression, scenario.logging.chunk_size) as log:
        log.add_metadata('formation', run_metadata(scenario, SIMULATE))

        def add(topic: str, kind: str) -> str:
            type_name, profile = TYPES[kind]
            log.add_topic(topic, type_name, [profile])
            return topic

        per_vehicle = {kind: [add(topics.vehicle_topic(a, kind), kind) for a in agents]
                       for kind in topics.vehicle_topics(scenario.vehicle.model == ROTORS)}
        for kind in (topics.STATES, topics.EVENTS, topics.MARKERS, topics.TF, topics.CLOCK):
            add(kind, kind)
        engine = Engine(scenario)
        if engine.observer is not None and scenario.leader is not None:
            add(topics.REFERENCE, topics.REFERENCE)
            leader_topic = add(topics.vehicle_topic(scenario.leader, topics.CENTROID_INPUT),
                               topics.CENTROID_INPUT)
        odom = [C.OdometryEncoder(a) for a in agents]
        cmd = [C.WrenchEncoder(a) for a in agents]
        consensus = C.ConsensusEncoder()
        states = C.VehicleStatesEncoder(agents)
        centroid, reference = C.CentroidEncoder(scenario.tracking.mode), C.ReferenceEncoder()
        pairs = ((scenario.index(e.sender), scenario.index(e.receiver)) for e in scenario.graph.edges)
        edges = sorted({(min(pair), max(pair)) for pair in pairs})
        status = np.full(scenario.n_agents, Status.FLYING, dtype=np.uint8)
        events = [sim_event(0, 'INFO', 'run_started', '', f'{len(agents)} vehicles, simulate')]
        last = 0
        for record in engine.run():
            k, ns = record.tick, timing.stamp(record.tick)
            at = epoch + ns
            last = k
            for e in events + list(record.events):
                log.write_message(topics.EVENTS, C.event(e, period), at)
            events = []
            if k % LOCKSTEP_CLOCK_PERIOD == 0:
                log.write_message(topics.CLOCK, ClockMsg(clock=C.stamp(ns)), at)
            for changed in np.nonzero(record.status != status)[0]:
                status[changed] = record.status[changed]
                log.write_message(per_vehicle[topics.STATUS][changed],
                                  C.vehicle_status(agents[changed], Status(status[changed]), ns), at)
            log.write(topics.STATES, states.encode(record.states, record.status, ns), at)
            seen, body = record.sensed, record.sensed_body_velocity
            flying = record.status == FLYING
            for i in range(len(agents)):
                if record.status[i] != CRASHED:
                    log.write(per_vehicle[topics.ODOM][i], odom[i].encode(seen[i], ns, body[i]), at)
                if record.rotor_speeds is not None:
                    log.write_message(per_vehicle[topics.MOTORS][i],
                                      C.motor_state(agents[i], record.rotor_speeds[i], ns), at)
                if record.sent[i]:
                    log.write(per_vehicle[topics.CONSENSUS][i],
                              consensus.encode(record.sample(i, bool(flying[i])), ns), at)
                if record.commanded[i]:
                    log.write(per_vehicle[topics.CMD][i],
                              cmd[i].encode(float(record.thrust[i]), record.torque[i], ns), at)
            if k % MARKER_PERIOD_TICKS == 0:
                log.write_message(topics.MARKERS, C.vehicle_markers(
                    agents, record.states[:, POSITION], edges, ns), at)
                log.write_message(topics.TF, C.tf_message(agents, record.states, ns), at)
            if leader_topic is not None and record.centroid is not None:
                log.write(leader_topic, centroid.encode(record.centroid, ns), at)
                log.write(topics.REFERENCE, reference.encode(record.centroid.reference[0], ns), at)
        crashed = int((status == Status.CRASHED).sum())
        done = sim_event(last, 'INFO', 'run_complete', '', f'{last} ticks; lost agents '
                         f'{len(engine.losses)}, crashed vehicles {crashed}')
        log.write_message(topics.EVENTS, C.event(done, period), epoch + timing.stamp(last))
    return path
