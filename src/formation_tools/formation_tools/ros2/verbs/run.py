"""``ros2 run PKG EXE [args]``: exec a package's executable from the ament index."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from formation_tools.ros2.api import Ros2Error


def package_prefix(package: str) -> Path | None:
    """Prefix holding ``package`` in the ament index (first on AMENT_PREFIX_PATH)."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and (Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
                       / package).is_file():
            return Path(prefix)
    return None


def executable_path(package: str, executable: str) -> Path:
    """The executable's path; Ros2Error with ros2cli's text if there is not exactly one."""
    prefix = package_prefix(package)
    if prefix is None:
        raise Ros2Error(f"Package '{package}' not found")
    base = prefix / 'lib' / package
    matches = sorted(p for p in base.rglob(executable)
                     if p.is_file() and os.access(p, os.X_OK) and not
                     any(part.startswith('.') for part in p.relative_to(base).parts[:-1]))
    if not matches:
        raise Ros2Error('No executable found')
    if len(matches) > 1:
        raise Ros2Error('Multiple executables found:' + ''.join(f'\n- {m}' for m in matches))
    return matches[0]


def run(args: argparse.Namespace) -> int:
    """``ros2 run PACKAGE EXECUTABLE [ARGS]``: become that executable (exec)."""
    found = executable_path(args.package_name, args.executable_name)
    # exec: the node takes this process (and its process group and signals) over
    os.execv(str(found), [str(found), *args.argv])


def register(sub: argparse._SubParsersAction) -> None:
    """Add this verb group and its verbs to the ``ros2`` parser."""
    parser = sub.add_parser('run', help='Run a package specific executable')
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument('argv', nargs=argparse.REMAINDER,
                        help='Pass arbitrary arguments to the executable')
    parser.set_defaults(func=run)
