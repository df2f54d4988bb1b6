"""Rows of a long benchmark kept between runs, so that it can be filled over several sittings.

Each row is one measured unit (a scene, a capture and seed) in its own JSON file, with the commit and
date that measured it; a rerun reads a kept row instead of measuring its unit again (delete the file
to measure it again).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..formats.staged import write_text


def kept_row(path: Path | None) -> dict | None:
    """The row kept at ``path``; None when there is none (or no folder was given)."""
    if path is None or not path.is_file():
        return None
    return json.loads(path.read_text(encoding="utf-8"))


def keep_row(path: Path | None, row: dict) -> None:
    """``row`` (plain JSON types) written whole to ``path``, when one was given."""
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(row, indent=1))


def measured_at(row: dict) -> str:
    """The commit and date that measured a kept row, and those that inspected its scan again where a later
    run did; "this run" for one measured before rows were kept."""
    if "commit" not in row:
        return "this run"
    again = row.get("inspected_commit")
    later = f"; inspected again at `{again}`, {row['inspected_date']}" if again and again != row["commit"] else ""
    return f"`{row['commit']}`, {row['date']}{later}"
