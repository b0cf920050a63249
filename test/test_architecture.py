# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The package's layers: imports run one way, no cycles, no oversized code.

Layers, lowest first (a module may import its own layer and those below):

    model  ->  contract, errors, procexit, resources, rosenv  ->  config  ->  io, laws
           ->  sim, nodes  ->  graph  ->  tools, testing

``model`` imports nothing of the package outside itself (no ROS, no ament, no
contract); the offline runner (sim) and the node graph (nodes) stand side by side on
the model, neither imports the other; nothing imports a tool, except the modules of
that same tool.
Every import is counted, including those inside functions.
"""

import ast
from pathlib import Path

import pytest

import halfev_ros

PACKAGE_DIR = Path(halfev_ros.__file__).resolve().parent
LAYERS = {
    "model": 0,
    "contract": 1,
    "errors": 1,
    "resources": 1,
    "rosenv": 1,
    "procexit": 1,
    "units": 1,
    "__init__": 1,
    "config": 2,
    "io": 3,
    "laws": 3,      # a role's law as a Python class: run by sim and by nodes alike
    "sim": 4,
    "nodes": 4,
    "graph": 5,
    "tools": 6,
    "testing": 6,   # the public test API: builds on the graph, no tool imports it
}
# packages of one layer that must not import each other
SIDE_BY_SIDE = ({"sim", "nodes"}, {"io", "laws"})
ROS_MODULES = (
    "rclpy",
    "ament_index_python",
    "rosidl_runtime_py",
    "std_msgs",
    "sensor_msgs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "builtin_interfaces",
    "diagnostic_msgs",
    "nav_msgs",
    "lifecycle_msgs",
)
# helpers shared by the tools, not tools themselves
SHARED_TOOL_MODULES = ("halfev_ros.tools.output", "halfev_ros.tools.runargs")
MAX_FUNCTION_LINES = 80
MAX_POSITIONAL = 12   # more: group them (named tuples for the compiled entry points)
MAX_MODULE_LINES = 600


def _modules():
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        rel = path.relative_to(PACKAGE_DIR).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        yield "halfev_ros" + "".join("." + p for p in parts), path


def _checker_only(tree):
    """The import statements under ``if TYPE_CHECKING:``: read by the type checker only."""
    return {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
            and getattr(block.test, "id", getattr(block.test, "attr", "")) == "TYPE_CHECKING"
            for stmt in block.body for n in ast.walk(stmt)}


def _imports(name, path, runtime=False):
    """Absolute names of everything ``path`` (module ``name``) imports; with ``runtime``,
    only what it imports when it runs (not the type checker's imports)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    skip = _checker_only(tree) if runtime else set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            yield mod
            for alias in node.names:
                yield f"{mod}.{alias.name}"


def _top(name):
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _layer(name):
    return LAYERS[_top(name)]


MODULES = dict(_modules())


def _internal_edges(runtime=False):
    for name, path in MODULES.items():
        for target in _imports(name, path, runtime):
            if target.startswith("halfev_ros.") and target in MODULES and target != name:
                yield name, target


def test_every_module_belongs_to_a_layer():
    for name in MODULES:
        parts = name.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS, f"{name}: not in a layer of {sorted(LAYERS)}"


def test_imports_run_one_way():
    wrong = []
    for src, dst in _internal_edges():
        if _layer(dst) > _layer(src):
            wrong.append(f"{src} imports {dst}")
        pair = {_top(src), _top(dst)}
        if len(pair) == 2 and pair in SIDE_BY_SIDE:
            wrong.append(f"{src} imports {dst} (side by side on one layer)")
        if (
            dst.startswith("halfev_ros.tools.")
            and dst not in SHARED_TOOL_MODULES
            and src.split(".")[:3] != dst.split(".")[:3]
        ):
            wrong.append(f"{src} imports the tool {dst}")
    assert not wrong, "\n".join(wrong)


def test_model_knows_nothing_of_ros_or_the_package_above_it():
    wrong = []
    for name, path in MODULES.items():
        if not name.startswith("halfev_ros.model"):
            continue
        for target in _imports(name, path):
            top = target.split(".")[0]
            if top in ROS_MODULES or (
                target.startswith("halfev_ros.") and not target.startswith("halfev_ros.model")
            ):
                wrong.append(f"{name} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles():
    # a cycle is one at run time: the checker's imports under TYPE_CHECKING make none
    graph = {}
    for src, dst in _internal_edges(runtime=True):
        graph.setdefault(src, set()).add(dst)
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            # a package importing its own submodule is how __init__ re-exports work
            if nxt.startswith(node + "."):
                continue
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "\n".join(cycles)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_and_functions_stay_small(name):
    path = MODULES[name]
    text = path.read_text(encoding="utf-8")
    n_lines = len(text.splitlines())
    assert n_lines <= MAX_MODULE_LINES, (
        f"{path.name}: {n_lines} lines (at most {MAX_MODULE_LINES})"
    )
    long, wide = [], []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append(f"{node.name} ({n} lines)")
            n_pos = len(node.args.posonlyargs) + len(node.args.args)
            if n_pos > MAX_POSITIONAL:
                wide.append(f"{node.name} ({n_pos})")
    assert not long, f"{name}: functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"
    assert not wide, (f"{name}: functions with more than {MAX_POSITIONAL} positional "
                      f"parameters: {', '.join(wide)}")
