"""``ros2 run formation_agent agents uav1 uav2 ... --ros-args --params-file params.yaml``:
several agents composed into one process.

Each agent is its own :class:`~formation_agent.agent_node.AgentNode`, named ``agent`` in
its own namespace ``/<agent>``, with its own parameters (its section of the parameters
file), subscriptions, publishers and services: the ROS graph is the same as with one
process per agent. What the agents share is the process: one events executor, one DDS
participant, one copy of the code and of its compiled kernels. ``-r __ns:=`` cannot be
given: it would move every node of the process into one namespace.
"""

from __future__ import annotations

import sys

from rclpy.utilities import remove_ros_args

from formation_agent.agent_node import AgentNode
from formation_core.scenario.graph import AGENT_NAME
from formation_ros.spin import run

USAGE = 'ros2 run formation_agent agents AGENT [AGENT ...] --ros-args --params-file PARAMS'


def agent_names(argv: list[str]) -> list[str]:
    """The agents a command line asks for (its arguments before ``--ros-args``); ValueError
    naming the culprit for none, a repeated one, one that is no ROS name, or a namespace
    remap."""
    if any(arg.startswith(('__ns:=', '__namespace:=')) for arg in argv):
        raise ValueError('a namespace remap (-r __ns:=...) would put every agent of the process in '
                         f'one namespace; each agent takes its own from its name ({USAGE})')
    names = remove_ros_args(args=argv)[1:]
    if not names:
        raise ValueError(f'no agents given ({USAGE})')
    for name in names:
        if not AGENT_NAME.match(name):
            raise ValueError(f'agent {name!r}: not a ROS name (a letter, then letters, digits or _)')
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f'agent {repeated[0]!r} given twice')
    return names


def main(args: list[str] | None = None) -> None:
    """Console script ``agents``: spin one AgentNode per agent named on the command line,
    all on one executor, until the run ends."""
    argv = list(sys.argv if args is None else args)
    run(lambda: [AgentNode(namespace=f'/{name}') for name in agent_names(argv)], args)


if __name__ == '__main__':
    main()
