"""Every package.xml lists what its package imports (a real Jazzy install resolves
dependencies from package.xml alone: rosdep, colcon's build order, bloom)."""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PYTHON_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'mpl_toolkits': 'python3-matplotlib',
               'numba': 'python3-numba',
               'lz4': 'python3-lz4', 'zstandard': 'python3-zstandard', 'mcap': 'python3-mcap',
               'foxglove': 'python3-foxglove-sdk-pip', 'distributed': 'python3-distributed',
               'tqdm': 'python3-tqdm'}
"""import name -> rosdep key; a ROS package is imported under its own name"""
DEPEND_TAGS = ('depend', 'exec_depend', 'build_export_depend')
PACKAGES = sorted(p.parent for p in SRC.glob('*/package.xml') if (p.parent / 'setup.py').exists())


def imported(package: Path) -> set[str]:
    """Top-level modules the package's own modules import (not the stdlib, not itself)."""
    out: set[str] = set()
    for path in (package / package.name).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                out |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.add(node.module.split('.')[0])
    return {m for m in out if m not in sys.stdlib_module_names and m != package.name}


def declared(package: Path) -> set[str]:
    root = ElementTree.parse(package / 'package.xml').getroot()
    return {e.text.strip() for tag in DEPEND_TAGS for e in root.iter(tag) if e.text}


@pytest.mark.parametrize('package', PACKAGES, ids=[p.name for p in PACKAGES])
def test_package_xml_lists_every_import(package):
    missing = sorted(PYTHON_KEYS.get(m, m) for m in imported(package)
                     if PYTHON_KEYS.get(m, m) not in declared(package))
    assert not missing, f'{package.name}/package.xml lacks <exec_depend> for {missing}'


def test_the_check_sees_imports():
    assert PACKAGES and {'numpy', 'rclpy'} <= imported(SRC / 'formation_ros')
