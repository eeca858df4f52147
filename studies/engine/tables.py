"""Tables of the studies, written as CSV and as Markdown."""

import csv
import io
from pathlib import Path

from studies.engine.run_store import WriteAtomically

__all__ = ["MarkdownTable", "WriteTable"]


def _Format(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def MarkdownTable(header: list[str], rows: list[list], *, format=_Format) -> list[str]:
    """The lines of a Markdown table: `header`, then each row's cells as
    `format` writes them (default: 6 significant digits, n/a for None)."""
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(format(x) for x in row) + " |" for row in rows),
    ]


def WriteTable(out: Path, stem: str, header: list[str], rows: list[list]) -> list[Path]:
    """out/<stem>.csv (full precision) and out/<stem>.md (6 significant digits),
    each written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(header)
    writer.writerows([["" if x is None else x for x in row] for row in rows])
    lines = MarkdownTable(header, rows)
    return [
        WriteAtomically(out / f"{stem}.csv", text.getvalue().encode()),
        WriteAtomically(out / f"{stem}.md", ("\n".join(lines) + "\n").encode()),
    ]
