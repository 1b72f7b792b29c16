"""Plain-text and Markdown tables for the report CLIs (scorecard, fall-direction report)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence


def run_label(folder: Path) -> str:
    """What a report calls a run folder: its name (``controllers/forward`` -> ``forward``) or, for a
    Hydra run directory named by its start time (``outputs/train/any-seed0/2026-12-17_03-01-12``),
    its parent's name and the date (``any-seed0/2026-12-17``), so two runs of one seed stay apart."""
    folder = Path(folder)
    return f"{folder.parent.name}/{folder.name[:10]}" if folder.name[:1].isdigit() else folder.name


def format_rows(header: Sequence[str], rows: Sequence[Sequence[str]], foot: str = "", markdown: bool = False) -> str:
    """``rows`` of strings under ``header``, right-aligned in columns (or as a Markdown table), then ``foot``."""
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines + (["", foot] if foot else []))
    widths = [max(len(x) for x in col) for col in zip(header, *rows)]
    fmt = lambda row: "  ".join(x.rjust(w) for x, w in zip(row, widths))  # noqa: E731
    return "\n".join([fmt(header), *map(fmt, rows)] + ([foot] if foot else []))
