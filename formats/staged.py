"""Outputs appear whole or not at all: written beside their target under a hidden name, then moved into place.

``staged_folder`` does it for a folder of files, ``staged_file`` for one file.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..common.errors import UserError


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


@contextmanager
def staged_file(path: Path, suffix: str = "") -> Iterator[Path]:
    """Yield a hidden temporary path beside ``path``; on success it replaces ``path`` in one move.

    ``suffix`` keeps the extension a writer needs to pick its format (``.png``, ``.npz``).  On any
    failure the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp{suffix}")
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) so that readers see the old file or the whole new one, never a part."""
    with staged_file(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
