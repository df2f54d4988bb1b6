"""Outputs appear whole or not at all: write into a hidden staging folder, then move into place."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import UserError


@contextmanager
def staged_folder(out: Path, field: str = "--out"):
    """Yield an empty staging folder beside ``out``; on success its files replace those in ``out``.

    On any failure (or Ctrl-C) the staging folder is removed and ``out`` is
    left exactly as it was.
    """
    out = Path(out)
    for ancestor in (out, *out.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise UserError(f"'{ancestor}' exists and is not a folder", field=field)
            break
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as exc:
        raise UserError(f"cannot write to '{out}' ({exc.strerror})", field=field) from None
    try:
        yield staging
        out.mkdir(exist_ok=True)
        for item in sorted(staging.iterdir()):
            _replace(item, out / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _replace(source: Path, target: Path) -> None:
    if target.is_dir() and not target.is_symlink():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
        os.replace(source, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(source, target)
