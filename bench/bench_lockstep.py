"""Lockstep speed of the distributed system: `formation fly` of N agents on a ring.

The recorder is on, 100 Hz control, 1 kHz RK4. First every agent its own process (the
default); reported per N: real-time factor, wall time per tick p50/p99, start-up to
all-ready time, the memory (RSS) of one agent process, and where the tick's CPU goes (per
process role and thread kind). Then the agents composed (``--agents-per-process auto``,
one agent process per core) in the same run: the same figures, ``_composed``, and at the
N both layouts flew their ratio; at the largest N ``formation graph`` is run on the live
flight. Then the free-running mode at real time (``--realtime``): neighbour-data age
p50/p99 and deadline misses.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import THREAD_KINDS, emit, process_cpu_seconds, thread_counters  # noqa: E402
from scenarios import write_ring  # noqa: E402

from formation_tools.verdicts import EXIT_CODES  # noqa: E402

VERDICT_CODES = set(EXIT_CODES.values())

ROLES = (('formation_sim/', 'sim'), ('formation_agent/', 'agents'), ('formation_leader/', 'leader'),
         ('formation_log/', 'recorder'))


def run_processes(run_dir: Path) -> dict[int, str]:
    """pid -> role of this run's node processes."""
    out = {}
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
        except OSError:
            continue
        if str(run_dir) in cmd:
            for marker, role in ROLES:
                if marker in cmd:
                    out[int(proc.name)] = role
    return out


def agent_rss_mb(run_dir: Path) -> float | None:
    """RSS of one of this run's agent processes [MB] (composed: of one process of agents),
    or None if none is alive."""
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            if 'formation_agent/agent' in cmd and str(run_dir) in cmd:  # agent or agents
                for line in (proc / 'status').read_text().splitlines():
                    if line.startswith('VmRSS:'):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            continue
    return None


class _Sampler:
    """Samples a flight's processes from a thread: RSS once a second; CPU per process from
    the run's start (after start-up) to its end (the window must not run on through the
    shutdown and the analysis, when the processes no longer tick: that counted 3x the ticks
    flown at 3 agents). The per-thread counters (hundreds of /proc files) are read at the
    window's two ends only: read every 0.1 s they cost the flight a core's share."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir, self.sim_log = run_dir, run_dir / 'logs' / 'sim.log'
        self.rss: list[float] = []
        self.cpu_start: dict[int, float] = {}
        self.cpu_last: dict[int, float] = {}
        self.threads_start: dict[int, dict[str, dict[str, float]]] = {}
        self.threads_last: dict[int, dict[str, dict[str, float]]] = {}
        self.role_of: dict[int, str] = {}
        self.window: list[float] = []
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._sample, daemon=True)

    def _read(self, pid: int, role: str, threads: bool) -> None:
        try:
            cpu = process_cpu_seconds(pid)
            per_thread = thread_counters(pid) if threads else None
        except (OSError, ValueError, IndexError):
            return
        self.cpu_start.setdefault(pid, cpu)
        self.cpu_last[pid] = cpu
        self.role_of[pid] = role
        if per_thread is not None:
            self.threads_start.setdefault(pid, per_thread)
            self.threads_last[pid] = per_thread

    def _sample(self) -> None:
        count = 0
        while not self.done.wait(0.1):
            count += 1
            if count % 10 == 0:
                rss = agent_rss_mb(self.run_dir)
                if rss is not None:
                    self.rss.append(rss)
            log = self.sim_log.read_text(errors='replace') if self.sim_log.is_file() else ''
            if 'run_started' not in log:
                continue
            finished = 'run_complete' in log
            first = not self.window
            for pid, role in run_processes(self.run_dir).items():
                self._read(pid, role, threads=first or finished)
            self.window.append(time.monotonic())
            if finished:
                return

    def per_tick(self, ticks: float) -> tuple[dict[str, float], dict[tuple[str, str, str], float]]:
        """CPU per tick by role [us], and (role, thread kind, counter) -> its growth per
        tick, summed over the role's processes."""
        cpu_per_tick: dict[str, float] = {}
        per_tick: dict[tuple[str, str, str], float] = {}
        if not ticks:
            return cpu_per_tick, per_tick
        for pid, cpu in self.cpu_last.items():
            role = self.role_of[pid]
            cpu_per_tick[role] = cpu_per_tick.get(role, 0.0) + (cpu - self.cpu_start[pid]) / ticks * 1e6
            start = self.threads_start.get(pid, {})
            for kind, counters in (self.threads_last[pid] if start else {}).items():
                for name, value in counters.items():
                    key = (role, kind, name)
                    per_tick[key] = per_tick.get(key, 0.0) + (value - start[kind][name]) / ticks
        return cpu_per_tick, per_tick


def _graph_check(run_dir: Path, result: dict) -> None:
    """``formation graph`` on the flight in ``run_dir`` once its run started: its exit code
    and wall time into ``result``."""
    sim_log = run_dir / 'logs' / 'sim.log'
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and not (sim_log.is_file() and 'run_started' in sim_log.read_text()):
        time.sleep(0.2)
    start = time.monotonic()
    out = subprocess.run(['formation', 'graph', str(run_dir)], capture_output=True, text=True, timeout=600)
    result.update(code=out.returncode, wall=time.monotonic() - start,
                  tail=out.stdout[-400:] + out.stderr[-400:])


def fly(n: int, duration: float, workdir: Path, realtime: bool = False, extra: tuple[str, ...] = (),
        tag: str = '', graph: bool = False) -> dict:
    """One ``formation fly`` of an n-agent ring, sampled: its figures (with ``graph``, also
    those of ``formation graph`` run on it while it flies)."""
    scenario = write_ring(workdir / f'ring{n}.yaml', n, duration)
    run_dir = workdir / f'run{n}{"rt" if realtime else ""}{tag}'
    sampler = _Sampler(run_dir)
    sampler.thread.start()
    checked: dict = {}
    checker = threading.Thread(target=_graph_check, args=(run_dir, checked), daemon=True)
    if graph:
        checker.start()
    out = subprocess.run(['formation', 'fly', str(scenario), '--out', str(run_dir), '--ready-timeout',
                          '120', *extra] + (['--realtime'] if realtime else []),
                         capture_output=True, text=True, timeout=duration * 40 + 300)
    sampler.done.set()
    sampler.thread.join()
    if graph:
        checker.join()
    # a run whose verdict is not 'completed' (a free-running second that misses its start,
    # say) still measured what it cost; only a failed run (1) or bad input (2) has no figures
    if out.returncode not in VERDICT_CODES:
        nodes = out.stdout[out.stdout.find('nodes:'):].split('metrics')[0]
        raise RuntimeError(f'N={n}: formation fly failed: {out.stderr[-800:]}\n{nodes}')
    ready = float(re.search(r'ready after ([0-9.]+) s', out.stdout).group(1))
    started = float(re.search(r'run started ([0-9.]+) s after launch', out.stdout).group(1))
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    exits = [int(code) for code in re.findall(r'exited with code (-?[0-9]+)', out.stdout)]
    window = sampler.window
    ticks = (window[-1] - window[0]) * metrics['real_time_factor'] * 100.0 if len(window) > 1 else 0
    cpu_per_tick, per_tick = sampler.per_tick(ticks)
    return {'cpu_per_tick': cpu_per_tick, 'per_tick': per_tick, 'rtf': metrics['real_time_factor'],
            'started': started, 'graph': checked, 'completed': metrics['verdict'] == 'completed',
            'lost': len(metrics['lost_agents']), 'failed_nodes': sum(code != 0 for code in exits),
            'p50': metrics['tick_wall_p50_ms'],
            'p99': metrics['tick_wall_p99_ms'], 'ready': ready,
            'rss': max(sampler.rss) if sampler.rss else None, 'misses': metrics['deadline_misses'],
            'age_p50': metrics['neighbour_age_p50_ms'], 'age_p99': metrics['neighbour_age_p99_ms']}


def attribute(per_tick: dict[tuple[str, str, str], float], n: int, suffix: str = '') -> None:
    """Where a tick's cost goes, per process role and thread kind (common.THREAD_KINDS):
    CPU, context switches (voluntary: the thread waited for something; involuntary: it was
    preempted) and run-queue wait (runnable, no core free), each per tick."""
    units = {'cpu': (1e6, 'us'), 'voluntary': (1.0, '1'), 'involuntary': (1.0, '1'), 'runqueue': (1e6, 'us')}
    names = {'cpu': 'cpu', 'voluntary': 'voluntary_switches', 'involuntary': 'involuntary_switches',
             'runqueue': 'runqueue_wait'}
    for (role, kind, counter), value in sorted(per_tick.items()):
        if kind in THREAD_KINDS:
            scale, unit = units[counter]
            emit(f'lockstep_{names[counter]}_per_tick_{role}_{kind}{suffix}', round(value * scale, 2), unit,
                 agents=n)


def report(r: dict, n: int, suffix: str = '') -> None:
    """The figures of one lockstep flight; ``suffix`` '_composed' for composed agents."""
    emit(f'lockstep_real_time_factor{suffix}', round(r['rtf'], 3), 'x', agents=n)
    emit(f'lockstep_tick_wall_p50{suffix}', round(r['p50'], 3), 'ms', agents=n)
    emit(f'lockstep_tick_wall_p99{suffix}', round(r['p99'], 3), 'ms', agents=n)
    emit(f'startup_to_ready{suffix}', round(r['ready'], 2), 's', agents=n)
    emit(f'startup_to_first_tick{suffix}', round(r['started'], 2), 's', agents=n)
    emit(f'flight_completed{suffix}', int(r['completed']), '', agents=n)
    emit(f'flight_agents_lost{suffix}', r['lost'], 'agents', agents=n)
    emit(f'flight_nodes_failed{suffix}', r['failed_nodes'], 'nodes', agents=n)
    if r['rss'] is not None:
        emit(f'agent_process_rss{suffix}', round(r['rss'], 1), 'MB', agents=n)
    for role, micros in sorted(r['cpu_per_tick'].items()):
        emit(f'lockstep_cpu_per_tick_{role}{suffix}', round(micros, 1), 'us', agents=n)
    emit(f'lockstep_cpu_per_tick_total{suffix}', round(sum(r['cpu_per_tick'].values()), 1), 'us', agents=n)
    attribute(r['per_tick'], n, suffix)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--agents', default='3,6,12,16,24,32')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds per run')
    parser.add_argument('--composed-agents', default='16,32,64,128',
                        help='agent counts flown composed (--agents-per-process auto); "" for none')
    parser.add_argument('--realtime-agents', default='16',
                        help='agent counts flown free-running at real time (--realtime); "" for none')
    parser.add_argument('--live-agents', default='16',
                        help='agent counts flown lockstep with and without --live, alternately '
                             '(the live view\'s cost); "" for none')
    parser.add_argument('--repeats', type=int, default=2, help='A/B pairs per --live-agents count')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        per_process: dict[int, float] = {}
        for n in (int(v) for v in args.agents.split(',') if v):
            r = fly(n, args.duration, Path(tmp))
            per_process[n] = r['rtf']
            report(r, n)
        composed = [int(v) for v in args.composed_agents.split(',') if v]
        for n in composed:
            r = fly(n, args.duration, Path(tmp), extra=('--agents-per-process', 'auto'), tag='c',
                    graph=n == max(composed))
            report(r, n, '_composed')
            if n in per_process:
                emit('lockstep_composed_speedup', round(r['rtf'] / per_process[n], 2), 'x', agents=n)
            if r['graph']:
                emit('graph_check_exit_code_composed', r['graph']['code'], '', agents=n)
                emit('graph_check_wall_composed', round(r['graph']['wall'], 2), 's', agents=n)
                if r['graph']['code'] != 0:
                    print(f'formation graph on {n} composed agents: {r["graph"]["tail"]}', file=sys.stderr)
        for n in (int(v) for v in args.realtime_agents.split(',') if v):
            r = fly(n, args.duration, Path(tmp), realtime=True)
            emit('realtime_real_time_factor', round(r['rtf'], 3), 'x', agents=n)
            emit('realtime_neighbour_age_p50', round(r['age_p50'], 3), 'ms', agents=n)
            emit('realtime_neighbour_age_p99', round(r['age_p99'], 3), 'ms', agents=n)
            emit('realtime_deadline_misses', r['misses'], 'ticks', agents=n)
        for n in (int(v) for v in args.live_agents.split(',') if v):
            rtf: dict[str, list[float]] = {'without_live': [], 'with_live': []}
            for k in range(args.repeats):  # interleaved: both see the same machine
                rtf['without_live'].append(fly(n, args.duration, Path(tmp), tag=f'a{k}')['rtf'])
                rtf['with_live'].append(fly(n, args.duration, Path(tmp), extra=('--live', '--port', '18700'),
                                            tag=f'b{k}')['rtf'])
            for name, values in rtf.items():
                emit(f'lockstep_real_time_factor_{name}', round(sorted(values)[len(values) // 2], 3), 'x',
                     agents=n)
    return 0


if __name__ == '__main__':
    sys.exit(main())
