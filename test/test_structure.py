"""The package's structure: layers, no import cycles, module and function sizes (static; no
import of the modules)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / 'slq_mpc'
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
#: larger on purpose, with the reason
MODULE_EXCEPTIONS = {
    'bags/bagfile.py': 'the rosbag2 MCAP container: writer, reader, metadata and QoS '
                       'records share one format description',
    'ros/controller_node.py': 'the controller node: interfaces, lifecycle, control tick and '
                              'outputs of one node; settings, statistics and lockstep are '
                              'modules of their own',
    'ros/planner_node.py': 'the planner node: interfaces, goal handling, worker and outputs '
                           'of one node; settings and lockstep are modules of their own',
    'experiments/demo.py': 'the demo command: one run, its monitor, its summary and the '
                           'command line',
}
#: the ROS-free core: none of these import rclpy or the layers above them
CORE = ('core', 'models', 'mpc', 'sim')
ABOVE_CORE = ('slq_mpc.ros', 'slq_mpc.experiments', 'slq_mpc.bench', 'slq_mpc.bags')


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob('*.py')):
        rel = path.relative_to(ROOT).with_suffix('')
        name = '.'.join(rel.parts)
        out[name[:-len('.__init__')] if name.endswith('.__init__') else name] = path
    return out


def _top_level_imports(path: Path, modules: dict) -> set[str]:
    """Modules of the package imported at module level (not inside functions)."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    out = set()
    for node in tree.body:
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        out |= {n for n in names if n in modules}
    return out


def _all_imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_structure_has_no_import_cycles():
    modules = _modules()
    graph = {m: _top_level_imports(p, modules) - {m} for m, p in modules.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                raise AssertionError('import cycle: ' + ' -> '.join(stack + [m, d]))
            if d not in state:
                visit(d, stack + [m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])


@pytest.mark.parametrize('layer', CORE)
def test_structure_core_is_ros_free_and_below_the_tools(layer):
    for path in sorted((PKG / layer).rglob('*.py')):
        for name in _all_imports(path):
            assert not name.startswith(('rclpy', *ABOVE_CORE)), (str(path), name)
            assert not name.endswith('_msgs.msg'), (str(path), name)


def test_structure_no_node_imports_another_node():
    nodes = {p.stem for p in (PKG / 'ros').glob('*_node.py')}
    for path in (PKG / 'ros').glob('*_node.py'):
        for name in _all_imports(path):
            other = name.rsplit('.', 1)[-1]
            assert other not in nodes - {path.stem}, (path.name, name)


def test_structure_module_and_function_sizes():
    too_long, long_functions = [], []
    for path in sorted(PKG.rglob('*.py')):
        rel = str(path.relative_to(PKG))
        text = path.read_text(encoding='utf-8')
        if len(text.splitlines()) > MAX_MODULE_LINES and rel not in MODULE_EXCEPTIONS:
            too_long.append(f'{rel}: {len(text.splitlines())} lines')
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append(f'{rel}:{node.name}: {n} lines')
    assert not too_long, too_long
    assert not long_functions, long_functions


def test_structure_exceptions_are_still_needed():
    for rel in MODULE_EXCEPTIONS:
        n = len((PKG / rel).read_text(encoding='utf-8').splitlines())
        assert n > MAX_MODULE_LINES, f'{rel} has {n} lines: drop its exception'
