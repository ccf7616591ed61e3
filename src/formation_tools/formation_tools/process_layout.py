"""Which processes a flight starts, and whether they fit this machine.

One process for the recorder, the simulator and the leader node each; the agents either one
process each (``ros2 run formation_agent agent``, the default) or composed, several agent
nodes per process (``ros2 run formation_agent agents A B ...``). The nodes, their names,
parameters and topics are the same in both layouts: only the processes differ.
"""

from __future__ import annotations

import os
from pathlib import Path

from formation_core.events import LEADER, SIM, agent_node
from formation_core.scenario import Scenario
from formation_ros import topics
from formation_tools.processes import Child, group_name

PARAMS_FILE = 'params.yaml'
"""every node's parameters, in the run directory (each node can be started by hand with it)"""

PROCESS_MIB = 60.0
"""[MiB] private memory of a node process before its nodes' own data (measured: an agent
process of one agent 55 MiB, docs/performance.md "Memory and discovery")"""
AGENT_MIB = 3.0
"""[MiB] private memory each agent adds to a process (measured: 2.6 MiB per agent in a
process of 32 or 64 agents), and to the simulator, recorder and leader together"""
RUN_MIB = 400.0
"""[MiB] the rest: the simulator's, recorder's and orchestrator's buffers, and the log's
analysis after the flight"""


def agent_groups(agents: tuple[str, ...] | list[str], per_process: int,
                 cores: int | None = None) -> list[tuple[str, ...]]:
    """The agents of each agent process, in scenario order (neighbours on a ring or chain
    mostly share a process). ``per_process`` 0 (``auto``): as many processes as ``cores``
    (this machine's usable ones by default), the agents spread evenly over them."""
    if per_process == 0:
        wanted = min(len(agents), cores or len(os.sched_getaffinity(0)))
        per_process = -(-len(agents) // max(wanted, 1))
    return [tuple(agents[i:i + per_process]) for i in range(0, len(agents), per_process)]


def node_processes(scenario: Scenario, run_dir: Path, agents_per_process: int = 1,
                   live_port: int | None = None) -> list[Child]:
    """The flight's node processes (not started): their names, ``ros2 run`` command lines
    and logs (``run_dir/logs``); ``agents_per_process`` as agent_groups takes it, 1 for one
    process per agent."""
    logs = run_dir / 'logs'
    common = ['--params-file', str(run_dir / PARAMS_FILE)]
    sim_time = ['-p', 'use_sim_time:=true']
    kids = [Child(topics.RECORDER, ['ros2', 'run', 'formation_log', 'recorder', '--ros-args', *common],
                  logs / 'recorder.log'),
            Child(SIM, ['ros2', 'run', 'formation_sim', 'sim', '--ros-args', *common], logs / 'sim.log')]
    if scenario.has_leader_node:
        kids.append(Child(LEADER, ['ros2', 'run', 'formation_leader', 'leader', '--ros-args', *common,
                                   *sim_time], logs / 'leader.log'))
    if agents_per_process == 1:
        kids += [Child(agent_node(agent), ['ros2', 'run', 'formation_agent', 'agent', '--ros-args',
                                           '-r', f'__ns:=/{agent}', *common, *sim_time],
                       logs / f'{agent}.log', agents=(agent,))
                 for agent in scenario.agents]
    else:
        kids += [Child(group_name(group), ['ros2', 'run', 'formation_agent', 'agents', *group,
                                           '--ros-args', *common, *sim_time],
                       logs / f'agents{number}.log', agents=group)
                 for number, group in enumerate(agent_groups(scenario.agents, agents_per_process), 1)]
    if live_port is not None:
        kids.append(Child(topics.LIVE, ['ros2', 'run', 'formation_tools', 'live', '--ros-args',
                                        *common, '-p', f'port:={live_port}'], logs / 'live.log'))
    return kids


def memory_needed(processes: int, agents: int) -> float:
    """[MiB] the private memory a flight of ``processes`` node processes and ``agents``
    agents is estimated to need."""
    return processes * PROCESS_MIB + 2 * agents * AGENT_MIB + RUN_MIB


def available_mib(meminfo: Path = Path('/proc/meminfo')) -> float:
    """[MiB] memory the kernel can give new processes without swapping (MemAvailable)."""
    for line in meminfo.read_text().splitlines():
        if line.startswith('MemAvailable:'):
            return int(line.split()[1]) / 1024.0
    raise OSError(f'{meminfo}: no MemAvailable line')


def memory_refusal(children: list[Child], available: float | None = None,
                   cores: int | None = None) -> str:
    """Why the flight of these processes would not fit this machine's memory (``available``
    [MiB], MemAvailable by default), and what to do instead; '' when it fits."""
    agents = sum(len(c.agents) for c in children)
    needed = memory_needed(len(children), agents)
    available = available_mib() if available is None else available
    if needed <= available:
        return ''
    others = sum(1 for c in children if not c.agents)
    composed_processes = others + min(agents, cores or len(os.sched_getaffinity(0)))
    composed = memory_needed(composed_processes, agents)
    instead = (f'compose the agents into fewer processes (--agents-per-process auto: '
               f'{composed_processes} processes, about {composed:,.0f} MiB), or fly it in one '
               f'process with formation simulate' if composed <= available and composed < needed
               else 'fly it in one process with formation simulate')
    return (f'{len(children)} node processes for {agents} agents need about {needed:,.0f} MiB of '
            f'memory ({PROCESS_MIB:g} MiB a process, {AGENT_MIB:g} MiB an agent in its process and '
            f'as much in the simulator, recorder and leader, {RUN_MIB:g} MiB for the run), and this '
            f'machine has {available:,.0f} MiB available: {instead}')
