"""The core is ROS-free: every formation_core module imports with rclpy made unimportable;
no module of the project imports itself back through others (no import cycle); no function
in src/, bench/ or scripts/ is longer than a screen."""

import ast
import importlib
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

import formation_core

sys.path.insert(0, str(ROOT / 'scripts'))
import architecture_diagram  # noqa: E402  (scripts/ is no package)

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


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle_and_only_one():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []


def _module_imports(src: Path) -> dict[str, set[str]]:
    """module -> the project modules it imports (scripts/architecture_diagram.py reads them;
    the generated interfaces, which import nothing of ours, left out)."""
    imports = architecture_diagram.module_imports(src)
    return {module: {t for t in targets if t in imports} for module, targets in imports.items()}


def test_no_module_of_the_project_imports_itself_back_through_others():
    imports = _module_imports(ROOT / 'src')
    assert len(imports) > 60 and 'formation_tools.ros2.views' in imports['formation_tools.ros2.verbs.node']
    assert _cycles(imports) == []



LONGEST_FUNCTION = 60
"""[lines] from ``def`` to the last line of the body, docstring included"""


def _long_functions(tree: ast.AST, where: str) -> list[str]:
    return [f'{where}:{node.lineno} {node.name}: {node.end_lineno - node.lineno + 1} lines'
            for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            and node.end_lineno - node.lineno + 1 > LONGEST_FUNCTION]


def test_the_length_rule_finds_a_long_function_and_only_that():
    body = ''.join(f'    x{i} = {i}\n' for i in range(LONGEST_FUNCTION))
    tree = ast.parse(f'def long():\n{body}\ndef short():\n    return 1\n')
    assert _long_functions(tree, 'm.py') == [f'm.py:1 long: {LONGEST_FUNCTION + 1} lines']


def test_no_function_of_the_product_is_longer_than_a_screen():
    """Longer means a part of it deserves a name (docs/architecture.md, Habits): the
    packages, the benchmarks and the scripts (the tests' narratives may run longer)."""
    found = []
    paths = [*(ROOT / 'src').glob('*/*/**/*.py'), *(ROOT / 'bench').glob('*.py'), *(ROOT / 'scripts').glob('*.py')]
    for path in sorted(paths):
        found += _long_functions(ast.parse(path.read_text()), str(path.relative_to(ROOT)))
    assert found == []

CLI_PROBE = '''
import sys
from formation_tools.cli import build_parser
build_parser().parse_args(['check', 'x.yaml'])
heavy = sorted(m for m in ('numpy', 'scipy', 'numba', 'rclpy', 'matplotlib', 'mcap') if m in sys.modules)
assert not heavy, heavy
'''


@pytest.mark.flight
def test_the_cli_parses_its_arguments_without_the_heavy_libraries():
    """``formation --help``, a typo or a usage error cost only the parser (0.2 s here, 3 s
    when every verb's imports came first): each verb imports what it needs when it runs."""
    done = subprocess.run([sys.executable, '-c', CLI_PROBE], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_the_package_diagram_in_the_docs_is_the_one_the_code_draws():
    """docs/architecture.md's package diagram: rerun scripts/architecture_diagram.py --write
    when this fails (an import between packages came or went)."""
    text = architecture_diagram.DOC.read_text()
    assert architecture_diagram.diagram() in text
    assert 'formation_ros -->' in architecture_diagram.diagram()
    assert 'formation_core -->' not in architecture_diagram.diagram()  # the core imports no package


def test_every_function_the_data_path_diagrams_name_exists():
    """The data-path diagrams of docs/architecture.md name ``package.module:Qualified.name``
    for each step: every one resolves, so the drawing cannot keep a step the code lost."""
    text = architecture_diagram.DOC.read_text()
    section = text[text.index('## Two data paths'):text.index('## Processes')]
    named = re.findall(r'(formation_\w+(?:\.\w+)*):([A-Za-z_][\w.]*)', section)
    assert len(named) >= 16, named
    for module, qualified in named:
        target = importlib.import_module(module)
        for part in qualified.split('.'):
            target = getattr(target, part)  # AttributeError names the missing step
