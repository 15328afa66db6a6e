"""The README stays true: its parameter table is the schema's, its commands exist."""

from __future__ import annotations

from pathlib import Path

from ham_rc_msgs_py.params import schema_markdown

README = Path(__file__).resolve().parent.parent / "README.md"


def test_parameter_table_matches_schema() -> None:
    text = README.read_text()
    begin, end = "<!-- parameters:begin -->\n", "\n<!-- parameters:end -->"
    table = text[text.index(begin) + len(begin): text.index(end)]
    assert table == schema_markdown(), "run: .venv/bin/python -m ham_rc_msgs_py.params README.md"


def test_two_setup_commands_are_documented() -> None:
    text = README.read_text()
    assert "make run" in text and "make test" in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert "make test" in ci
