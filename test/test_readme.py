# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""README.md stays short and its topic table is the contract's (``contract.topics_table``)."""

import re
from pathlib import Path

import pytest

from halfev_ros import contract

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 250
MAX_LINE_CHARS = 200


def test_readme_holds_the_generated_topic_table():
    text = README.read_text(encoding="utf-8")
    assert contract.with_topics_table(text) == text, (
        "README.md's topic table differs from halfev_ros/contract.py: "
        "run `python -m halfev_ros.contract README.md`")


def test_the_table_names_every_topic_of_the_contract_once():
    rows = contract.topics_table().splitlines()[2:]
    names = [row.split("|")[1].strip().strip("`") for row in rows]
    assert names == list(contract.TOPIC_BY_NAME)


def test_rewriting_replaces_only_the_table():
    page = f"intro\n{contract.TOPIC_TABLE_BEGIN}\n| stale |\n{contract.TOPIC_TABLE_END}\nend\n"
    new = contract.with_topics_table(page)
    assert new.startswith(f"intro\n{contract.TOPIC_TABLE_BEGIN}\n| topic |")
    assert new.endswith(f"|\n{contract.TOPIC_TABLE_END}\nend\n") and "stale" not in new
    with pytest.raises(ValueError, match="topic-table"):
        contract.with_topics_table("no markers here\n")


def test_readme_is_short():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines (at most {MAX_LINES})"
    long = [f"{i}: {len(line)} chars" for i, line in enumerate(lines, 1)
            if len(line) > MAX_LINE_CHARS]
    assert not long, f"README.md lines over {MAX_LINE_CHARS} characters: " + ", ".join(long)


def test_readme_links_to_pages_that_exist():
    text = README.read_text(encoding="utf-8")
    targets = set(re.findall(r"\]\((docs/[^)#]+)", text))
    assert targets, "README.md links to no docs/ page"
    assert not [t for t in sorted(targets) if not (ROOT / t).is_file()]
