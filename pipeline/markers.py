"""A sample's marker: ``markers/<name>.json``, written after its folder is in the dataset whole.

A sample is complete only when its marker is there, whatever made it and wherever.  Resume scans
the markers (one listing, even on an object store), so a rerun makes only the samples without
one; the index files are derived from the marked samples only.  The marker says what was made
(seed, status, the reason of a failed reconstruction, each file's size) and nothing of where or
when, so the same dataset made on one machine or a cluster has the same markers.
"""

from __future__ import annotations

import json
from pathlib import Path

MARKERS = "markers"


def marker_name(name: str) -> str:
    return f"{name}.json"


def marker_document(name: str, seed: int, folder: Path) -> dict:
    """The marker of the finished sample in ``folder`` (its metrics.json says whether it reconstructed)."""
    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    files = {path.relative_to(folder).as_posix(): path.stat().st_size
             for path in sorted(folder.rglob("*")) if path.is_file() and path.name != "metrics.json"}
    document = {"name": name, "seed": seed, "status": metrics.get("status", "ok"), "files": files}
    if metrics.get("reason"):
        document["reason"] = metrics["reason"]
    return document
