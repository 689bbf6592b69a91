"""Layout of slq_mpc.bench: no import cycles, no use of another module's private names, and
modules and functions of a readable size."""
import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
BENCH = ROOT / 'slq_mpc' / 'bench'
MODULES = {f'slq_mpc.bench.{f.stem}': f for f in sorted(BENCH.glob('*.py'))
           if f.stem != '__init__'}


def _imports(tree: ast.AST) -> dict[str, set[str]]:
    """{bench module: names taken from it} of every import in ``tree`` (nested ones too);
    the empty name stands for the module object itself."""
    out: dict[str, set[str]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES:
                    out.setdefault(a.name, set()).add('')
        elif isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                sub = f'{node.module}.{a.name}'
                if sub in MODULES:
                    out.setdefault(sub, set()).add('')
                elif node.module in MODULES:
                    out.setdefault(node.module, set()).add(a.name)
    return out


def _module_aliases(tree: ast.AST) -> dict[str, str]:
    """{local name: bench module} of the modules imported as objects."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                if f'{node.module}.{a.name}' in MODULES:
                    out[a.asname or a.name] = f'{node.module}.{a.name}'
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    out[a.asname] = a.name
    return out


TREES = {name: ast.parse(f.read_text(encoding='utf-8')) for name, f in MODULES.items()}
GRAPH = {name: set(_imports(tree)) - {name} for name, tree in TREES.items()}


def test_bench_modules_import_no_cycle():
    state: dict[str, int] = {}

    def visit(mod, path):
        if state.get(mod) == 1:
            pytest.fail('import cycle: ' + ' -> '.join(path + [mod]))
        if state.get(mod) == 2:
            return
        state[mod] = 1
        for dep in sorted(GRAPH[mod]):
            visit(dep, path + [mod])
        state[mod] = 2

    for mod in sorted(GRAPH):
        visit(mod, [])
    assert 'slq_mpc.bench.peers' not in GRAPH['slq_mpc.bench.precision']


@pytest.mark.parametrize('name', sorted(MODULES))
def test_bench_modules_use_no_private_name_of_another(name):
    tree = TREES[name]
    for mod, names in _imports(tree).items():
        assert not any(n.startswith('_') for n in names), (name, mod, names)
    aliases = _module_aliases(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                node.value.id in aliases:
            assert not node.attr.startswith('_'), (name, aliases[node.value.id], node.attr)


@pytest.mark.parametrize('path', sorted(MODULES.values()) + [
    ROOT / 'slq_mpc' / 'models' / 'tasks.py'], ids=lambda p: p.name)
def test_bench_module_and_function_sizes(path):
    text = path.read_text(encoding='utf-8')
    assert len(text.splitlines()) <= 400, path.name
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            assert node.end_lineno - node.lineno + 1 <= 60, (path.name, node.name)
