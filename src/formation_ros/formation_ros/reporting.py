"""What every node reports: events on ``/formation/events`` (and in its log) and its health
on ``/formation/health``; one implementation for the simulator, the agents and the leader."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from formation_core.events import INFO, LEVELS, SIM, Event, base_name
from formation_interfaces.msg import Event as EventMsg
from formation_ros import conversions as C
from formation_ros import qos, topics


class Reporter:
    """A node's event and health publishers. ``tick`` gives the node's current tick (for
    events raised outside a tick's computation)."""

    def __init__(self, node: Node, period_ns: int, tick: Callable[[], int] = lambda: 0) -> None:
        self.node = node
        self.period_ns = period_ns
        self.tick = tick
        self.events = qos.publisher(node, EventMsg, topics.EVENTS, qos.EVENTS)
        self.health_pub = qos.publisher(node, DiagnosticArray, topics.HEALTH, qos.EVENTS)

    def emit(self, e: Event) -> None:
        """Publish a core event on /formation/events and log it at its level."""
        self.events.publish(C.event(e, self.period_ns))
        text = f'{e.kind}{" " + e.agent if e.agent else ""}: {e.detail}'
        # rclpy refuses two severities from one call site: one call per severity
        if e.level == INFO:
            self.node.get_logger().info(text)
        else:
            self.node.get_logger().warning(text)

    def emit_now(self, level: str, kind: str, agent: str, detail: str) -> None:
        """An event of this node at its current tick."""
        self.emit(Event(self.tick(), LEVELS[level], self.node.get_fully_qualified_name(), kind,
                        agent, detail))

    def health(self, statuses: list[DiagnosticStatus], ns: int) -> None:
        """Publish diagnostics ``statuses`` stamped ``ns`` [ns]."""
        msg = DiagnosticArray()
        msg.header.stamp = C.stamp(ns)
        msg.status = statuses
        self.health_pub.publish(msg)


def diagnostic_status(name: str, hardware_id: str, values: dict[str, str], level: int = DiagnosticStatus.OK,
           message: str = 'ok') -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as key-value pairs."""
    return DiagnosticStatus(level=level, name=name, hardware_id=hardware_id, message=message,
                            values=[KeyValue(key=k, value=v) for k, v in values.items()])


def sim_health(sim, agents: list[str], wall: float, tick_walls: np.ndarray | None) -> list[DiagnosticStatus]:
    """The simulator's health: the run (time, real-time factor, deadline misses, wall time
    per tick) and each vehicle (position, tilt, last command, rejections, misses)."""
    from formation_core.dynamics import POSITION, QUATERNION
    from formation_core.fleet import Status
    from formation_core.rotation import quat_to_euler
    fleet, timing = sim.fleet, sim.fleet.config.timing
    rtf = fleet.tick * timing.control_dt / wall if wall > 0 else 0.0
    values = {'sim_time': f'{timing.time(fleet.tick):.3f}', 'tick': str(fleet.tick),
              'final_tick': str(timing.ticks), 'real_time_factor': f'{rtf:.3f}',
              'deadline_misses': str(int(sim.ledger.misses.sum()))}
    if tick_walls is not None and len(tick_walls):
        values.update(tick_wall_p50_ms=f'{np.percentile(tick_walls, 50):.4f}',
                      tick_wall_p99_ms=f'{np.percentile(tick_walls, 99):.4f}')
    out = [diagnostic_status(base_name(SIM), base_name(SIM), values, DiagnosticStatus.OK,
                             'running' if sim.started else 'waiting to start')]
    tilt = np.degrees(np.abs(quat_to_euler(fleet.states[:, QUATERNION])[:, :2]).max(axis=1))
    for i, agent in enumerate(agents):
        x, y, z = fleet.states[i, POSITION]
        status = Status(fleet.status[i])
        out.append(diagnostic_status(agent, agent, {
            # every digit: the progress line's formation error is computed from these and
            # reaches 1e-8 m (rounded to 1e-6 m it showed the rounding, not the error)
            'position': f'{float(x)!r} {float(y)!r} {float(z)!r}', 'tilt_deg': f'{tilt[i]:.3f}',
            'last_command_tick': str(sim.ledger.last[i]), 'rejected_commands': str(sim.rejected[i]),
            'deadline_misses': str(sim.ledger.misses[i])},
            DiagnosticStatus.OK if status == Status.FLYING else DiagnosticStatus.ERROR,
            status.name.lower()))
    return out


class AgeWindow:
    """The age of the neighbour data an agent's commands used, between two health reports:
    in ticks (how old the oldest sample a command used was) and in milliseconds of
    simulation time (ticks × T)."""

    def __init__(self, control_dt: float) -> None:
        self.dt = control_dt
        self.ages: list[int] = []

    def add(self, ticks: int) -> None:
        """A command used neighbour data ``ticks`` old (0: it used none, not counted)."""
        if ticks > 0:
            self.ages.append(ticks)

    def report(self) -> dict[str, str]:
        """The window's figures (empty strings without samples); starts a new window."""
        ages = np.array(self.ages, dtype=float)
        self.ages = []
        out = {'neighbour_age_samples': str(len(ages))}
        for key, value in (('p50', lambda a: np.percentile(a, 50)), ('p99', lambda a: np.percentile(a, 99)),
                           ('max', np.max)):
            out[f'neighbour_age_{key}_ticks'] = f'{value(ages):.4g}' if len(ages) else ''
            out[f'neighbour_age_{key}_ms'] = f'{value(ages) * self.dt * 1e3:.4g}' if len(ages) else ''
        return out
