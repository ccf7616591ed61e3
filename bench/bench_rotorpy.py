"""The rotor model against RotorPy's fastest CPU configuration, side by side in one run:
N Crazyflies on four rotors (the same parameters, aero on), RK4 at 1 kHz, the rotor speed
commands held over each 10 ms control period.

- ours: ``formation_core.rotors.RotorCraft.step`` (the mixer, then 10 compiled RK4 steps),
  what the engine and the simulator node run;
- RotorPy 3.0.0: ``BatchedMultirotor`` (torch, float64, CPU, ``integrator='rk4'``,
  ``cmd_motor_speeds``: no allocation on its side), one ``step`` of 1 ms per RK4 step.

Figures: vehicle-steps (one vehicle, one RK4 step) per second of each, and their ratio.
torch and RotorPy's batched extras come from bench/requirements-batched.txt (make bench
installs them); without them the bench says so and exits 0 having printed ours only.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit  # noqa: E402

from formation_core.dynamics import Wrench  # noqa: E402
from formation_core.rotors import RotorCraft, hover_speed, rotor_positions  # noqa: E402
from formation_core.vehicles import CRAZYFLIE  # noqa: E402

PHYSICS_DT, CONTROL_DT = 1e-3, 1e-2


def initial(n: int, rng: np.random.Generator) -> np.ndarray:
    """States (n, 13) near hover with some motion, seeded."""
    s = np.zeros((n, 13))
    s[:, 0:3] = rng.uniform(-5.0, 5.0, (n, 3))
    s[:, 3:6] = rng.normal(0.0, 0.3, (n, 3))
    s[:, 9] = 1.0
    s[:, 10:13] = rng.normal(0.0, 0.2, (n, 3))
    return s


def ours(n: int, seconds: float) -> float:
    rng = np.random.default_rng(1)
    craft = RotorCraft(CRAZYFLIE, PHYSICS_DT, n, compiled=True)
    states = initial(n, rng)
    thrust = np.full(n, CRAZYFLIE.hover_thrust)
    torque = rng.normal(0.0, 1e-5, (n, 3))
    states = craft.step(states, Wrench(thrust, torque), CONTROL_DT)  # compile / load the loop
    periods = int(round(seconds / CONTROL_DT))
    start = time.perf_counter()
    for _ in range(periods):
        states = craft.step(states, Wrench(thrust, torque), CONTROL_DT)
    elapsed = time.perf_counter() - start
    assert np.all(np.isfinite(states))
    return n * periods * int(round(CONTROL_DT / PHYSICS_DT)) / elapsed


def rotorpy(n: int, seconds: float) -> float | None:
    try:
        import torch
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
    except ImportError as exc:
        print(f'RotorPy batched is not installed ({exc}): pip install -r bench/requirements-batched.txt',
              file=sys.stderr)
        return None
    torch.set_num_threads(2)
    params = dict(quad_params)
    hubs = rotor_positions(CRAZYFLIE)
    params['rotor_pos'] = {f'r{i + 1}': hubs[i] for i in range(4)}
    device = torch.device('cpu')
    batched = BatchedMultirotorParams([params] * n, n, device)
    rng = np.random.default_rng(1)
    s = initial(n, rng)
    state = {'x': torch.tensor(s[:, 0:3]), 'v': torch.tensor(s[:, 3:6]), 'q': torch.tensor(s[:, 6:10]),
             'w': torch.tensor(s[:, 10:13]), 'wind': torch.zeros(n, 3, dtype=torch.double),
             'rotor_speeds': torch.full((n, 4), hover_speed(CRAZYFLIE), dtype=torch.double)}
    vehicle = BatchedMultirotor(batched, n, state, device, control_abstraction='cmd_motor_speeds',
                                integrator='rk4')
    control = {'cmd_motor_speeds': torch.full((n, 4), hover_speed(CRAZYFLIE), dtype=torch.double)}
    state = vehicle.step(state, control, PHYSICS_DT)  # warm up
    steps = int(round(seconds / PHYSICS_DT))
    start = time.perf_counter()
    for _ in range(steps):
        state = vehicle.step(state, control, PHYSICS_DT)
    elapsed = time.perf_counter() - start
    assert bool(torch.isfinite(state['x']).all())
    return n * steps / elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='1000')
    parser.add_argument('--seconds', type=float, default=2.0, help='simulated seconds of ours')
    parser.add_argument('--rotorpy-seconds', type=float, default=0.2,
                        help='simulated seconds of RotorPy\'s (it is slower)')
    args = parser.parse_args()
    for n in (int(v) for v in args.agents.split(',')):
        mine = ours(n, args.seconds)
        emit('rotor_model_vehicle_steps_per_second', mine, '1/s', vehicles=n, implementation='formation')
        theirs = rotorpy(n, args.rotorpy_seconds)
        if theirs is not None:
            emit('rotor_model_vehicle_steps_per_second', theirs, '1/s', vehicles=n,
                 implementation='rotorpy_batched_rk4')
            emit('rotor_model_speedup_over_rotorpy', mine / theirs, 'x', vehicles=n)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
