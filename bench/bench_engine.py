"""In-process engine speed: vehicle-steps (RK4 steps of one vehicle) per second, N vehicles."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402
from scenarios import ring_scenario  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='10,100,1000,3000,10000')
    parser.add_argument('--ticks', type=int, default=50)
    args = parser.parse_args()
    from formation_core.engine import Engine
    from formation_core.scenario import parse_scenario
    for n in (int(v) for v in args.agents.split(',')):
        scenario = parse_scenario(yaml.safe_dump(ring_scenario(n, 1.0)))
        engine = Engine(scenario)
        run = engine.run(ticks=args.ticks)
        next(run), next(run)  # warm up: the first step loads the compiled RK4
        start = time.perf_counter()
        count = sum(1 for _ in run)
        elapsed = time.perf_counter() - start
        steps = count * scenario.timing.substeps * n
        emit('engine_vehicle_steps_per_second', round(steps / elapsed), '1/s', agents=n)
        emit('engine_tick_wall', round(1e3 * elapsed / count, 3), 'ms', agents=n)
    return 0


if __name__ == '__main__':
    sys.exit(main())
