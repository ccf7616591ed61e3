"""``formation``: check, simulate and fly scenarios, and study their logs.

Exit codes: 0 success, 1 a run or tool failed, 2 bad input (invalid scenario, bad
arguments, unreadable log, a run directory that holds a run); ``analyze``, and ``fly`` /
``simulate`` unless ``--no-analysis``, exit with their run's verdict
(``formation_tools.verdicts``): 3 aborted, 6 crashed, 7 no formation, 8 interrupted,
9 degraded (agents lost), 10 overloaded. No traceback reaches the user for bad input.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from formation_ros import exit_codes as X
from formation_tools.options import ON_NODE_EXIT, agents_per_process

if TYPE_CHECKING:
    from formation_core.scenario import Scenario
    from formation_core.scenario.overrides import Override

# Each verb imports what it needs when it runs: the scenario checker alone pulls in scipy
# and numba, so ``formation --help`` (or a typo) would cost a second of imports.


def _overrides(args: argparse.Namespace) -> tuple[Override, ...]:
    """The run's ``--set`` / ``--duration`` / ``--seed``; ScenarioError naming a malformed one."""
    from formation_core.scenario import ScenarioError
    from formation_core.scenario.overrides import KeyPathError, command_line
    try:
        return command_line(args.set, args.duration, args.seed)
    except KeyPathError as exc:
        raise ScenarioError(args.scenario if 'scenario' in args else args.study, [str(exc)]) from None


def _load(args: argparse.Namespace) -> Scenario:
    """The scenario the verb's arguments name, with their overrides."""
    from formation_core.scenario import load_scenario
    return load_scenario(args.scenario, _overrides(args))


def cmd_check(args: argparse.Namespace) -> int:
    """``formation check SCENARIO``: validate it and print its graph's properties and warnings
    (``--print``: the scenario as a run would fly it, its overrides applied, instead)."""
    from formation_tools.check import check
    scenario = _load(args)
    if args.print:
        sys.stdout.write(scenario.source_text)
        return X.OK
    lines, warnings = check(scenario)
    print(f'{args.scenario}: valid scenario {scenario.name!r}')
    for line in lines:
        print(f'  {line}')
    for warning in warnings:
        print(f'warning: {warning}', file=sys.stderr)
    return X.OK


def report(mcap: Path, out: Path | None = None, figures: bool = True) -> int:
    """Analyse a run's log: metrics.json, figures (unless not ``figures``) and the terminal
    table; the verdict's exit code."""
    from formation_tools.analysis import ANALYSIS_STEPS, analyze, metrics_table
    from formation_tools.progress import Progress
    from formation_tools.verdicts import EXIT_CODES, Verdict
    with Progress('analyze', ANALYSIS_STEPS, unit='step') as bar:
        metrics, made = analyze(mcap, out, figures=figures, progress=bar.update)
    where = (out or mcap.parent).resolve()
    print(f'metrics ({where / "metrics.json"}):')
    print(metrics_table(metrics))
    if made:
        print(f'figures: {", ".join(p.name for p in made)} in {where}')
    if metrics.get('rate_note'):
        print(f'formation: {metrics["rate_note"]}', file=sys.stderr)
    verdict = Verdict(metrics['verdict'])
    if verdict is not Verdict.COMPLETED:
        print(f'formation: {verdict.value}: {metrics["verdict_reason"]}', file=sys.stderr)
    return EXIT_CODES[verdict]


def _checked(scenario: Scenario, command: str, force: bool) -> bool:
    """Run ``formation check``'s sampled-loop analysis before a run: print its warnings;
    False (refused, said why) for a diverging loop without ``force``."""
    from formation_tools.check import refusal
    refused, found = refusal(scenario)
    for warning in found:
        print(f'warning: {warning}', file=sys.stderr)
    if refused and not force:
        print(f'formation {command}: {scenario.name}: {refused}', file=sys.stderr)
        return False
    return True


def cmd_simulate(args: argparse.Namespace) -> int:
    """``formation simulate SCENARIO``: the in-process engine run, logged like a flight."""
    from formation_tools.run_dirs import claim
    from formation_tools.simulate import simulate
    scenario = _load(args)
    if not _checked(scenario, 'simulate', args.force):
        return X.BAD_PARAMETERS
    out = claim(Path(args.out), args.overwrite)
    path = simulate(scenario, out)
    print(f'formation simulate: {scenario.name}: wrote {path}')
    return report(path) if not args.no_analysis else X.OK


def cmd_fly(args: argparse.Namespace) -> int:
    """``formation fly SCENARIO``: the distributed run, every node in its own process (or
    agents composed, ``--agents-per-process``); its exit code."""
    from formation_log.run_files import RUN_LOG
    from formation_ros.params import LIVE_PORT
    from formation_tools.fly import FlyError, FlyOptions, fly
    from formation_tools.run_dirs import claim, default_run_dir
    scenario = _load(args)
    if not _checked(scenario, 'fly', args.force):
        return X.BAD_PARAMETERS
    if args.rate is not None and args.rate < 0:
        print('formation fly: --rate must be >= 0', file=sys.stderr)
        return X.BAD_PARAMETERS
    if args.heartbeat is not None and not 0.001 <= args.heartbeat <= 10.0:
        print(f'formation fly: --heartbeat must be 0.001..10 s (got {args.heartbeat:g})', file=sys.stderr)
        return X.BAD_PARAMETERS
    if args.port is not None and not args.live:
        print(f'formation fly: --port {args.port} does nothing without --live (the live view\'s port)',
              file=sys.stderr)
        return X.BAD_PARAMETERS
    if args.realtime and args.rate is not None and args.rate == 0:
        print('formation fly: --realtime --rate 0: a free-running run is paced by the wall clock; '
              'give its real-time factor (> 0, default 1.0), or leave out --realtime to fly '
              'lockstep as fast as possible', file=sys.stderr)
        return X.BAD_PARAMETERS
    if args.domain is not None and not 0 <= args.domain <= 232:
        print(f'formation fly: --domain must be 0..232 (got {args.domain})', file=sys.stderr)
        return X.BAD_PARAMETERS
    out = claim(Path(args.out), args.overwrite) if args.out else claim(default_run_dir(), False)
    options = FlyOptions(out_dir=out, rate=args.rate or 0.0, realtime=args.realtime,
                         domain=args.domain, ready_timeout=args.ready_timeout,
                         on_node_exit=args.on_node_exit, respawn=args.respawn,
                         live_port=(args.port or LIVE_PORT) if args.live else None,
                         heartbeat=args.heartbeat, agents_per_process=args.agents_per_process)
    try:
        code = fly(scenario, options)
    except FlyError as exc:
        print(f'formation fly: {exc}', file=sys.stderr)
        return X.FAILED
    mcap = out / RUN_LOG
    # a run that lost a node still flew to the end (on-node-exit continue): analyse it too
    if mcap.is_file() and code in (X.OK, X.FAILED) and not args.no_analysis:
        from formation_log.reader import LogError
        try:
            verdict = report(mcap)
            code = verdict if code == X.OK else code
        except LogError as exc:
            print(f'formation fly: the log could not be analysed: {exc}', file=sys.stderr)
            return X.FAILED
    if mcap.is_file():
        print(f'results: {out.resolve()}')
    return code


def cmd_analyze(args: argparse.Namespace) -> int:
    """``formation analyze RUN``: metrics and figures of a logged run; its exit code."""
    from formation_log.reader import log_path
    from formation_log.run_files import RUN_LOG
    from formation_tools.run_dirs import RunDirError
    log = log_path(args.run)
    out = Path(args.out) if args.out else None
    if out is not None and (out / RUN_LOG).exists() and (out / RUN_LOG).resolve() != log.resolve():
        raise RunDirError(f'--out {out}: holds another run ({out / RUN_LOG}); its metrics and figures '
                          'would mix with this one\'s: choose another directory')
    return report(log, out, figures=not args.no_figures)


def cmd_scenario_new(args: argparse.Namespace) -> int:
    """``formation scenario new``: write a valid, commented scenario file."""
    import shlex

    from formation_tools.scenario_new import Choices, GeneratorError, scenario_text, warnings
    given = {key: getattr(args, key) for key in ('agents', 'shape', 'spacing', 'graph', 'k', 'p',
                                                 'reference', 'tracking', 'vehicle', 'seed', 'name')}
    choices = Choices(directed=args.directed, **{k: v for k, v in given.items() if v is not None})
    try:
        text = scenario_text(choices)
    except GeneratorError as exc:
        print(f'formation scenario new: {exc}', file=sys.stderr)
        return X.BAD_PARAMETERS
    for warning in warnings(choices):
        print(f'warning: {warning}', file=sys.stderr)
    if args.out is None:
        sys.stdout.write(text)
        return X.OK
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        print(f'formation scenario new: {out} exists: give --overwrite to replace it, or another --out',
              file=sys.stderr)
        return X.BAD_PARAMETERS
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding='utf-8')
    print(f'wrote {out}; check it with  formation check {shlex.quote(str(out))}')
    return X.OK


def cmd_compare(args: argparse.Namespace) -> int:
    """``formation compare A B``: how far apart the ground truth of two runs is."""
    from formation_tools.compare import compare_logs
    result = compare_logs(args.run_a, args.run_b)
    print(f'compared {result.samples} vehicle states of {len(result.agents)} vehicles')
    print(f'max position difference: {result.max_position_difference:.3e} m')
    if result.unmatched_samples:
        print(f'samples with no counterpart: {result.unmatched_samples}')
    problems = result.problems()
    for problem in problems:
        print(f'formation compare: not comparable: {problem}', file=sys.stderr)
    if problems:
        return X.FAILED
    if args.tolerance is not None and (result.max_position_difference > args.tolerance
                                       or result.unmatched_samples):
        print(f'DIFFERENT: beyond the tolerance {args.tolerance:g} m or not the same samples')
        return X.FAILED
    return X.OK


def cmd_params(args: argparse.Namespace) -> int:
    """``formation params SCENARIO``: every node's parameters of the scenario (a params file)."""
    import json

    from formation_log.run_files import RUN_LOG
    from formation_ros.params import params_file_text, scenario_params
    from formation_tools.run_metadata import FLY_FREE_RUNNING, FLY_LOCKSTEP, run_metadata
    scenario = _load(args)
    mode = FLY_FREE_RUNNING if args.realtime else FLY_LOCKSTEP
    if not args.out:
        sys.stdout.write(params_file_text(scenario_params(scenario, lockstep=not args.realtime,
                                                          rate=args.rate, autostart=True)))
        return X.OK
    out = Path(args.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)  # run/params.yaml makes run/, as the docs say
    log = Path(args.log).resolve() if args.log else out.with_name(RUN_LOG)
    meta = out.with_name(out.stem + '.metadata.json')
    meta.write_text(json.dumps(run_metadata(scenario, f'{mode} (started by hand)',
                                            args.rate or (1.0 if args.realtime else 0.0)), indent=1))
    out.write_text(params_file_text(scenario_params(scenario, lockstep=not args.realtime, rate=args.rate,
                                                    autostart=True, log=str(log), metadata=str(meta))))
    print(f'wrote {out} (and {meta.name}, the run metadata the recorder stores in {log.name}); '
          'start each node with  ros2 run PKG EXE --ros-args --params-file FILE  (docs/hand-start.md)')
    return X.OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """``formation sweep STUDY``: run a parameter study (locally or on dask) and plot it."""
    from formation_tools.progress import Progress
    from formation_tools.sweep import StudyError, load_study, plot_study, run_study
    try:
        study = load_study(args.study, _overrides(args))
    except StudyError as exc:
        print(exc, file=sys.stderr)
        return X.BAD_PARAMETERS
    if args.workers < 1:
        print('formation sweep: --workers must be >= 1', file=sys.stderr)
        return X.BAD_PARAMETERS
    out = Path(args.out) if args.out else Path('studies') / study.name
    where = f'the Dask cluster at {args.scheduler}' if args.scheduler else f'{args.workers} local workers'
    print(f'formation sweep: {study.name}: {len(study.cases)} cases on {where} -> {out}')
    with Progress(f'{study.name}', len(study.cases)) as bar:
        table = run_study(study, out, args.workers, args.scheduler, progress=bar.update)
    print(f'results: {table}')
    if args.table:
        from formation_tools.sweep import markdown_table, read_table
        print(markdown_table(study, read_table(table)))
    if not args.no_plots:
        for path in plot_study(study, table, out):
            print(f'figure: {path}')
    return X.OK


def cmd_graph(args: argparse.Namespace) -> int:
    """``formation graph TARGET``: a live flight's subscriptions against the scenario's in-neighbours."""
    import os

    from formation_tools.graph import read_links, report, target
    scenario, domain = target(args.target)
    domain = args.domain if args.domain is not None else domain
    if domain is None:
        env = os.environ.get('ROS_DOMAIN_ID')
        if not env:
            print('formation graph: no domain: give a run directory of a running flight, '
                  '--domain N, or set ROS_DOMAIN_ID', file=sys.stderr)
            return X.BAD_PARAMETERS
        domain = int(env)
    try:
        links = read_links(scenario, domain, args.timeout)
    except RuntimeError as exc:
        print(f'formation graph: {exc}', file=sys.stderr)
        return X.FAILED
    print(f'ROS_DOMAIN_ID={domain}: the live graph of {scenario.name}')
    print(report(links))
    bad = [link.node for link in links if not link.ok]
    if bad:
        print(f'formation graph: the running system differs from the scenario at {", ".join(bad)}',
              file=sys.stderr)
        return X.FAILED
    print('the running system has exactly the scenario\'s communication graph')
    return X.OK


def cmd_recover(args: argparse.Namespace) -> int:
    """``formation recover RUN``: a readable copy of a log its writer never finalized."""
    from formation_log.recover import AlreadyComplete, recover
    from formation_tools.progress import Progress
    try:
        with Progress('recover', 0, unit='B') as bar:
            result = recover(args.run, args.out, progress=bar.update)
    except AlreadyComplete as exc:
        print(f'formation recover: {exc}')
        return X.OK
    except ValueError as exc:
        print(f'formation recover: {exc}', file=sys.stderr)
        return X.BAD_PARAMETERS
    print(f'formation recover: {result.messages} messages on {result.topics} topics '
          f'written to {result.output}')
    if result.original != result.source:
        print(f'  the unfinished original is kept as {result.original}')
    print(f'  read {result.bytes_read} of {result.bytes_total} bytes; '
          f'lost the last {result.bytes_lost} bytes ({result.stopped_because})')
    if result.last_log_time_ns is not None:
        print(f'  last message recovered at log time {result.last_log_time_ns * 1e-9:.3f} s')
    return X.OK


FORCE_HELP = ('run a scenario whose sampled closed loop diverges (refused without it; '
              'formation check says why)')
OVERWRITE_HELP = ('--out may name a directory that holds a run: that run is removed whole first '
                  '(without it such a directory is refused)')


def _override_arguments(parser: argparse.ArgumentParser) -> None:
    """``--set``, ``--duration`` and ``--seed``: a scenario's keys changed for one run."""
    group = parser.add_argument_group('changing the scenario for this run (validated like the file; '
                                      'the run stores the scenario as changed)')
    group.add_argument('--set', action='append', default=[], metavar='KEY.PATH=VALUE',
                       help='set a key as the checker names it, the value read as YAML '
                            '(gains.lambda=2, initial.uav1.position[0]=1.5); repeatable')
    group.add_argument('--duration', type=float, metavar='S', help='timing.duration [s]')
    group.add_argument('--seed', type=int, metavar='N', help='the scenario\'s seed')


def _check_parser(sub: Any) -> None:
    """``formation check``'s arguments."""
    check = sub.add_parser('check', help='validate a scenario and print its graph properties')
    check.add_argument('scenario', help='scenario YAML file')
    check.add_argument('--print', action='store_true',
                       help='print the scenario as a run would fly it (with --set applied)')
    _override_arguments(check)
    check.set_defaults(func=cmd_check)


def _simulate_parser(sub: Any) -> None:
    """``formation simulate``'s arguments."""
    sim = sub.add_parser('simulate', help='run a scenario in one process and log it to MCAP')
    sim.add_argument('scenario', help='scenario YAML file')
    sim.add_argument('--out', required=True, help='output directory (run.mcap is written there)')
    sim.add_argument('--no-analysis', action='store_true', help='skip metrics and figures')
    sim.add_argument('--overwrite', action='store_true', help=OVERWRITE_HELP)
    sim.add_argument('--force', action='store_true', help=FORCE_HELP)
    _override_arguments(sim)
    sim.set_defaults(func=cmd_simulate)


def _agents_per_process(text: str) -> int:
    try:
        return agents_per_process(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _fly_parser(sub: Any) -> None:
    """``formation fly``'s arguments."""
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
    fl.add_argument('--overwrite', action='store_true', help=OVERWRITE_HELP)
    fl.add_argument('--force', action='store_true', help=FORCE_HELP)
    fl.add_argument('--on-node-exit', choices=ON_NODE_EXIT, default=ON_NODE_EXIT[0],
                    help='an agent or the leader exiting mid-flight: continue (its vehicle flies '
                         'the failsafe, docs/faults.md) or abort the run (default: continue)')
    fl.add_argument('--live', action='store_true',
                    help='serve the flight live to the Foxglove app (WebSocket, docs/live.md)')
    fl.add_argument('--port', type=int, default=None,
                    help='the live view\'s port (default 8765)')
    fl.add_argument('--heartbeat', type=float, metavar='SECONDS',
                    help='heartbeat period of every reliable writer: a lost sample is re-sent '
                         'within it (Fast DDS default 3 s; 0.02 held 20 %% packet loss, '
                         'docs/faults.md; costs CPU on a loss-free host)')
    fl.add_argument('--respawn', action='store_true',
                    help='restart an agent process that exits mid-flight; it rejoins the formation')
    fl.add_argument('--agents-per-process', type=_agents_per_process, default=1, metavar='K|auto',
                    help='agents composed into one process, each still its own node (default 1; '
                         'auto: one agent process per core; docs/performance.md)')
    _override_arguments(fl)
    fl.set_defaults(func=cmd_fly)


def _recover_parser(sub: Any) -> None:
    """``formation recover``'s arguments."""
    rec = sub.add_parser('recover', help='finalize what an unfinished (killed) MCAP file holds')
    rec.add_argument('run', help='the unfinished MCAP file, or its run directory')
    rec.add_argument('--out', help='recovered file (default: the unfinished file\'s own name, where '
                     'analyze and ros2 bag info look; the original is kept as <name>.unfinished)')
    rec.set_defaults(func=cmd_recover)


def _analyze_parser(sub: Any) -> None:
    """``formation analyze``'s arguments."""
    an = sub.add_parser('analyze', help='metrics.json, figures and a table of a run.mcap')
    an.add_argument('run', help='a run directory or a rosbag2-layout MCAP file')
    an.add_argument('--out', help='output directory (default: beside the file)')
    an.add_argument('--no-figures', action='store_true',
                    help='metrics.json and the table only (a large run\'s figures take the longest)')
    an.set_defaults(func=cmd_analyze)


def _sweep_parser(sub: Any) -> None:
    """``formation sweep``'s arguments."""
    sw = sub.add_parser('sweep', help='run a parameter study on the engine (docs/studies.md)')
    sw.add_argument('study', help='study YAML file (config/studies/)')
    sw.add_argument('--out', help='results directory (default: studies/<name>); reruns resume there')
    sw.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                    help='local worker processes (default: one per core)')
    sw.add_argument('--scheduler', help='address of a Dask scheduler (tcp://host:8786): run the '
                                        'cases on its cluster instead of locally')
    sw.add_argument('--no-plots', action='store_true', help='only the table')
    sw.add_argument('--table', action='store_true',
                    help='print the results as a Markdown table (the seeds as median (min-max))')
    _override_arguments(sw)
    sw.set_defaults(func=cmd_sweep)


def _graph_parser(sub: Any) -> None:
    """``formation graph``'s arguments."""
    gr = sub.add_parser('graph', help="check a running flight's ROS graph against its scenario")
    gr.add_argument('target', help='the run directory of a running formation fly, or a scenario file')
    gr.add_argument('--domain', type=int, help='ROS_DOMAIN_ID of the flight (default: the run '
                                               "directory's, else $ROS_DOMAIN_ID)")
    gr.add_argument('--timeout', type=float, default=60.0,
                    help='longest wait for the flight\'s nodes to be discovered [s] (default 60)')
    gr.set_defaults(func=cmd_graph)


def _params_parser(sub: Any) -> None:
    """``formation params``'s arguments."""
    prm = sub.add_parser('params', help='write the ROS parameters file of a scenario\'s nodes')
    prm.add_argument('scenario', help='scenario YAML file')
    prm.add_argument('--out', help='file to write, with its run metadata beside it (default: standard '
                     'output, without the recorder)')
    prm.add_argument('--log', help='the recorder\'s output (default: run.mcap beside --out)')
    prm.add_argument('--rate', type=float, default=0.0, help='simulator real-time factor (0: unpaced)')
    prm.add_argument('--realtime', action='store_true', help='free-running instead of lockstep')
    _override_arguments(prm)
    prm.set_defaults(func=cmd_params)


def _scenario_parser(sub: Any) -> None:
    """``formation scenario new``'s arguments."""
    from formation_tools.options import GRAPHS, NEW_SCENARIO, REFERENCES, SHAPES, VEHICLES
    defaults = NEW_SCENARIO
    scenario = sub.add_parser('scenario', help='write scenario files (scenario new)')
    verbs = scenario.add_subparsers(dest='scenario_command', required=True, metavar='VERB')
    new = verbs.add_parser('new', help='write a valid, commented scenario YAML (docs/scenario-format.md)')
    new.add_argument('--agents', type=int, default=defaults.agents,
                     help=f'how many (default {defaults.agents})')
    new.add_argument('--shape', choices=SHAPES, default=defaults.shape, help='the formation\'s shape')
    new.add_argument('--spacing', type=float, default=defaults.spacing,
                     help=f'[m] between neighbours of the shape (default {defaults.spacing:g})')
    new.add_argument('--graph', choices=GRAPHS, default=defaults.graph, help='who hears whom')
    new.add_argument('--directed', action='store_true',
                     help='one-way links (cycle: i hears i-1; default: both ways)')
    new.add_argument('--k', type=int, default=defaults.k,
                     help=f'neighbours per agent of ring and k-nearest (default {defaults.k})')
    new.add_argument('--p', type=float, help='edge probability of random (default 2 ln N / N)')
    new.add_argument('--reference', choices=REFERENCES, default=defaults.reference,
                     help='the centroid\'s trajectory')
    new.add_argument('--tracking', help='tracking.mode: paper, paper_feedforward or consensus '
                                        '(default: paper on hover, consensus on a moving reference; '
                                        'docs/tracking.md)')
    new.add_argument('--vehicle', choices=VEHICLES, default=defaults.vehicle, help='vehicle.preset')
    new.add_argument('--seed', type=int, default=defaults.seed,
                     help='seeds the random shape, graph and initial scatter, and is the scenario\'s seed')
    new.add_argument('--name', help='the scenario\'s name (default: from the shape and graph)')
    new.add_argument('--out', help='file to write (default: standard output)')
    new.add_argument('--overwrite', action='store_true', help='--out may name an existing file')
    new.set_defaults(func=cmd_scenario_new)


def _compare_parser(sub: Any) -> None:
    """``formation compare``'s arguments."""
    cmp_ = sub.add_parser('compare', help='max trajectory difference of two logs')
    cmp_.add_argument('run_a', help='first run (a run directory or its run.mcap)')
    cmp_.add_argument('run_b', help='second run (a run directory or its run.mcap)')
    cmp_.add_argument('--tolerance', type=float, help='exit 1 when the difference exceeds it [m]')
    cmp_.set_defaults(func=cmd_compare)


def build_parser() -> argparse.ArgumentParser:
    """The ``formation`` argument parser, one sub-command per verb."""
    parser = argparse.ArgumentParser(prog='formation', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    _check_parser(sub)
    _simulate_parser(sub)
    _fly_parser(sub)
    _recover_parser(sub)
    _analyze_parser(sub)
    _sweep_parser(sub)
    _graph_parser(sub)
    _params_parser(sub)
    _compare_parser(sub)
    _scenario_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Console script ``formation``: run one sub-command; bad input exits with a message, never a
    traceback."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f'formation {args.command}: interrupted', file=sys.stderr)
        return X.INTERRUPTED
    except Exception as exc:
        return _failed(args.command, exc)


def _failed(command: str, exc: Exception) -> int:
    """The message and exit code of a verb that raised ``exc``: bad input (an invalid
    scenario, an unreadable log, a run directory that holds a run) or a failing file;
    anything else is a bug, raised with its traceback."""
    from formation_core.scenario import ScenarioError
    from formation_log.reader import LogError
    from formation_tools.run_dirs import RunDirError
    if isinstance(exc, ScenarioError):
        print(exc, file=sys.stderr)
        return X.BAD_PARAMETERS
    if isinstance(exc, (LogError, RunDirError)):
        print(f'formation {command}: {exc}', file=sys.stderr)
        return X.BAD_PARAMETERS
    if isinstance(exc, OSError):
        print(f'formation {command}: {exc.strerror or exc}: {exc.filename or ""}', file=sys.stderr)
        return X.FAILED
    raise exc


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
