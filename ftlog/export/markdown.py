"""GitHub Markdown tables (standard library only: the batch process writes its report with
nothing else imported)."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["md_table"]


def md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub Markdown table: floats to four significant digits, a missing or non-finite
    value as an empty cell, ``|`` escaped."""

    def cell(x: object) -> str:
        if x is None:
            return ""
        if isinstance(x, float):
            return "" if not math.isfinite(x) else f"{x:.4g}"
        return str(x).replace("|", "\\|")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)
