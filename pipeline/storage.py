"""Where a dataset lives: a folder (this machine's, or a shared filesystem) or an fsspec URL.

A sample is made in a staging folder on the machine that runs it, then moved into the dataset
whole: on a folder, one rename (the staging folder is a hidden sibling, so on the same
filesystem); on a URL (``s3://``, ``gs://``, ``memory://``...), an upload into a hidden
``samples/.<name>.partial-*`` prefix and a move to ``samples/<name>``.  Object stores have no
atomic rename, so what makes a sample complete is its marker (pipeline/markers.py), written
last; everything that reads a dataset goes by the markers.

``file://`` URLs are folders.  fsspec and its backends are imported on use: the command line and
Blender's registration do not pay for them.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import uuid
from pathlib import Path

from ..common.errors import UserError
from ..formats import oneformer3d
from ..formats.staged import write_text
from .markers import MARKERS, marker_name

SAMPLES = "samples"


def is_url(target: str | Path) -> bool:
    return "://" in str(target) and not str(target).startswith("file://")


def local_path(target: str | Path) -> Path:
    text = str(target)
    return Path(text[len("file://"):]) if text.startswith("file://") else Path(text)


class Storage:
    """A dataset's home, by the path or URL the user gave (``--out``)."""

    def __init__(self, target: str | Path):
        self.target = str(target)
        self.folder = None if is_url(target) else local_path(target).absolute()
        self._fs = None

    def __reduce__(self):  # sent to Dask workers as its target: each worker opens its own filesystem
        return Storage, (self.target,)

    @property
    def fs(self):
        if self._fs is None:
            import fsspec  # deferred: see the module docstring

            try:
                self._fs, self._root = fsspec.core.url_to_fs(self.target)
            except (ImportError, ValueError) as exc:
                raise UserError(f"cannot open '{self.target}' ({exc})", field="--out") from None
        return self._fs

    def _url(self, relative: str) -> str:
        self.fs  # noqa: B018 - sets _root
        return f"{self._root.rstrip('/')}/{relative}"

    # ---------------------------------------------------------------- set-up and resume

    def prepare(self) -> None:
        """Make the dataset's folders; a target that cannot be written is the user's to fix."""
        try:
            if self.folder is not None:
                (self.folder / SAMPLES).mkdir(parents=True, exist_ok=True)
                (self.folder / MARKERS).mkdir(exist_ok=True)
            else:
                self.fs.makedirs(self._url(MARKERS), exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write to '{self.target}' ({exc.strerror or exc})", field="--out") from None

    def markers(self) -> dict[str, dict]:
        """Every complete sample's marker, by sample name."""
        found = {}
        if self.folder is not None:
            for path in sorted((self.folder / MARKERS).glob("*.json")):
                found[path.stem] = json.loads(path.read_text(encoding="utf-8"))
            return found
        for path in sorted(self.fs.glob(self._url(f"{MARKERS}/*.json"))):
            found[Path(path).stem] = json.loads(self.fs.cat_file(path))
        return found

    def remove_incomplete(self, names: list[str]) -> None:
        """Remove what a killed run left of the samples about to be made: staging folders and
        sample folders and training files without a marker (a rerun makes them again, whole)."""
        leftovers = [f"{SAMPLES}/{name}" for name in names]
        leftovers += [f"{folder}/{name}.bin" for name in names for folder in oneformer3d.FOLDERS]
        if self.folder is not None:
            for stale in (self.folder / SAMPLES).glob(".*.partial-*"):
                shutil.rmtree(stale, ignore_errors=True)
            for relative in leftovers:
                path = self.folder / relative
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    path.unlink(missing_ok=True)
            return
        for stale in self.fs.glob(self._url(f"{SAMPLES}/.*.partial-*")):
            self.fs.rm(stale, recursive=True)
        for relative in leftovers:
            if self.fs.exists(self._url(relative)):
                self.fs.rm(self._url(relative), recursive=True)

    # ---------------------------------------------------------------- one sample, on a worker

    def staging_folder(self, name: str) -> Path:
        """An empty local folder to make sample ``name`` in: beside the samples on a folder (so
        that the move is a rename), else in this machine's temporary folder."""
        parent = self.folder / SAMPLES if self.folder is not None else Path(tempfile.gettempdir())
        parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{name}.partial-", dir=parent))

    def put_sample(self, made: Path, name: str) -> None:
        """Move the finished sample folder ``made`` into the dataset as ``samples/<name>``, whole."""
        if self.folder is not None:
            final = self.folder / SAMPLES / name
            if final.exists():  # a duplicate run of the same seed (same bytes): the later one stays
                shutil.rmtree(final)
            os.replace(made, final)
            return
        partial = self._url(f"{SAMPLES}/.{name}.partial-{uuid.uuid4().hex[:12]}")
        for path in sorted(p for p in made.rglob("*") if p.is_file()):
            remote = f"{partial}/{path.relative_to(made).as_posix()}"
            self.fs.makedirs(remote.rsplit("/", 1)[0], exist_ok=True)
            self.fs.put_file(str(path), remote)
        final = self._url(f"{SAMPLES}/{name}")
        if self.fs.exists(final):
            self.fs.rm(final, recursive=True)
        self.fs.mv(partial, final, recursive=True)

    def put_file(self, made: Path, relative: str) -> None:
        """One file a sample made, into the dataset at ``relative``, whole (before its marker)."""
        if self.folder is not None:
            (self.folder / relative).parent.mkdir(parents=True, exist_ok=True)
            os.replace(made, self.folder / relative)
            return
        self.fs.makedirs(self._url(relative).rsplit("/", 1)[0], exist_ok=True)
        self.fs.put_file(str(made), self._url(relative))

    def write_marker(self, name: str, document: dict) -> None:
        text = json.dumps(document, indent=1, sort_keys=True) + "\n"
        if self.folder is not None:
            write_text(self.folder / MARKERS / marker_name(name), text)
        else:
            self.fs.pipe_file(self._url(f"{MARKERS}/{marker_name(name)}"), text.encode("utf-8"))

    # ---------------------------------------------------------------- the index files, on the client

    def fetch(self, relative: str, into: Path) -> None:
        """Copy the dataset's file ``relative`` to ``into / relative`` (a URL target's index is made locally)."""
        (into / relative).parent.mkdir(parents=True, exist_ok=True)
        self.fs.get_file(self._url(relative), str(into / relative))

    def exists(self, relative: str) -> bool:
        if self.folder is not None:
            return (self.folder / relative).exists()
        return self.fs.exists(self._url(relative))

    def upload(self, local: Path, relative: str) -> None:
        """One index file, whole (a single object: stores write an object whole or not at all)."""
        url = self._url(relative)
        self.fs.makedirs(url.rsplit("/", 1)[0], exist_ok=True)
        self.fs.pipe_file(url, local.read_bytes())
