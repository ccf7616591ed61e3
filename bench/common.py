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


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


if __name__ == '__main__':
    print(json.dumps(machine_header()))
    sys.exit(0)
