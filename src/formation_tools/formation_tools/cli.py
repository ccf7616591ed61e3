"""``formation``: check, simulate and fly scenarios, and study their logs.

Exit codes: 0 success, 1 a run or tool failed, 2 bad input (invalid scenario, bad
arguments, unreadable log). No traceback reaches the user for bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from formation_core.scenario import Scenario, ScenarioError, load_scenario
from formation_log.reader import LogError, read_states

EXIT_OK, EXIT_FAILED, EXIT_INVALID = 0, 1, 2


def _load(path: str) -> Scenario:
    return load_scenario(path)


def cmd_check(args: argparse.Namespace) -> int:
    scenario = _load(args.scenario)
    props = scenario.graph.properties()
    print(f'{args.scenario}: valid scenario {scenario.name!r}')
    print(f'  agents ({scenario.n_agents}): {", ".join(scenario.agents)}'
          f'; leader: {scenario.leader or "none"}')
    print(f'  edges ({len(scenario.graph.edges)}): '
          + ', '.join(f'{e.sender}->{e.receiver}' + (f' ({e.weight:g})' if e.weight != 1 else '')
                      for e in scenario.graph.edges))
    print(f'  strongly connected: {"yes" if props.strongly_connected else "no"}'
          f'; spanning tree: {"yes" if props.has_spanning_tree else "no"}'
          f'; balanced: {"yes" if props.balanced else "no"}')
    eig = ', '.join(f'{e.real:.4g}' + (f'{e.imag:+.4g}j' if abs(e.imag) > 1e-12 else '')
                    for e in props.eigenvalues)
    print(f'  Laplacian eigenvalues: {eig}')
    print(f'  algebraic connectivity: {props.algebraic_connectivity:.4g}')
    print('  formation offsets [m]: ' + ', '.join(
        f'{a} ({d[0]:+.3f}, {d[1]:+.3f})' for a, d in zip(scenario.agents, scenario.offsets)))
    t = scenario.timing
    print(f'  timing: {t.duration:g} s, control {t.control_rate:g} Hz, physics {t.physics_rate:g} Hz')
    return EXIT_OK


def report(mcap: Path, out: Path | None = None) -> int:
    """Analyse a run's log: metrics.json, figures and the terminal table."""
    from formation_tools.analysis import analyze, metrics_table
    metrics, figures = analyze(mcap, out)
    where = (out or mcap.parent).resolve()
    print(f'metrics ({where / "metrics.json"}):')
    print(metrics_table(metrics))
    if figures:
        print(f'figures: {", ".join(p.name for p in figures)} in {where}')
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace) -> int:
    from formation_tools.simulate import simulate
    scenario = _load(args.scenario)
    out = Path(args.out)
    path = simulate(scenario, out)
    print(f'formation simulate: {scenario.name}: wrote {path}')
    return report(path) if not args.no_analysis else EXIT_OK


def cmd_fly(args: argparse.Namespace) -> int:
    from formation_tools.fly import FlyError, FlyOptions, fly
    scenario = _load(args.scenario)
    if args.rate is not None and args.rate < 0:
        print('formation fly: --rate must be >= 0', file=sys.stderr)
        return EXIT_INVALID
    if args.domain is not None and not 0 <= args.domain <= 232:
        print(f'formation fly: --domain must be 0..232 (got {args.domain})', file=sys.stderr)
        return EXIT_INVALID
    out = Path(args.out) if args.out else Path('runs') / time.strftime('%Y%m%d-%H%M%S')
    options = FlyOptions(out_dir=out, rate=args.rate or 0.0, realtime=args.realtime,
                         domain=args.domain, ready_timeout=args.ready_timeout,
                         on_node_exit=args.on_node_exit, respawn=args.respawn)
    try:
        code = fly(scenario, options)
    except FlyError as exc:
        print(f'formation fly: {exc}', file=sys.stderr)
        return EXIT_FAILED
    mcap = out / 'run.mcap'
    # a run that lost a node still flew to the end (on-node-exit continue): analyse it too
    if mcap.is_file() and code in (EXIT_OK, EXIT_FAILED) and not args.no_analysis:
        try:
            report(mcap)
        except LogError as exc:
            print(f'formation fly: the log could not be analysed: {exc}', file=sys.stderr)
            return EXIT_FAILED
    if mcap.is_file():
        print(f'results: {out.resolve()}')
    return code


def cmd_analyze(args: argparse.Namespace) -> int:
    return report(Path(args.run), Path(args.out) if args.out else None)


def compare_logs(path_a: Path, path_b: Path) -> dict[str, float | int | list[str]]:
    """Max position difference [m] of the ground truth two logs share (same vehicle, same
    stamp)."""
    a, b = read_states(path_a), read_states(path_b)
    for path, track in ((path_a, a), (path_b, b)):
        if track is None:
            raise LogError(f'{path}: no /formation/states (the ground truth runs are compared on)')
    common = [agent for agent in a.agents if agent in b.agents]
    if not common:
        raise LogError(f'{path_a} and {path_b} share no vehicle')
    stamps, ia, ib = np.intersect1d(a.stamps, b.stamps, return_indices=True)
    ca = [a.agents.index(v) for v in common]
    cb = [b.agents.index(v) for v in common]
    worst = 0.0
    if len(stamps):
        diff = np.linalg.norm(a.states[ia][:, ca, :3] - b.states[ib][:, cb, :3], axis=2)
        worst = float(diff.max())
    return {'max_position_difference_m': worst, 'samples': int(len(stamps)) * len(common),
            'topics': common, 'only_in_a': [v for v in a.agents if v not in b.agents],
            'only_in_b': [v for v in b.agents if v not in a.agents],
            'unmatched_samples': (len(a.stamps) + len(b.stamps) - 2 * len(stamps)) * len(common)}


def cmd_compare(args: argparse.Namespace) -> int:
    result = compare_logs(Path(args.run_a), Path(args.run_b))
    print(f'compared {result["samples"]} vehicle states of {len(result["topics"])} vehicles')
    print(f'max position difference: {result["max_position_difference_m"]:.3e} m')
    for key in ('only_in_a', 'only_in_b'):
        if result[key]:
            print(f'{key.replace("_", " ")}: {", ".join(result[key])}')
    if result['unmatched_samples']:
        print(f'samples with no counterpart: {result["unmatched_samples"]}')
    if args.tolerance is not None and (result['max_position_difference_m'] > args.tolerance
                                       or result['unmatched_samples']):
        print(f'DIFFERENT: beyond the tolerance {args.tolerance:g} m or not the same samples')
        return EXIT_FAILED
    return EXIT_OK


def cmd_params(args: argparse.Namespace) -> int:
    from formation_ros.params import params_file_text, scenario_params
    scenario = _load(args.scenario)
    text = params_file_text(scenario_params(scenario, lockstep=not args.realtime,
                                            rate=args.rate, autostart=True))
    if args.out:
        Path(args.out).write_text(text)
        print(f'wrote {args.out}: start the nodes with  ros2 run PKG EXE --ros-args '
              f'--params-file {args.out} (agents: -r __ns:=/<agent>; all but the sim: '
              '-p use_sim_time:=true)')
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_graph(args: argparse.Namespace) -> int:
    import os

    from formation_tools.graph import read_links, report, target
    scenario, domain = target(args.target)
    domain = args.domain if args.domain is not None else domain
    if domain is None:
        env = os.environ.get('ROS_DOMAIN_ID')
        if not env:
            print('formation graph: no domain: give a run directory of a running flight, '
                  '--domain N, or set ROS_DOMAIN_ID', file=sys.stderr)
            return EXIT_INVALID
        domain = int(env)
    try:
        links = read_links(scenario, domain, args.timeout)
    except RuntimeError as exc:
        print(f'formation graph: {exc}', file=sys.stderr)
        return EXIT_FAILED
    print(f'ROS_DOMAIN_ID={domain}: the live graph of {scenario.name}')
    print(report(links))
    bad = [link.node for link in links if not link.ok]
    if bad:
        print(f'formation graph: the running system differs from the scenario at {", ".join(bad)}',
              file=sys.stderr)
        return EXIT_FAILED
    print('the running system has exactly the scenario\'s communication graph')
    return EXIT_OK


def cmd_recover(args: argparse.Namespace) -> int:
    from formation_log.recover import recover
    try:
        result = recover(args.run, args.out)
    except ValueError as exc:
        print(f'formation recover: {exc}', file=sys.stderr)
        return EXIT_INVALID
    print(f'formation recover: {result.messages} messages on {result.topics} topics '
          f'written to {result.output}')
    print(f'  read {result.bytes_read} of {result.bytes_total} bytes; '
          f'lost the last {result.bytes_lost} bytes ({result.stopped_because})')
    if result.last_log_time_ns is not None:
        print(f'  last message recovered at log time {result.last_log_time_ns * 1e-9:.3f} s')
    return EXIT_OK if result.messages else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='formation', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    check = sub.add_parser('check', help='validate a scenario and print its graph properties')
    check.add_argument('scenario', help='scenario YAML file')
    check.set_defaults(func=cmd_check)

    sim = sub.add_parser('simulate', help='run a scenario in one process and log it to MCAP')
    sim.add_argument('scenario', help='scenario YAML file')
    sim.add_argument('--out', required=True, help='output directory (run.mcap is written there)')
    sim.add_argument('--no-analysis', action='store_true', help='skip metrics and figures')
    sim.set_defaults(func=cmd_simulate)

    fl = sub.add_parser('fly', help='fly a scenario as separate ROS 2 node processes')
    fl.add_argument('scenario', help='scenario YAML file')
    fl.add_argument('--out', help='run directory (default runs/<date-time>)')
    fl.add_argument('--rate', type=float, help='real-time factor to pace at (1.0 = real time); '
                                               'default: as fast as possible (lockstep) or 1.0')
    fl.add_argument('--realtime', action='store_true',
                    help='free-running: nodes on their own clocks, no lockstep')
    fl.add_argument('--domain', type=int, help='ROS_DOMAIN_ID to use (default: a free one)')
    fl.add_argument('--ready-timeout', type=float, default=60.0,
                    help='longest wait for every node to appear [s] (default 60)')
    fl.add_argument('--no-analysis', action='store_true', help='skip metrics and figures')
    fl.add_argument('--on-node-exit', choices=('continue', 'abort'), default='continue',
                    help='an agent or the leader exiting mid-flight: continue (its vehicle flies '
                         'the failsafe, docs/faults.md) or abort the run (default: continue)')
    fl.add_argument('--respawn', action='store_true',
                    help='restart an agent process that exits mid-flight; it rejoins the formation')
    fl.set_defaults(func=cmd_fly)

    rec = sub.add_parser('recover', help='finalize what an unfinished (killed) MCAP file holds')
    rec.add_argument('run', help='the unfinished MCAP file')
    rec.add_argument('--out', help='recovered file (default: <name>.recovered.mcap)')
    rec.set_defaults(func=cmd_recover)

    an = sub.add_parser('analyze', help='metrics.json, figures and a table of a run.mcap')
    an.add_argument('run', help='a rosbag2-layout MCAP file')
    an.add_argument('--out', help='output directory (default: beside the file)')
    an.set_defaults(func=cmd_analyze)

    gr = sub.add_parser('graph', help="check a running flight's ROS graph against its scenario")
    gr.add_argument('target', help='the run directory of a running formation fly, or a scenario file')
    gr.add_argument('--domain', type=int, help='ROS_DOMAIN_ID of the flight (default: the run '
                                               "directory's, else $ROS_DOMAIN_ID)")
    gr.add_argument('--timeout', type=float, default=60.0,
                    help='longest wait for the flight\'s nodes to be discovered [s] (default 60)')
    gr.set_defaults(func=cmd_graph)

    prm = sub.add_parser('params', help='write the ROS parameters file of a scenario\'s nodes')
    prm.add_argument('scenario', help='scenario YAML file')
    prm.add_argument('--out', help='file to write (default: standard output)')
    prm.add_argument('--rate', type=float, default=0.0, help='simulator real-time factor (0: unpaced)')
    prm.add_argument('--realtime', action='store_true', help='free-running instead of lockstep')
    prm.set_defaults(func=cmd_params)

    cmp_ = sub.add_parser('compare', help='max trajectory difference of two logs')
    cmp_.add_argument('run_a', help='first run.mcap')
    cmp_.add_argument('run_b', help='second run.mcap')
    cmp_.add_argument('--tolerance', type=float, help='exit 1 when the difference exceeds it [m]')
    cmp_.set_defaults(func=cmd_compare)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(exc, file=sys.stderr)
        return EXIT_INVALID
    except LogError as exc:
        print(f'formation {args.command}: {exc}', file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:
        print(f'formation {args.command}: {exc.strerror or exc}: {exc.filename or ""}',
              file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f'formation {args.command}: interrupted', file=sys.stderr)
        return 130


def entry() -> None:
    """The ``formation`` executable: a process that joined a ROS domain (fly) ends without
    DDS teardown, like every node (formation_ros.spin explains why)."""
    code = main()
    if 'rclpy' in sys.modules:
        from formation_ros.spin import exit_now
        exit_now(code)
    sys.exit(code)


if __name__ == '__main__':
    entry()
