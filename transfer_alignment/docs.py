"""The README's generated tables, from the one parameter table (align/params.py) and the
nodes' own parameters (ros/config.py, the same lists the params file is written from).

``python -m transfer_alignment.docs`` rewrites the blocks between the ``parameters`` and
``node-parameters`` markers of README.md; a test fails when the README and the tables disagree.
"""
from __future__ import annotations

import sys
from pathlib import Path

from transfer_alignment.align.params import PARAMETERS

BEGIN, END = "<!-- parameters:begin -->", "<!-- parameters:end -->"
NODE_BEGIN, NODE_END = "<!-- node-parameters:begin -->", "<!-- node-parameters:end -->"


def _default(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def parameters_markdown(params=PARAMETERS) -> str:
    """Parameters as a markdown table: name, default, range, live, meaning."""
    rows = ["| name | default | range | live | meaning |", "|---|---|---|---|---|"]
    for p in params:
        rng = p.range_text.replace("|", "\\|")
        rows.append(f"| `{p.name}` | `{_default(p.default)}` | {rng} | "
                    f"{'yes' if p.live else ''} | {p.description} |")
    return "\n".join(rows)


def node_parameters_markdown() -> str:
    """Each node's own parameters (frames shared by all nodes first), one table per node."""
    from transfer_alignment.ros.config import node_sections
    from transfer_alignment.ros.node_params import FRAME_PARAMETERS

    parts = [f"Every node (`/**`): frame names\n\n{parameters_markdown(FRAME_PARAMETERS)}"]
    for key, params in node_sections().items():
        parts.append(f"`{key.split('/')[-1]}` (`{key}`)\n\n{parameters_markdown(params)}")
    return "\n\n".join(parts)


def _replace(text: str, begin: str, end: str, body: str) -> str:
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def update_readme(path: Path) -> bool:
    """Rewrite the generated blocks of ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    new = _replace(text, BEGIN, END, parameters_markdown())
    new = _replace(new, NODE_BEGIN, NODE_END, node_parameters_markdown())
    path.write_text(new, encoding="utf-8")
    return new != text


def main(argv=None) -> int:
    path = Path(argv[0] if argv else Path(__file__).resolve().parent.parent / "README.md")
    print(f"{path}: {'updated' if update_readme(path) else 'already current'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
