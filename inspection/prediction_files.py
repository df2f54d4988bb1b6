"""Prediction files for instance AP, read into one ``Prediction`` form.

Formats (``load_prediction``), every array over the sample's N points:

* ``.npy`` / ``.txt``: per-point instance ids (``.txt``: one int per line);
  0 or negative = no instance.  Each other id is one instance, score 1.0, label
  -1 (unknown: only the class-agnostic ``all`` is meaningful).
* ``.npz`` with ``instance`` (N ints, as above) and optionally ``semantic``
  (N class ids; an instance's label is its majority), and optionally scores:
  ``score`` of N floats (instance score = mean over its points) or
  ``score_ids`` + ``score_values`` (one score per listed instance id; every
  instance must be listed).
* ``.npz`` in OneFormer3D / mmdet3d form: ``pts_instance_mask`` (K x N bool or
  0/1), ``instance_labels`` (K ints), ``instance_scores`` (K floats), the keys
  of ``pred_pts_seg``; also accepted as ``pred_instance_masks``,
  ``pred_instance_labels``, ``pred_instance_scores``.  OneFormer3D labels are
  0-based indices into its instance classes: pass ``label_offset`` (2 for the
  product's classes 2..6) to turn them into class ids; by default they are taken
  to be the product's semantic class ids already.

Instances keep the order of the file (ascending id for per-point ids, row order
for OneFormer3D masks): ScanNet's matching depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UserError

_ONEFORMER_KEYS = (("pts_instance_mask", "instance_labels", "instance_scores"),
                   ("pred_instance_masks", "pred_instance_labels", "pred_instance_scores"))


@dataclass
class Prediction:
    """Predicted instances: ``masks[k]`` (point indices or an N-long bool mask),
    ``labels[k]`` (class id, -1 unknown) and ``scores[k]`` (confidence).
    The order of the lists is the order ScanNet's matching walks them in."""

    masks: list[np.ndarray]
    labels: np.ndarray
    scores: np.ndarray


def majority_per_group(groups: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique groups and each one's most frequent value (ties: the smallest)."""
    if groups.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    unique_groups, group_index = np.unique(groups, return_inverse=True)
    unique_values, value_index = np.unique(values, return_inverse=True)
    # One integer per (group, value) pair: a 1-D unique is far faster than unique(axis=0).
    pairs, counts = np.unique(group_index * unique_values.size + value_index, return_counts=True)
    pair_group, pair_value = np.divmod(pairs, unique_values.size)
    # lexsort is stable and pairs are sorted by value within a group, so ties keep the smallest.
    order = np.lexsort((-counts, pair_group))
    pair_group, pair_value = pair_group[order], pair_value[order]
    first_of_group = np.r_[True, pair_group[1:] != pair_group[:-1]]
    return unique_groups[pair_group[first_of_group]], unique_values[pair_value[first_of_group]]


def prediction_from_instances(instance_ids: np.ndarray, semantic: np.ndarray | None = None,
                              scores: np.ndarray | None = None) -> Prediction:
    """One predicted instance per id > 0 of per-point ``instance_ids``, in ascending id order.

    Label: the majority of per-point ``semantic`` (else -1, unknown).  Score: the
    mean of per-point ``scores`` over the instance (else 1.0).
    """
    instance_ids = np.asarray(instance_ids).astype(np.int64).reshape(-1)
    points = np.flatnonzero(instance_ids > 0)
    ids = instance_ids[points]
    order = np.argsort(ids, kind="stable")
    unique_ids, starts = np.unique(ids[order], return_index=True)
    masks = np.split(points[order], starts[1:]) if unique_ids.size else []

    if semantic is None:
        labels = np.full(unique_ids.size, -1, dtype=np.int64)
    else:
        semantic = np.asarray(semantic).astype(np.int64).reshape(-1)
        labels = majority_per_group(ids, semantic[points])[1]
    if scores is None:
        instance_scores = np.ones(unique_ids.size)
    else:
        scores = np.asarray(scores, dtype=float).reshape(-1)
        instance_scores = np.array([scores[m].mean() for m in masks])
    return Prediction(masks=list(masks), labels=labels, scores=instance_scores)


def load_prediction(path, n_points: int, label_offset: int = 0) -> Prediction:
    """Read a prediction file (formats in the module docstring) for a sample of ``n_points``.

    ``label_offset`` is added to OneFormer3D ``instance_labels`` (0-based indices)
    to give class ids.  Raises ``UserError`` naming the file on bad input.
    """
    path = Path(path)
    loaders = {".npy": _load_ids_npy, ".txt": _load_ids_txt, ".npz": _load_npz}
    loader = loaders.get(path.suffix.lower())
    if loader is None:
        raise UserError(f"{path.name}: unknown prediction format '{path.suffix}'; "
                        "allowed: .npy or .txt (per-point instance ids), .npz (per-point or OneFormer3D arrays)")
    if not path.is_file():
        raise UserError(f"{path}: no such file; allowed: an existing prediction file")
    return loader(path, n_points, label_offset)


def _load_ids_npy(path: Path, n_points: int, label_offset: int) -> Prediction:
    ids = _read(path, lambda: np.load(path, allow_pickle=False), "not a readable .npy array",
                "a 1-D integer array of per-point instance ids")
    return prediction_from_instances(_per_point(ids, path, n_points, "per-point ids", integer=True))


def _load_ids_txt(path: Path, n_points: int, label_offset: int) -> Prediction:
    ids = _read(path, lambda: np.loadtxt(path, dtype=np.int64, ndmin=1), "not readable as integers",
                "one integer instance id per line")
    return prediction_from_instances(_per_point(ids, path, n_points, "per-point ids", integer=True))


def _read(path: Path, read, problem: str, allowed: str):
    """``read()``, with numpy's errors on a malformed file raised as a UserError naming the file."""
    try:
        return read()
    except (OSError, ValueError) as error:
        raise UserError(f"{path.name}: {problem} ({error}); allowed: {allowed}") from None


def _npz_arrays(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as archive:
        return {key: archive[key] for key in archive.files}


def _load_npz(path: Path, n_points: int, label_offset: int) -> Prediction:
    arrays = _read(path, lambda: _npz_arrays(path), "not a readable .npz archive", "numpy.savez output")
    for keys in _ONEFORMER_KEYS:
        if keys[0] in arrays:
            return _oneformer_prediction(arrays, keys, path, n_points, label_offset)
    if "instance" in arrays:
        return _per_point_npz_prediction(arrays, path, n_points)
    raise UserError(f"{path.name}: holds arrays {sorted(arrays)}; allowed: 'instance' (+ optional "
                    f"'semantic', 'score' or 'score_ids'/'score_values'), or "
                    f"{' / '.join(', '.join(k) for k in _ONEFORMER_KEYS)}")


def _per_point_npz_prediction(arrays: dict, path: Path, n_points: int) -> Prediction:
    ids = _per_point(arrays["instance"], path, n_points, "per-point ids in 'instance'", integer=True)
    semantic = None
    if "semantic" in arrays:
        semantic = _per_point(arrays["semantic"], path, n_points, "per-point classes in 'semantic'", integer=True)
    point_scores = None
    if "score" in arrays:
        point_scores = _per_point(arrays["score"], path, n_points, "per-point scores in 'score'", integer=False)
    prediction = prediction_from_instances(ids, semantic, point_scores)
    if "score_ids" in arrays or "score_values" in arrays:
        prediction.scores = _listed_scores(arrays, path, np.unique(ids[ids > 0]))
    return prediction


def _listed_scores(arrays: dict, path: Path, instance_ids: np.ndarray) -> np.ndarray:
    score_ids = np.asarray(arrays.get("score_ids", np.zeros(0))).reshape(-1)
    score_values = np.asarray(arrays.get("score_values", np.zeros(0)), dtype=float).reshape(-1)
    if score_ids.size != score_values.size:
        raise UserError(f"{path.name}: {score_ids.size} 'score_ids' and {score_values.size} 'score_values'; "
                        "allowed: one value per id")
    lookup = dict(zip(score_ids.astype(np.int64).tolist(), score_values.tolist()))
    unlisted = [int(i) for i in instance_ids if int(i) not in lookup]
    if unlisted:
        raise UserError(f"{path.name}: instances {unlisted[:5]} have no entry in 'score_ids'; "
                        "allowed: a score for every instance id > 0")
    return np.array([lookup[int(i)] for i in instance_ids], dtype=float)


def _oneformer_prediction(arrays: dict, keys, path: Path, n_points: int, label_offset: int) -> Prediction:
    mask_key, label_key, score_key = keys
    missing = [key for key in keys if key not in arrays]
    if missing:
        raise UserError(f"{path.name}: has '{mask_key}' but no {missing}; allowed: all of {list(keys)}")
    masks = np.asarray(arrays[mask_key])
    labels = np.asarray(arrays[label_key]).reshape(-1)
    scores = np.asarray(arrays[score_key], dtype=float).reshape(-1)
    if masks.ndim != 2 or masks.shape[1] != n_points:
        raise UserError(f"{path.name}: '{mask_key}' has shape {masks.shape} for a sample of {n_points} points; "
                        f"allowed: (instances, {n_points}) (transpose an (points, instances) array)")
    if not masks.shape[0] == labels.size == scores.size:
        raise UserError(f"{path.name}: {masks.shape[0]} masks, {labels.size} labels and {scores.size} scores; "
                        "allowed: one label and one score per mask")
    if not np.issubdtype(labels.dtype, np.integer):
        raise UserError(f"{path.name}: '{label_key}' has type {labels.dtype}; allowed: integers")
    return Prediction(masks=[np.flatnonzero(row) for row in masks],
                      labels=labels.astype(np.int64) + int(label_offset), scores=scores)


def _per_point(values, path: Path, n_points: int, what: str, *, integer: bool) -> np.ndarray:
    values = np.asarray(values)
    if values.ndim != 1:
        raise UserError(f"{path.name}: {what} form an array of shape {values.shape}; "
                        f"allowed: a 1-D array of exactly {n_points}")
    if values.size != n_points:
        raise UserError(f"{path.name}: {values.size} {what} for a sample of {n_points} points; "
                        f"allowed: exactly {n_points}")
    if integer and not np.issubdtype(values.dtype, np.integer):
        raise UserError(f"{path.name}: {what} have type {values.dtype}; allowed: integers")
    if not integer and not np.issubdtype(values.dtype, np.number):
        raise UserError(f"{path.name}: {what} have type {values.dtype}; allowed: numbers")
    return values
