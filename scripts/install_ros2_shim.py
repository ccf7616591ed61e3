"""Install formation's ros2 CLI subset as .venv/bin/ros2, unless a real ros2cli exists.

Usage: install_ros2_shim.py VENV WORKSPACE. A real ros2cli (a ``ros2`` executable
elsewhere on PATH, or an importable ``ros2cli`` package) is never shadowed: then any
shim from an earlier run is removed instead.
"""

import importlib.util
import os
import shutil
import sys
from pathlib import Path

MARKER = '# formation ros2 CLI subset'


def real_ros2cli(venv_bin: Path) -> str | None:
    path = [p for p in os.environ.get('PATH', '').split(os.pathsep)
            if p and Path(p).resolve() != venv_bin.resolve()]
    found = shutil.which('ros2', path=os.pathsep.join(path))
    if found:
        return found
    if importlib.util.find_spec('ros2cli') is not None:
        return 'the ros2cli Python package'
    return None


def main() -> int:
    venv, workspace = Path(sys.argv[1]), Path(sys.argv[2])
    shim = venv / 'bin' / 'ros2'
    real = real_ros2cli(venv / 'bin')
    if real:
        if shim.exists() and MARKER in shim.read_text(errors='replace'):
            shim.unlink()
        print(f'[bootstrap] a real ros2cli exists ({real}): not installing the ros2 subset')
        return 0
    shim.write_text(f'''#!/usr/bin/env bash
{MARKER}: run, topic, node, param, service, interface, bag, daemon (see docs/ros2-cli.md)
if [ -z "${{COLCON_PREFIX_PATH:-}}" ]; then
  set +u
  . "{workspace}/install/setup.bash"
fi
exec "{venv}/bin/python" -m formation_tools.ros2 "$@"
''')
    shim.chmod(0o755)
    print(f'[bootstrap] installed the ros2 CLI subset as {shim}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
