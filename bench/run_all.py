"""``make bench``: every benchmark, a table and one JSON line per figure.

Figures (one name each; see docs/performance.md):
  lockstep_real_time_factor     formation fly, N agents on a ring, each its own process [x]
  lockstep_tick_wall_p50/_p99   wall time of one control tick of the whole system [ms]
  startup_to_ready              process launch to every node ready [s]
  startup_to_first_tick         process launch to the simulator's run start [s]
  agent_process_rss             memory of one agent process [MB]
  lockstep_cpu_per_tick_<role>  CPU per tick by process role; _<role>_<thread kind> and the
                                context switches and run-queue wait per tick likewise
  *_composed                    the same with the agents composed, one agent process per core
                                (--agents-per-process auto), 16 to 128 agents
  lockstep_composed_speedup     composed over one process per agent, same N, same run [x]
  flight_completed / flight_agents_lost / flight_nodes_failed  each flight's verdict (1:
                                completed), agents it lost, nodes that exited non-zero
  graph_check_exit_code_composed  formation graph on the largest composed flight (0: the
                                graph is the scenario's)
  floor_real_time_factor        bench_floor.py: the same processes and topics with no work but
                                lockstep's bookkeeping, flow = broadcast, neighbour or composed
                                (the neighbour flow, one agent process per core) [x]
  floor_cpu_per_tick_<kind>     that floor's CPU per tick by kind of process [us]
  work_per_tick_<role>          bench_work.py: the nodes' own work per tick without ROS, in one
                                process: sim, agents (all), leader [us]
  engine_vehicle_steps_per_second  formation simulate's loop, N vehicles [1/s]
  rotor_model_vehicle_steps_per_second  bench_rotorpy.py: the rotor model's RK4 loop, ours and
                                RotorPy's batched rk4 (torch), 1000 vehicles [1/s]
  rotor_model_speedup_over_rotorpy  their ratio, same run [x]
  analysis_load_rate            all odometry of a 16-agent run into numpy [msg/s]
  analysis_wall / _peak_rss     formation analyze (metrics + figures) of 500 agents x 30 s [s, MB]
  recorder_messages_per_second  16 vehicles x (odom + cmd) x 100 Hz offered to the recorder
  recorder_drops                offered minus recorded (must be 0)
  recorder_cpu                  the recorder's CPU [% of one core]
  realtime_real_time_factor     formation fly --realtime, N agents: achieved pace [x]
  realtime_neighbour_age_p50/_p99  age of neighbour data when an agent used it [ms]
  realtime_deadline_misses      vehicle-ticks stepped without that tick's command
  lockstep_real_time_factor_with_live / _without_live  the live view's cost, A/B [x]
  ros2_cli_*                    a ros2 call with a cold / warm daemon or none [s]
  tracking_*                    bench_tracking.py (not in make bench: 6 flights of 90 s);
                                docs/tracking.md
  vehicle_*                     bench_vehicle.py (not in make bench: the paper's law on the
                                rotor model, the engine, ~1 min); docs/vehicle.md
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import machine_header  # noqa: E402

BENCHES = [
    ['bench_lockstep.py'],
    ['bench_floor.py'],
    ['bench_work.py'],
    ['bench_engine.py'],
    ['bench_rotorpy.py'],
    ['bench_load.py'],
    ['bench_recorder.py', '--agents', '16', '--seconds', '20'],
    ['bench_ros2_cli.py'],
]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--smoke', action='store_true',
                        help='tiny sizes of every benchmark (checks the harness, figures mean nothing)')
    smoke = parser.parse_args(argv).smoke
    header = machine_header()
    print('# ' + json.dumps(header))
    rows, failed = [], []
    for bench in BENCHES:
        args = list(bench)
        if smoke:
            args += SMOKE_ARGS.get(bench[0], [])
        out = subprocess.run([sys.executable, str(HERE / args[0]), *args[1:]], capture_output=True,
                             text=True)
        for line in out.stdout.splitlines():
            if line.startswith('{'):
                print(line, flush=True)
                rows.append(json.loads(line))
        if out.returncode != 0:
            failed.append(f'{args[0]}: exit {out.returncode}: {out.stderr.strip()[-500:]}')
    print()
    print(f'{"figure":<34} {"agents":>6} {"value":>14}  unit')
    for row in rows:
        print(f'{row["figure"]:<34} {str(row.get("agents", "")):>6} {row["value"]:>14}  {row["unit"]}')
    for line in failed:
        print(f'FAILED {line}', file=sys.stderr)
    return 1 if failed else 0


SMOKE_ARGS = {
    # the live view's A/B and the ros2 calls on a live flight are left out of the smoke run:
    # their code paths are tested by test_live and test_ros2_cli, and they cost three flights
    'bench_lockstep.py': ['--agents', '2', '--duration', '1', '--composed-agents', '2',
                          '--realtime-agents', '2', '--live-agents', ''],
    'bench_floor.py': ['--agents', '2', '--ticks', '20'],
    'bench_work.py': ['--agents', '2', '--ticks', '10', '--repeat', '1'],
    'bench_engine.py': ['--agents', '10,100', '--ticks', '5'],
    'bench_rotorpy.py': ['--agents', '10', '--seconds', '0.05', '--rotorpy-seconds', '0.005'],
    'bench_load.py': ['--agents', '3', '--duration', '2', '--analysis-agents', '12',
                      '--analysis-duration', '2'],
    'bench_recorder.py': ['--agents', '2', '--seconds', '1'],
    'bench_ros2_cli.py': ['--repeats', '1', '--no-live'],
}

if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
