"""The README's commands and tables stay true to the project."""
from pathlib import Path

from transfer_alignment.docs import (BEGIN, END, NODE_BEGIN, NODE_END, node_parameters_markdown,
                                     parameters_markdown)

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_parameter_table_is_generated_from_the_parameter_table():
    block = README.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert block == parameters_markdown(), \
        "README parameters are stale: run .venv/bin/python -m transfer_alignment.docs"


def test_readme_node_parameter_tables_are_generated_from_the_nodes():
    block = README.split(NODE_BEGIN, 1)[1].split(NODE_END, 1)[0].strip()
    assert block == node_parameters_markdown(), \
        "README node parameters are stale: run .venv/bin/python -m transfer_alignment.docs"


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "make test" in README and "make run" in README
    assert "make test" in ci and "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in ci
