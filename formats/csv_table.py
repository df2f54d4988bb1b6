"""A table of rows as a CSV file, written whole or not at all (formats/staged.py)."""

from __future__ import annotations

import csv
from pathlib import Path

from .staged import staged_file


def write_rows(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    """One line per row, the ``columns`` in order; a missing or None cell is empty."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with staged_file(path) as temporary:
        with open(temporary, "w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            writer.writeheader()
            for row in rows:
                writer.writerow({key: "" if row.get(key) is None else row[key] for key in columns})
