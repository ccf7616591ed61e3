"""Shared test helpers. Tests run inside the built workspace (make test)."""

from __future__ import annotations

import _posixsubprocess
import copy
import os
import subprocess
from pathlib import Path

import pytest
import yaml
from hypothesis import settings

# make test draws the same cases every run (a CI failure is the code's, and it repeats);
# make fuzz explores new ones (HYPOTHESIS_PROFILE=explore)
settings.register_profile('repeatable', derandomize=True, print_blob=True)
settings.register_profile('explore', derandomize=False, max_examples=5000, print_blob=True)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'repeatable'))

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
FIXTURES = ROOT / 'tests' / 'fixtures' / 'rosbag2'
"""MCAP files written by real rosbag2 (their README says what each holds)"""
NO_SKIPS_ENV = 'FORMATION_NO_SKIPS'
"""set (CI: .ci/run): a test that skips fails instead, with its reason (a machine that
should run everything must not pass by running less)"""


def with_changes(data: dict, changes: dict[str, object]) -> dict:
    """A copy of scenario ``data`` with ``changes`` applied, each key a dotted path into the
    YAML (``'timing.duration'``, ``'graph.switches.0.at'``: a number indexes a list). The
    last key may be new; an earlier one that does not exist fails here, naming the path."""
    out = copy.deepcopy(data)
    for path, value in changes.items():
        node, keys = out, path.split('.')
        for key in keys[:-1]:
            try:
                node = node[int(key)] if isinstance(node, list) else node[key]
            except (KeyError, IndexError, ValueError):
                raise KeyError(f'{path}: the scenario has no {key!r} there') from None
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    return out


def shipped(name: str, changes: dict[str, object] | None = None) -> dict:
    """The shipped scenario ``config/<name>.yaml`` as data, with :func:`with_changes`."""
    return with_changes(yaml.safe_load((CONFIG / f'{name}.yaml').read_text()), changes or {})


def scenario_text(data: dict) -> str:
    """Scenario ``data`` as the YAML a file would hold (keys in their order)."""
    return yaml.safe_dump(data, sort_keys=False)


FLIGHT = 'flight'
"""The marker of a test that starts processes (nodes, the formation or ros2 command, a Dask
cluster): `make test-fast` runs every test without it."""


SOLO = 'solo'
"""The marker of a flight that needs the machine to itself: its claim depends on the wall
clock's pace (free-running flights, stalls timed against the silence rule)
or on machine-wide state (every file in /dev/shm, network namespaces, 40 processes).
`make test` runs the other flights two at a time and these after them, one at a time."""


def pytest_configure(config):
    config.addinivalue_line('markers', f'{FLIGHT}: the test starts processes (deselected by make test-fast)')
    config.addinivalue_line('markers', f'{SOLO}: a flight run alone on the machine (make test: after the others)')


def pytest_collection_modifyitems(config, items):
    """A `solo` test must be a `flight` too: make test-fast would run it beside others.
    Tests that use one module-scoped fixture (a flight, a long engine run) go to one xdist
    worker (`--dist loadgroup`), so that the fixture runs once, not once per worker."""
    loose = [item.nodeid for item in items if item.get_closest_marker(SOLO) and not item.get_closest_marker(FLIGHT)]
    if loose:
        raise pytest.UsageError(f'marked {SOLO} but not {FLIGHT}: ' + ', '.join(loose))
    for item in items:
        shared = _module_fixture(item)
        if shared is not None:
            item.add_marker(pytest.mark.xdist_group(f'{item.module.__name__}.{shared}'))


def _module_fixture(item: pytest.Item) -> str | None:
    """The first module-scoped fixture ``item`` uses, if any."""
    defs = item._fixtureinfo.name2fixturedefs  # type: ignore[attr-defined]  # pytest's own record
    return next((name for name in item.fixturenames if name in defs and defs[name][-1].scope == 'module'),
                None)


def _refusing_processes(item: pytest.Item) -> pytest.MonkeyPatch:
    """Every way a Python process starts another made to fail the test, naming the command:
    subprocess (fork_exec, or posix_spawn), multiprocessing's spawn and forkserver
    (fork_exec), fork."""

    def refuse(what: str) -> None:
        pytest.fail(f'{item.nodeid} starts a process ({what[:200]}): mark it '
                    f'@pytest.mark.{FLIGHT}', pytrace=False)

    def refuse_exec(args, *rest, **kwargs):
        refuse(' '.join(os.fsdecode(a) for a in args or ()))

    patch = pytest.MonkeyPatch()
    patch.setattr(subprocess, '_fork_exec', refuse_exec)
    patch.setattr(_posixsubprocess, 'fork_exec', refuse_exec)
    patch.setattr(os, 'posix_spawn', lambda path, args, *a, **k: refuse_exec(args))
    patch.setattr(os, 'posix_spawnp', lambda path, args, *a, **k: refuse_exec(args))
    patch.setattr(os, 'fork', lambda: refuse('os.fork()'))
    return patch


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    """A test not marked `flight` that starts a process fails, in its own code and in its
    fixtures of every scope (set up with it): the marker is what keeps `make test-fast`
    fast, so it must be on every test that needs it."""
    patch = None if item.get_closest_marker(FLIGHT) else _refusing_processes(item)
    yield
    if patch is not None:
        patch.undo()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """See :func:`pytest_runtest_setup`."""
    patch = None if item.get_closest_marker(FLIGHT) else _refusing_processes(item)
    yield
    if patch is not None:
        patch.undo()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under NO_SKIPS_ENV, a skip (a skipif mark or pytest.skip in any phase) is a failure."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and os.environ.get(NO_SKIPS_ENV) and not hasattr(report, 'wasxfail'):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        report.outcome = 'failed'
        report.longrepr = f'skipped, and {NO_SKIPS_ENV} is set: {reason}'


@pytest.fixture
def cyclic_text() -> str:
    return (CONFIG / 'paper_cyclic.yaml').read_text()


@pytest.fixture
def cyclic_data(cyclic_text: str) -> dict:
    return yaml.safe_load(cyclic_text)


@pytest.fixture(scope='session', autouse=True)
def ros2_daemons(tmp_path_factory):
    """The ros2 subset's discovery daemons of this session live in its own directory and
    are all stopped at its end (none outlives `make test`)."""
    os.environ['FORMATION_ROS2_DAEMON_DIR'] = str(tmp_path_factory.mktemp('ros2-daemons'))
    os.environ['FORMATION_ROS2_DAEMON_IDLE'] = '300'
    yield
    from formation_tools.ros2.daemon import stop_all
    stop_all()
