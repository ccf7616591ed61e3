"""What happened in a run, as the nodes report it on ``/formation/events``
(formation_interfaces/Event) and the engine logs it: one wording for both."""

from __future__ import annotations

from dataclasses import dataclass

INFO, WARN, ERROR = 0, 1, 2
"""Event levels (formation_interfaces/Event's constants)."""
LEVELS = {'INFO': INFO, 'WARN': WARN, 'ERROR': ERROR}

SIM = '/sim'
LEADER = '/leader'
"""the simulator's and the leader node's full names (root namespace)"""


def base_name(full: str) -> str:
    """A node's own name, without its namespace: what it passes to rclpy's ``Node``."""
    return full.rsplit('/', 1)[-1]


def agent_node(agent: str) -> str:
    """Fully qualified name of an agent's node."""
    return f'/{agent}/agent'


@dataclass(frozen=True)
class Event:
    tick: int
    level: int
    source: str
    """node that reports it, e.g. /sim or /uav2/agent"""
    kind: str
    agent: str
    """agent it concerns ('' when none)"""
    detail: str


def sim_event(tick: int, level: str, kind: str, agent: str, detail: str) -> Event:
    """An event of the simulator at ``tick`` (``level`` one of LEVELS' names)."""
    return Event(tick, LEVELS[level], SIM, kind, agent, detail)


def saturation_event(tick: int, agent: str, started: bool, ticks: int) -> Event:
    """The simulator's word that a vehicle's rotors began (``started``) or ceased to cut its
    commands (after ``ticks`` cut steps); the mixer's priority is formation_core.rotors'."""
    if started:
        return sim_event(tick, 'WARN', 'rotors_saturated', agent,
                         f'the rotors cannot make the command of tick {tick}: roll and pitch kept '
                         f'first, then thrust, then yaw')
    return sim_event(tick, 'INFO', 'rotors_unsaturated', agent,
                     f'commands met again from tick {tick}, after {ticks} cut ticks')


def edge_event(tick: int, sender: str, receiver: str, available: bool, why: str) -> Event:
    """An agent's edge from ``sender`` dropped (``why``) or back (ramping in)."""
    if available:
        return Event(tick, INFO, agent_node(receiver), 'edge_restored', receiver,
                     f'{sender} -> {receiver}: heard again, ramping in (tick {tick})')
    return Event(tick, WARN, agent_node(receiver), 'edge_dropped', receiver,
                 f'{sender} -> {receiver}: {sender} {why} (tick {tick})')


def agent_event(tick: int, source: str, agent: str, member: bool, why: str) -> Event:
    """The leader leaves ``agent`` out of the centroid (``why``) or takes it back."""
    if member:
        return Event(tick, INFO, source, 'member_restored', agent,
                     f'{agent} back in the centroid, ramping in (tick {tick})')
    return Event(tick, WARN, source, 'member_dropped', agent,
                 f'{agent} {why}: left out of the centroid (tick {tick})')
