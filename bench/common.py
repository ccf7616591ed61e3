"""Shared helpers of the benchmarks: the machine header and the JSON line per figure."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine_header() -> dict[str, str | int]:
    cpu = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return {'cpu': cpu, 'cores': os.cpu_count() or 0, 'python': platform.python_version(),
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'),
            'executor': 'rclpy.experimental.EventsExecutor'}


def emit(figure: str, value: float, unit: str, **extra) -> dict:
    """Print one figure as a JSON line and return it."""
    row = {'figure': figure, **extra, 'value': value, 'unit': unit}
    print(json.dumps(row), flush=True)
    return row


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its reaped children [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    ticks = sum(int(v) for v in fields[11:15])
    return ticks / os.sysconf('SC_CLK_TCK')


THREAD_KINDS = ('python', 'dds', 'other')
"""how a node process's threads are told apart: its main thread runs the Python executor;
Fast DDS names its own threads dds.* (dds.ev, dds.udp.<port>, dds.shm.<port>, dds.asyn);
the rest (rclpy's and numpy's helpers) are 'other'"""


def thread_kind(pid: int, tid: int, comm: str) -> str:
    """One of THREAD_KINDS."""
    if tid == pid:
        return 'python'
    return 'dds' if comm.startswith('dds.') else 'other'


def thread_counters(pid: int) -> dict[str, dict[str, float]]:
    """Per thread kind of a process, summed over its live threads: CPU [s], voluntary and
    involuntary context switches, and time spent runnable but waiting for a core [s]
    (``/proc/<pid>/task/<tid>/schedstat``'s second field)."""
    out = {kind: {'cpu': 0.0, 'voluntary': 0.0, 'involuntary': 0.0, 'runqueue': 0.0}
           for kind in THREAD_KINDS}
    tick = os.sysconf('SC_CLK_TCK')
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            comm = (task / 'comm').read_text().strip()
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
            status = dict(line.split(':', 1) for line in (task / 'status').read_text().splitlines()
                          if ':' in line)
            wait_ns = int((task / 'schedstat').read_text().split()[1])
        except (OSError, ValueError, IndexError):
            continue  # the thread ended while being read
        counters = out[thread_kind(pid, int(task.name), comm)]
        counters['cpu'] += (int(fields[11]) + int(fields[12])) / tick
        counters['voluntary'] += int(status['voluntary_ctxt_switches'])
        counters['involuntary'] += int(status['nonvoluntary_ctxt_switches'])
        counters['runqueue'] += wait_ns * 1e-9
    return out


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


if __name__ == '__main__':
    print(json.dumps(machine_header()))
    sys.exit(0)
