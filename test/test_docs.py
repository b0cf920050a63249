# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Every shell command shown in README.md and docs/*.md runs as written (in a short variant).

Collection rule: code blocks (fenced without a language or with sh/bash/shell/console,
and indented by four spaces) whose lines start with a known command name
(:data:`COMMANDS`); other lines of a block (formulas, YAML, output) are not commands.
A line ending in ``\\`` continues on the next one; ``# ...`` after a command is a comment.

Markers, an HTML comment on the line before a block (blank lines between allowed):

* ``<!-- docs-test: skip (reason) -->``: the block is not run (two hosts, installs, a
  node that runs until stopped, a usage synopsis);
* ``<!-- docs-test: instead: COMMAND -->`` after a skip marker: ``COMMAND`` runs in the
  block's place, for what later blocks of the page use (e.g. a bag to inspect).

Each page's blocks run in order, as one bash script per block (``set -e``), in one
temporary directory per page that holds links to the repository's ``config/`` and the
files of ``bags/``; a block passes with exit status 0 and no traceback. The
:data:`REWRITES` make long runs short; ``make`` targets that CI runs itself
(:data:`MAKE_SKIP`) are not run, but must exist in the Makefile; ``ros2`` lines need a
ROS 2 command line and are skipped without one.
"""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import TOOLS_DIR

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))
COMMANDS = ("halfev-", "python", "python3", "python3.11", "make", "ros2", "colcon", "cd",
            "mkdir", "export", "source", "ln", "dask", ".venv/")
SHELL_LANGS = ("", "sh", "bash", "shell", "console")
MAKE_SKIP = {"run", "test", "bench", "venv", "clean", "lock"}
SHORT_S = "0.2"     # s of sim time for a run shown with a scenario's full length
# (command name, option, value): the option is set to the value, appended when absent
REWRITES = (
    ("halfev-sim", "--duration", SHORT_S),
    ("halfev-launch", "--duration", SHORT_S),
    ("python -m halfev_ros.tools.sample_bag --out", "--duration", SHORT_S),
    ("halfev-soak", "--duration", "4"),
    ("halfev-soak", "--sample", "2"),
    # half the documented pace: the 4 s run is mostly start-up, on a machine the suite loads
    ("halfev-soak", "--rate", "0.01"),
)
BLOCK_TIMEOUT_S = 240
MARKER = re.compile(r"<!--\s*docs-test:\s*(skip|instead:)\s*(.*?)\s*-->")
HAVE_ROS2_CLI = shutil.which("ros2") is not None


class Block:
    """One code block of a page: its commands and markers."""

    def __init__(self, page, line):
        self.page, self.line = page, line
        self.commands = []
        self.skip = None        # the reason, when marked
        self.instead = None     # a stand-in command of a skipped block

    @property
    def id(self):
        return f"{self.page}:{self.line}"


def _is_command(text):
    first = text.split()[0] if text.split() else ""
    return any(first == c or (c.endswith(("-", "/")) and first.startswith(c))
               for c in COMMANDS)


def _commands(lines):
    """Command lines of a block: continuations joined, trailing comments dropped."""
    out, pending = [], ""
    for raw in lines:
        text = pending + raw.strip()
        if text.endswith("\\"):
            pending = text[:-1].rstrip() + " "
            continue
        pending = ""
        text = re.sub(r"\s+#\s.*$", "", text).strip()
        if text and _is_command(text):
            out.append(text)
    return out


def _marked(block, markers):
    for kind, text in markers:
        if kind == "skip":
            block.skip = text.strip("()") or "marked"
        else:
            block.instead = text
    return block


def parse_page(page, text=None):
    """The code blocks of ``page`` (or of its ``text``) that hold commands, in page order."""
    if text is None:
        text = (ROOT / page).read_text(encoding="utf-8")
    lines = text.splitlines()
    blocks, markers, i = [], [], 0
    previous_blank = True
    while i < len(lines):
        line = lines[i]
        m = MARKER.search(line)
        if m:
            markers.append((m.group(1), m.group(2)))
            i += 1
            continue
        fence = re.match(r"^(`{3,})\s*(\S*)", line)
        if fence:
            end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith(fence[1]))
            if fence[2] in SHELL_LANGS:
                block = _marked(Block(page, i + 1), markers)
                block.commands = _commands(lines[i + 1:end])
                blocks.append(block)
            markers, i, previous_blank = [], end + 1, False
            continue
        if previous_blank and line.startswith("    ") and line.strip():
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            block = _marked(Block(page, i + 1), markers)
            block.commands = _commands(lines[i:j])
            blocks.append(block)
            markers, i, previous_blank = [], j, False
            continue
        if line.strip():
            markers = []
        previous_blank = not line.strip()
        i += 1
    return [b for b in blocks if b.commands or b.instead]


def rewrite(command):
    """The short variant of ``command`` (:data:`REWRITES`)."""
    for name, option, value in REWRITES:
        if not command.startswith(name + " ") and command != name:
            continue
        pattern = rf"(^|\s){re.escape(option)}(=|\s+)\S+"
        if re.search(pattern, command):
            command = re.sub(pattern, rf"\g<1>{option} {value}", command)
        else:
            command += f" {option} {value}"
    return command


def _make_target(command):
    words = command.split()
    return words[1] if len(words) > 1 and not words[1].startswith("-") else None


def script_of(block):
    """``(bash script, skipped lines with their reasons)`` of ``block``."""
    if block.skip is not None:
        return (block.instead or ""), [(c, block.skip) for c in block.commands]
    run, skipped = [], []
    for command in block.commands:
        if command.split()[0] == "make" and _make_target(command) in MAKE_SKIP:
            skipped.append((command, "make target run by CI itself"))
        elif command.split()[0] == "ros2" and not HAVE_ROS2_CLI:
            skipped.append((command, "no ROS 2 command line (ros2) here"))
        else:
            run.append(rewrite(command))
    return "\n".join(run), skipped


ALL_BLOCKS = [b for page in PAGES for b in parse_page(page)]


@pytest.fixture(scope="module")
def workdirs(tmp_path_factory):
    """One working directory per page: links to config/ and to every file of bags/."""
    made = {}

    def get(page):
        if page not in made:
            d = tmp_path_factory.mktemp(Path(page).stem)
            (d / "config").symlink_to(ROOT / "config")
            (d / "bags").mkdir()
            for item in (ROOT / "bags").iterdir():
                (d / "bags" / item.name).symlink_to(item)
            (d / ".venv").symlink_to(Path(sys.prefix))
            (d / "ros_home").mkdir()
            made[page] = d
        return made[page]
    return get


def _env(workdir):
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if TOOLS_DIR is not None:   # colcon: the tools are console scripts in lib/halfev_ros
        env["PATH"] = f"{TOOLS_DIR}{os.pathsep}{env['PATH']}"
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_HOME=str(workdir / "ros_home"),
               MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    return env


@pytest.mark.graph
@pytest.mark.parametrize("block", ALL_BLOCKS, ids=[b.id for b in ALL_BLOCKS])
def test_documented_commands_run(block, workdirs):
    script, skipped = script_of(block)
    if not script.strip():
        pytest.skip("; ".join(f"{c!r}: {why}" for c, why in skipped))
    workdir = workdirs(block.page)
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=workdir,
                          env=_env(workdir), capture_output=True, text=True,
                          timeout=BLOCK_TIMEOUT_S)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"{block.id}: exit {proc.returncode}\n{script}\n{output[-3000:]}"
    assert "Traceback" not in output, f"{block.id}:\n{script}\n{output[-3000:]}"


def test_documented_make_targets_exist():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([A-Za-z0-9_.-]+)\s*:", makefile, flags=re.M))
    shown = {_make_target(c) for b in ALL_BLOCKS for c in b.commands
             if c.split()[0] == "make"} - {None}
    assert shown, "no make command found in the docs"
    assert shown <= targets, f"make targets shown in the docs but not in the Makefile: " \
                             f"{sorted(shown - targets)}"


def test_every_skip_marker_gives_a_reason():
    for block in ALL_BLOCKS:
        assert block.skip is None or block.skip not in ("", "marked"), block.id


def test_collection_rule():
    """The parser finds fenced and indented commands, joins continuations, drops comments
    and applies markers and rewrites."""
    text = ("intro\n\n    halfev-sim --scenario x --duration 72   # long\n    v = a*b\n\n"
            "<!-- docs-test: skip (two hosts) -->\n```\nhalfev-launch --a \\\n  --b\n```\n"
            "```yaml\nhalfev-sim: not a command\n```\n")
    blocks = parse_page("probe.md", text)
    assert [b.commands for b in blocks] == [["halfev-sim --scenario x --duration 72"],
                                            ["halfev-launch --a --b"]]
    assert blocks[0].skip is None and blocks[1].skip == "two hosts"
    assert rewrite(blocks[0].commands[0]) == "halfev-sim --scenario x --duration 0.2"
    assert rewrite("halfev-launch --scenario y") == "halfev-launch --scenario y --duration 0.2"
    assert rewrite("halfev-bag info run1") == "halfev-bag info run1"
