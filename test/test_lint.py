# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Repository hygiene: ruff finds nothing, every Python file carries the licence header.

ruff reads its settings from the top-level ruff.toml (line length 99 like
ament_flake8; pycodestyle, pyflakes, import order, bugbear, pyupgrade and
simplify rules). The header is the two lines of ``HEADER``, first in the file
or right after a shebang line.
"""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HEADER = (
    "# Copyright 2026 halfev_ros contributors",
    "# SPDX-License-Identifier: Apache-2.0",
)
# Python sources of the repository: the package, its tests, its setup script.
SOURCE_DIRS = ("halfev_ros", "test", "launch")
SOURCE_FILES = ("setup.py",)


def _ruff(*args):
    # --no-cache: a test run leaves nothing behind in the source tree.
    return subprocess.run([sys.executable, "-m", "ruff", *args, "--no-cache", str(REPO)],
                          cwd=REPO, capture_output=True, text=True, timeout=120)


def _python_sources():
    files = [REPO / name for name in SOURCE_FILES]
    for top in SOURCE_DIRS:
        files += (p for p in (REPO / top).rglob("*.py") if "__pycache__" not in p.parts)
    return sorted(files)


def test_ruff_checks_the_sources_and_reports_nothing():
    listed = _ruff("check", "--show-files")
    assert listed.returncode == 0, listed.stdout + listed.stderr
    checked = {Path(line).resolve() for line in listed.stdout.splitlines() if line.strip()}
    # The settings reach the sources (a wrong exclude would quietly check nothing) ...
    assert set(_python_sources()) <= checked
    # ... and leave out the venv and build trees.
    assert not [p for p in checked if {".venv", "build"} & set(p.relative_to(REPO).parts)]
    result = _ruff("check", "--output-format", "concise")
    assert result.returncode == 0, f"ruff found problems:\n{result.stdout}{result.stderr}"


def _has_header(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    if lines and lines[0].startswith("#!"):
        lines = lines[1:]
    return tuple(lines[:len(HEADER)]) == HEADER


def test_copyright_headers():
    sources = _python_sources()
    assert REPO / "setup.py" in sources and REPO / "halfev_ros" / "__init__.py" in sources
    missing = [str(p.relative_to(REPO)) for p in sources if not _has_header(p)]
    assert not missing, (
        f"{len(missing)} of {len(sources)} Python files do not start with the header\n"
        + "\n".join(HEADER) + "\n(after a shebang line if any):\n  " + "\n  ".join(missing))


# What in a test module's source starts ROS nodes, DDS participants or the package's
# processes: rclpy, the install's console scripts and node executables, a run of the graph.
STARTS_GRAPH = re.compile(r"\bimport rclpy\b|\bfrom rclpy\b|\btool\(|\bnode_executable\(|"
                          r"\brun_graph\(|\bhalfev_graph\b|\bros_env\b|\brclpy_context\b")


def test_modules_that_start_graphs_carry_the_graph_marker():
    # `-m "not graph"` must run no ROS process: a module that starts one marks its tests
    # (pytestmark = pytest.mark.graph, or @pytest.mark.graph on the tests that do)
    unmarked = [str(p.relative_to(REPO)) for p in sorted((REPO / "test").rglob("test_*.py"))
                if STARTS_GRAPH.search(text := p.read_text(encoding="utf-8"))
                and "pytest.mark.graph" not in text]
    assert not unmarked, "test modules that start ROS nodes or processes without the graph " \
                         "marker: " + ", ".join(unmarked)


# Packages under the type check: every public function annotated, mypy (mypy.ini) clean.
# Numba kernels (decorated with the project's jit helpers) may stay unannotated.
TYPED_PACKAGES = ("contract.py", "laws.py", "config", "io", "sim", "nodes", "graph", "tools")
UNTYPED_DECORATORS = {"njit", "jit", "kernel", "vectorize", "overload"}


def _unannotated(path):
    """``file:line name`` of every public function or method of ``path`` lacking annotations."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    missing = []

    def decorator_names(node):
        calls = (d.func if isinstance(d, ast.Call) else d for d in node.decorator_list)
        return {getattr(d, "attr", getattr(d, "id", "")) for d in calls}

    def visit(body, public_scope):
        for node in body:
            if isinstance(node, ast.ClassDef):
                visit(node.body, public_scope and not node.name.startswith("_"))
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                public = not node.name.startswith("_") or node.name == "__init__"
                if not (public_scope and public) or decorator_names(node) & UNTYPED_DECORATORS:
                    continue
                args = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
                args += [a for a in (node.args.vararg, node.args.kwarg) if a is not None]
                named = [a for a in args if a.arg not in ("self", "cls")]
                if any(a.annotation is None for a in named) or (
                        node.returns is None and node.name != "__init__"):
                    missing.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name}")

    visit(tree.body, True)
    return missing


@pytest.mark.parametrize("package", TYPED_PACKAGES)
def test_public_functions_are_annotated(package):
    top = REPO / "halfev_ros" / package
    assert top.exists(), top
    missing = [m for path in sorted(top.rglob("*.py") if top.is_dir() else [top])
               for m in _unannotated(path)]
    assert not missing, f"{len(missing)} public functions lack annotations:\n" + "\n".join(missing)


@pytest.fixture(scope="module")
def mypy_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("mypy_cache")


@pytest.mark.parametrize("package", TYPED_PACKAGES)
def test_mypy_finds_nothing(package, mypy_cache):
    # follow_imports=silent (mypy.ini): each package answers for its own modules only
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(REPO / "mypy.ini"),
         "--cache-dir", str(mypy_cache), "-p", "halfev_ros." + package.removesuffix(".py")],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"mypy found problems:\n{result.stdout}{result.stderr}"


# Packages whose module docstrings say purpose and invariants only, the rest in docs/.
SHORT_DOCSTRING_PACKAGES = ("model", "contract.py", "config", "io", "laws.py", "sim", "nodes",
                            "graph", "tools", "testing", "rosenv.py", "resources.py", "errors.py",
                            "units.py", "__init__.py")
MAX_MODULE_DOCSTRING_LINES = 15


@pytest.mark.parametrize("package", SHORT_DOCSTRING_PACKAGES)
def test_module_docstrings_are_short(package):
    long = []
    top = REPO / "halfev_ros" / package
    for path in sorted(top.rglob("*.py") if top.is_dir() else [top]):
        body = ast.parse(path.read_text(encoding="utf-8")).body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            lines = body[0].end_lineno - body[0].lineno + 1
            if lines > MAX_MODULE_DOCSTRING_LINES:
                long.append(f"{path.relative_to(REPO)}: {lines} lines")
    assert not long, (f"module docstrings over {MAX_MODULE_DOCSTRING_LINES} lines (move the "
                      "details to docs/):\n" + "\n".join(long))
