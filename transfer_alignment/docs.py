"""The README's generated tables, from the one parameter table (align/params.py).

``python -m transfer_alignment.docs`` rewrites the block between the ``parameters`` markers of
README.md; a test fails when the README and the table disagree.
"""
from __future__ import annotations

import sys
from pathlib import Path

from transfer_alignment.align.params import PARAMETERS

BEGIN, END = "<!-- parameters:begin -->", "<!-- parameters:end -->"


def _default(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def parameters_markdown() -> str:
    """The aligner parameters as a markdown table: name, default, range, live, meaning."""
    rows = ["| name | default | range | live | meaning |", "|---|---|---|---|---|"]
    for p in PARAMETERS:
        rng = p.range_text.replace("|", "\\|")
        rows.append(f"| `{p.name}` | `{_default(p.default)}` | {rng} | "
                    f"{'yes' if p.live else ''} | {p.description} |")
    return "\n".join(rows)


def update_readme(path: Path) -> bool:
    """Rewrite the parameters block of ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{BEGIN}\n{parameters_markdown()}\n{END}{tail}"
    path.write_text(new, encoding="utf-8")
    return new != text


def main(argv=None) -> int:
    path = Path(argv[0] if argv else Path(__file__).resolve().parent.parent / "README.md")
    print(f"{path}: {'updated' if update_readme(path) else 'already current'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
