"""The core is ROS-free: every formation_core module imports with rclpy made unimportable."""

import pkgutil
import subprocess
import sys

import pytest

import formation_core

PROBE = '''
import importlib, sys
sys.modules["rclpy"] = None  # any "import rclpy" now raises ImportError
for name in sys.argv[1:]:
    importlib.import_module(name)
leaked = sorted(m for m, module in sys.modules.items()
                if module is not None and m.split(".")[0] in ("rclpy", "rosidl_runtime_py", "rmw"))
assert not leaked, leaked
'''


@pytest.mark.flight
def test_every_core_module_imports_without_ros():
    names = [f'formation_core.{m.name}' for m in pkgutil.iter_modules(formation_core.__path__)]
    assert len(names) > 10
    done = subprocess.run([sys.executable, '-c', PROBE, *names], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
