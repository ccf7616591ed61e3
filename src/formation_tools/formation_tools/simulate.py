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

from formation_core.dynamics import POSITION
from formation_core.engine import Engine, TickRecord
from formation_core.events import Event, sim_event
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
    out_dir.mkdir(parents=True, exist_ok=True)
    write_layout(scenario, out_dir)
    path = out_dir / 'run.mcap'
    epoch = time.time_ns()
    with RunLogWriter(path, scenario.logging.compression, scenario.logging.chunk_size) as log:
        log.add_metadata('formation', run_metadata(scenario, SIMULATE))
        engine = Engine(scenario)
        flight = _FlightTopics(log, scenario, engine)
        started = f'{scenario.n_agents} vehicles, simulate'
        flight.event(sim_event(0, 'INFO', 'run_started', '', started), epoch + scenario.timing.stamp(0))
        last = 0
        for record in engine.run():
            last = record.tick
            flight.write(record, epoch + scenario.timing.stamp(record.tick))
        crashed = int((flight.status == Status.CRASHED).sum())
        done = f'{last} ticks; lost agents {len(engine.losses)}, crashed vehicles {crashed}'
        flight.event(sim_event(last, 'INFO', 'run_complete', '', done), epoch + scenario.timing.stamp(last))
    return path


class _FlightTopics:
    """The topics a lockstep flight of ``scenario`` records, added to ``log``, and the
    encoders that fill them from the engine's tick records (log time ``at``, ns)."""

    def __init__(self, log: RunLogWriter, scenario: Scenario, engine: Engine) -> None:
        self.log, self.agents, self.timing = log, list(scenario.agents), scenario.timing
        self.consensus = C.SampleCodec(engine.controller.shares)
        self.per_vehicle = {kind: [self._add(topics.vehicle_topic(a, kind), kind) for a in self.agents]
                            for kind in topics.vehicle_topics(scenario.vehicle.has_rotors)}
        for kind in (topics.STATES, topics.EVENTS, topics.MARKERS, topics.TF, topics.CLOCK):
            self._add(kind, kind)
        self.leader_topic: str | None = None
        if engine.observer is not None and scenario.leader is not None:
            self._add(topics.REFERENCE, topics.REFERENCE)
            self.leader_topic = self._add(topics.vehicle_topic(scenario.leader, topics.CENTROID_INPUT),
                                          topics.CENTROID_INPUT)
        self.odom = [C.OdometryEncoder(a) for a in self.agents]
        self.cmd = [C.WrenchEncoder(a) for a in self.agents]
        self.states = C.VehicleStatesEncoder(self.agents)
        self.centroid, self.reference = C.CentroidEncoder(scenario.tracking.mode), C.ReferenceEncoder()
        pairs = ((scenario.index(e.sender), scenario.index(e.receiver)) for e in scenario.graph.edges)
        self.edges = sorted({(min(pair), max(pair)) for pair in pairs})
        self.status = np.full(scenario.n_agents, Status.FLYING, dtype=np.uint8)
        """each vehicle's status as last logged"""

    def _add(self, topic: str, kind: str) -> str:
        type_name, profile = TYPES[kind]
        if kind == topics.CONSENSUS:
            type_name = self.consensus.type_name  # the law's message
        self.log.add_topic(topic, type_name, [profile])
        return topic

    def event(self, event: Event, at: int) -> None:
        self.log.write_message(topics.EVENTS, C.event(event, self.timing.control_period_ns), at)

    def write(self, record: TickRecord, at: int) -> None:
        """Everything one engine tick published."""
        from rosgraph_msgs.msg import Clock as ClockMsg
        k, ns = record.tick, self.timing.stamp(record.tick)
        for e in record.events:
            self.event(e, at)
        if k % LOCKSTEP_CLOCK_PERIOD == 0:
            self.log.write_message(topics.CLOCK, ClockMsg(clock=C.stamp(ns)), at)
        for changed in np.nonzero(record.status != self.status)[0]:
            self.status[changed] = record.status[changed]
            status = C.vehicle_status(self.agents[changed], Status(self.status[changed]), ns)
            self.log.write_message(self.per_vehicle[topics.STATUS][changed], status, at)
        self.log.write(topics.STATES, self.states.encode(record.states, record.status, ns), at)
        self._write_vehicles(record, ns, at)
        if k % MARKER_PERIOD_TICKS == 0:
            self.log.write_message(topics.MARKERS, C.vehicle_markers(
                self.agents, record.states[:, POSITION], self.edges, ns), at)
            self.log.write_message(topics.TF, C.tf_message(self.agents, record.states, ns), at)
        if self.leader_topic is not None and record.centroid is not None:
            self.log.write(self.leader_topic, self.centroid.encode(record.centroid, ns), at)
            self.log.write(topics.REFERENCE, self.reference.encode(record.centroid.reference[0], ns), at)

    def _write_vehicles(self, record: TickRecord, ns: int, at: int) -> None:
        """Each vehicle's odometry, rotor speeds, consensus sample and command of the tick."""
        seen, body = record.sensed, record.sensed_body_velocity
        flying = record.status == FLYING
        for i in range(len(self.agents)):
            if record.status[i] != CRASHED:
                odom = self.odom[i].encode(seen[i], ns, body[i])
                self.log.write(self.per_vehicle[topics.ODOM][i], odom, at)
            if record.rotor_speeds is not None:
                self.log.write_message(self.per_vehicle[topics.MOTORS][i],
                                       C.motor_state(self.agents[i], record.rotor_speeds[i], ns), at)
            if record.sent[i]:
                self.log.write(self.per_vehicle[topics.CONSENSUS][i],
                               self.consensus.encode(record.output.held(i, record.tick, bool(flying[i])), ns),
                               at)
            if record.commanded[i]:
                self.log.write(self.per_vehicle[topics.CMD][i],
                               self.cmd[i].encode(float(record.thrust[i]), record.torque[i], ns), at)
