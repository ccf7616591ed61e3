"""A smoke run of the benchmark harness (the benchmarks themselves are `make bench`)."""

import json
import subprocess
import sys

import pytest
from conftest import ROOT


@pytest.mark.flight
def test_bench_harness_smoke_run_prints_header_figures_and_table():
    """Not solo: the smoke run's figures mean nothing, a free-running flight that falls
    behind still measures (bench_lockstep), and its ROS domains are its own (230-232, or
    locked like formation fly's)."""
    out = subprocess.run([sys.executable, str(ROOT / 'bench' / 'run_all.py'), '--smoke'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    header = json.loads(lines[0][2:])
    assert {'cpu', 'cores', 'python', 'rmw', 'executor'} <= set(header)
    figures = [json.loads(line) for line in lines if line.startswith('{')]
    names = {f['figure'] for f in figures}
    assert {'analysis_load_rate', 'analysis_wall', 'analysis_peak_rss', 'recorder_drops', 'recorder_cpu',
            'floor_real_time_factor', 'work_per_tick_agents', 'rotor_model_vehicle_steps_per_second',
            'realtime_real_time_factor', 'ros2_cli_node_list_empty_warm'} <= names
    assert all({'figure', 'value', 'unit'} <= set(f) for f in figures)
    assert next(f for f in figures if f['figure'] == 'recorder_drops')['value'] == 0
    assert 'figure' in out.stdout.split('\n\n', 1)[1]


@pytest.mark.flight
def test_the_floor_reads_every_line_its_simulator_printed_at_once():
    """Two lines in one write, then silence: both are read at once, with no wait for more
    (a buffered reader handed out one and select() then waited out the deadline)."""
    import time
    sys.path.insert(0, str(ROOT / 'bench'))
    from bench_floor import _lines
    proc = subprocess.Popen([sys.executable, '-c', "import sys, time; sys.stdout.write('measuring\\nticks_per_second 1\\n');"
                             " sys.stdout.flush(); time.sleep(60)"], stdout=subprocess.PIPE)
    try:
        lines = _lines(proc, time.monotonic() + 20.0)
        # the second line comes at once, not as the deadline's RuntimeError 20 s later
        assert [next(lines), next(lines)] == ['measuring\n', 'ticks_per_second 1\n']
    finally:
        proc.kill()
        proc.wait(timeout=10)
