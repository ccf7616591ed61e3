"""Our own work per lockstep tick, in one process: what the nodes compute, without ROS.

The closed loop of a lockstep flight run serially with the nodes' own code paths and the
bytes they exchange (formation_ros.conversions both ways): the simulator's (commands
parsed and checked, the plant stepped, odometry and the state message encoded), every
agent's (its neighbours' samples and its odometry parsed, the control law, its command and
sample encoded) and the leader node's (every sample parsed, the centroid observer, its
two messages built). Each part is timed on its own, per tick (best of ``--repeat`` runs of
``--ticks``). What rclpy and DDS add is in bench_floor.py; floor + this work is the CPU a
tick needs at least, against the 2 cores × period / real-time factor a target allows
(docs/performance.md, "The budget").

    python bench/bench_work.py [--agents 3,16,32] [--ticks 300] [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402
from scenarios import write_ring  # noqa: E402


class Loop:
    """The nodes' per-tick work for a ring of ``n`` agents, timed by role."""

    def __init__(self, n: int, workdir: Path) -> None:
        from formation_core.controller import FormationController, controller_config
        from formation_core.fleet import initial_states
        from formation_core.leader import observer_for
        from formation_core.scenario import load_scenario, plant_config
        from formation_core.simulator import Simulator
        from formation_ros import conversions as C

        self.C = C
        scenario = load_scenario(write_ring(workdir / f'ring{n}.yaml', n, 1000.0))
        self.agents = scenario.agents
        self.leader = scenario.leader
        self.sim = Simulator(plant_config(scenario), initial_states(scenario.initial), tuple(self.agents))
        self.sim.start(0.0)
        self.timing = self.sim.fleet.config.timing
        self.period = self.timing.control_period_ns
        self.controllers = {a: FormationController(controller_config(scenario, (a,), 'light'))
                            for a in self.agents}
        self.senders = {a: tuple(dict.fromkeys(c.senders)) for a, c in self.controllers.items()}
        observer = observer_for(scenario)
        assert observer is not None
        self.observer = observer
        self.odometry = [C.OdometryEncoder(a) for a in self.agents]
        self.states = C.VehicleStatesEncoder(list(self.agents))
        self.wrench = {a: C.WrenchEncoder(a) for a in self.agents}
        self.codec = C.SampleCodec(self.controllers[self.leader].shares)  # as each node has its own
        self.centroid, self.reference = C.CentroidEncoder(observer.mode), C.ReferenceEncoder()
        self.commands: list[bytes] = []
        self.odom_out: list[bytes] = []
        self.samples: dict[str, bytes] = {}
        self.leader_inputs: deque = deque()
        self.spent = {'sim': 0.0, 'agents': 0.0, 'leader': 0.0}
        self._publish_odometry()

    def _publish_odometry(self) -> None:
        fleet, ns = self.sim.fleet, self.timing.stamp(self.sim.fleet.tick)
        self.odom_out = [enc.encode(fleet.sensed[i], ns, fleet.sensed_body_velocity[i])
                         for i, enc in enumerate(self.odometry)]
        self.states.encode(fleet.states, fleet.status, ns)
        self.sim.published(0.0)

    def tick(self) -> None:
        C, k = self.C, self.sim.fleet.tick
        t0 = time.perf_counter()
        # the agents: samples of k - 1, own odometry of k -> command and sample of k
        previous, self.samples = self.samples, {}
        leader = self.leader_inputs.popleft() if self.leader_inputs and self.leader_inputs[0].tick <= k \
            else None
        self.commands = []
        for i, agent in enumerate(self.agents):
            controller = self.controllers[agent]
            for sender in self.senders[agent]:
                if sender in previous:
                    controller.deliver(sender, self.codec.parse(previous[sender], self.period))
            _, state = C.parse_odometry(self.odom_out[i])
            out = controller.command(k, state.reshape(1, -1), leader if agent == self.leader else None)
            ns = self.timing.stamp(k)
            self.commands.append(self.wrench[agent].encode(float(out.thrust[0]), out.torque[0], ns))
            self.samples[agent] = self.codec.encode(out.held(0, k, True), ns)
        t1 = time.perf_counter()
        # the leader node: every sample of k -> its input for k + LEADER_LAG (as the agent parses it)
        for agent in self.observer.agents:
            self.observer.deliver(agent, self.codec.parse(self.samples[agent], self.period))
        centroid, _ = self.observer.output(k)
        if centroid is not None:
            ns = self.timing.stamp(k)
            message = self.centroid.encode(centroid, ns)
            self.reference.encode(centroid.reference[0], ns)
            self.leader_inputs.append(C.parse_centroid(message, self.period)[1])
        t2 = time.perf_counter()
        # the simulator: every command of k -> step -> odometry of k + 1
        for i, data in enumerate(self.commands):
            ns, thrust, torque = C.parse_wrench(data)
            self.sim.command(i, self.timing.tick_of(ns), thrust, torque)
        assert self.sim.ready()
        self.sim.advance()
        self._publish_odometry()
        t3 = time.perf_counter()
        self.spent['agents'] += t1 - t0
        self.spent['leader'] += t2 - t1
        self.spent['sim'] += t3 - t2


def measure(n: int, ticks: int, repeat: int) -> dict[str, float]:
    """Best per-tick time [µs] of each role over ``repeat`` runs of ``ticks`` ticks."""
    with tempfile.TemporaryDirectory() as tmp:
        loop = Loop(n, Path(tmp))
        for _ in range(100):  # warm-up: caches, the first commands' transients
            loop.tick()
        best = {role: np.inf for role in loop.spent}
        for _ in range(repeat):
            loop.spent = dict.fromkeys(loop.spent, 0.0)
            for _ in range(ticks):
                loop.tick()
            for role, spent in loop.spent.items():
                best[role] = min(best[role], spent / ticks * 1e6)
        from formation_core.fleet import FLYING
        # a closed loop that flew: every vehicle still under its agent, none refused a command
        assert (loop.sim.fleet.status == FLYING).all() and not loop.sim.rejected.any()
        return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--agents', default='3,16,32')
    parser.add_argument('--ticks', type=int, default=300)
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()
    for n in (int(v) for v in args.agents.split(',') if v):
        best = measure(n, args.ticks, args.repeat)
        for role, micros in best.items():
            emit(f'work_per_tick_{role}', round(micros, 1), 'us', agents=n)
    return 0


if __name__ == '__main__':
    sys.exit(main())
