"""Instance-segmentation average precision on point clouds, ScanNet protocol.

The rules are those of ScanNet's ``evaluate_semantic_instance.py`` as carried
into mmdet3d (``evaluation/functional/scannet_utils``), which OneFormer3D uses:

* A GT instance is the set of points sharing a ``gt_instance`` id > 0; its class
  is the majority ``gt_semantic`` of its points.  Only instances whose class is
  in ``classes`` are GT.  Those with fewer than ``min_region_size`` points are
  *ignored*: not counted, and a prediction mostly on them is no false positive.
* Points in no GT instance of an evaluated class (``gt_instance`` 0, ground,
  unlabelled) are *void* (mmdet3d: ``gt_ids // 1000`` not a valid class).
* Predictions with fewer than ``min_region_size`` points (or none) are dropped,
  as ScanNet does.  A prediction and a GT of the same class match when
  IoU > threshold (strictly).  GT instances take, in GT-id order, the
  highest-scoring matching prediction not yet taken: a true positive.  Any
  further matching prediction of an already matched GT is a false positive.
* A prediction matching no GT (of its class, small ones included) is a false
  positive unless the share of its points on void or on small GT instances of
  its class exceeds the IoU threshold (ScanNet compares with the threshold
  itself, not a fixed 0.5).
* AP is ScanNet's: precision/recall at every unique score, an artificial
  (precision 1, recall 0) end point, and the curve integrated with centred
  differences of recall.  A class with GT but no prediction has AP 0; a class
  without GT has none (NaN, written None) and is left out of the mean.

Two conventions for the "AP" headline, both reported: ``ap_coco`` averages IoU
0.50:0.05:0.95 (10 thresholds, the synthetic-data paper's mAP) and
``ap_scannet`` 0.50:0.05:0.90 (9 thresholds, ScanNet's code).  Values are in
percent, like the papers' tables.  ``all`` is the class-agnostic evaluation:
every GT instance of an evaluated class is one class, every prediction
(whatever its label) is a candidate.

Prediction files (``load_prediction``), every array over the sample's N points:

* ``.npy`` / ``.txt``: per-point instance ids (``.txt``: one int per line);
  0 or negative = no instance.  Each other id is one instance, score 1.0, label
  -1 (unknown: only ``all`` is meaningful).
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UserError

# The product's instance classes: labels.SEMANTIC_CLASSES without 0 unlabelled
# and 1 ground (copied, not imported, to keep this module numpy-only).
PRODUCT_CLASSES = {2: "main", 3: "distribution", 4: "tie", 5: "splice", 6: "chair"}

# Exact decimal thresholds: "IoU > 0.6" must not match an IoU of exactly 0.6.
# ScanNet's np.arange values drift up by < 1e-15, which no point-count IoU hits.
COCO_THRESHOLDS = tuple(round(0.50 + 0.05 * i, 2) for i in range(10))
SCANNET_THRESHOLDS = COCO_THRESHOLDS[:9]
_EVALUATED_THRESHOLDS = COCO_THRESHOLDS + (0.25,)

CONVENTIONS = {
    "ap_coco": "IoU 0.50:0.05:0.95 (10 thresholds, COCO-style; the synthetic-data paper's mAP)",
    "ap_scannet": "IoU 0.50:0.05:0.90 (ScanNet's evaluate_semantic_instance.py)",
    "ap50": "IoU 0.50",
    "ap25": "IoU 0.25",
    "precision50": "TP / (TP + FP) at IoU 0.50",
    "recall50": "TP / GT instances at IoU 0.50",
}
METRIC_KEYS = tuple(CONVENTIONS)

_NPZ_INSTANCE_KEYS = ("instance", "semantic", "score", "score_ids", "score_values")
_ONEFORMER_KEYS = (("pts_instance_mask", "instance_labels", "instance_scores"),
                   ("pred_instance_masks", "pred_instance_labels", "pred_instance_scores"))


@dataclass
class Prediction:
    """Predicted instances: ``masks[k]`` (point indices or an N-long bool mask),
    ``labels[k]`` (class id, -1 unknown) and ``scores[k]`` (confidence)."""

    masks: list[np.ndarray]
    labels: np.ndarray
    scores: np.ndarray


# ---------------------------------------------------------------- evaluation

@dataclass
class _Overlaps:
    """Point counts of one sample that the ScanNet matching needs.

    Predictions are sorted by descending score, so "first hit" is "best hit".
    """

    gt_class: np.ndarray          # (G,) class id of each GT instance
    gt_size: np.ndarray           # (G,) points
    pred_label: np.ndarray        # (K,)
    pred_score: np.ndarray        # (K,)
    pred_size: np.ndarray         # (K,) points
    intersection: np.ndarray      # (K, G) shared points
    void_intersection: np.ndarray  # (K,) points on void


def evaluate(gt_instance: np.ndarray, gt_semantic: np.ndarray, prediction: Prediction,
             classes: dict[int, str], min_region_size: int = 100) -> dict:
    """ScanNet-protocol AP of ``prediction`` against per-point GT; see the module docstring.

    Returns ``{"classes": {name: metrics}, "all": metrics, "mean": metrics,
    "conventions": {key: description}}`` where metrics holds ``ap_coco``,
    ``ap_scannet``, ``ap50``, ``ap25``, ``precision50``, ``recall50`` (percent
    or None) and, except in ``mean``, ``gt_instances`` (counted GT).
    """
    gt_instance = _as_int_array(gt_instance, "gt_instance")
    gt_semantic = _as_int_array(gt_semantic, "gt_semantic")
    if gt_semantic.shape != gt_instance.shape:
        raise UserError(f"{gt_semantic.size} semantic labels for {gt_instance.size} instance ids; "
                        "allowed: one of each per point", field="gt_semantic")
    overlaps = _overlaps(gt_instance, gt_semantic, prediction, set(classes), min_region_size)

    per_class = {}
    for class_id, name in classes.items():
        per_class[name] = _metrics(overlaps, overlaps.gt_class == class_id,
                                   overlaps.pred_label == class_id, min_region_size)
    everything = _metrics(overlaps, np.ones(overlaps.gt_size.size, bool),
                          np.ones(overlaps.pred_size.size, bool), min_region_size)
    return {
        "classes": {name: _json_metrics(m) for name, m in per_class.items()},
        "all": _json_metrics(everything),
        "mean": _json_metrics(_mean_over_classes_with_gt(per_class.values())),
        "conventions": dict(CONVENTIONS),
    }


def _overlaps(gt_instance, gt_semantic, prediction, class_ids, min_region_size) -> _Overlaps:
    n_points = gt_instance.size
    instance_ids, instance_classes = _majority_per_group(gt_instance[gt_instance > 0],
                                                         gt_semantic[gt_instance > 0])
    evaluated = np.isin(instance_classes, list(class_ids))
    gt_ids, gt_class = instance_ids[evaluated], instance_classes[evaluated]

    # Each point's GT column, or G for void, so one bincount per prediction gives its overlaps.
    column = np.full(n_points, gt_ids.size, dtype=np.int64)
    in_gt = np.isin(gt_instance, gt_ids)
    column[in_gt] = np.searchsorted(gt_ids, gt_instance[in_gt])
    gt_size = np.bincount(column, minlength=gt_ids.size + 1)[:-1]

    masks, labels, scores = _checked_prediction(prediction, n_points)
    sizes = np.array([m.size for m in masks], dtype=np.int64)
    # ScanNet drops predictions below the region size ("skip if empty").
    kept = np.flatnonzero(sizes >= max(min_region_size, 1))
    kept = kept[np.argsort(-scores[kept], kind="stable")]
    counts = np.zeros((kept.size, gt_ids.size + 1), dtype=np.int64)
    for row, k in enumerate(kept):
        counts[row] = np.bincount(column[masks[k]], minlength=gt_ids.size + 1)
    return _Overlaps(gt_class=gt_class, gt_size=gt_size, pred_label=labels[kept], pred_score=scores[kept],
                     pred_size=sizes[kept], intersection=counts[:, :-1], void_intersection=counts[:, -1])


def _metrics(overlaps: _Overlaps, gt_selected, pred_selected, min_region_size) -> dict:
    """AP at every evaluated threshold for one class (or all), reduced to the reported keys."""
    inter = overlaps.intersection[np.ix_(pred_selected, gt_selected)]
    gt_size = overlaps.gt_size[gt_selected]
    pred_size = overlaps.pred_size[pred_selected]
    iou = inter / (gt_size[None, :] + pred_size[:, None] - inter)
    counted = gt_size >= min_region_size
    # Points a prediction may spend on void or on small GT without being a false positive.
    ignorable = (overlaps.void_intersection[pred_selected] + inter[:, ~counted].sum(axis=1)) / pred_size
    scores = overlaps.pred_score[pred_selected]
    has_gt, has_pred = bool(counted.any()), bool(pred_selected.any())

    ap, true_at_50 = {}, None
    for threshold in _EVALUATED_THRESHOLDS:
        y_true, y_score, missed = _match(iou > threshold, counted, scores, ignorable <= threshold)
        if has_gt and has_pred:
            ap[threshold] = _average_precision(y_true, y_score, missed)
        else:
            ap[threshold] = 0.0 if has_gt else math.nan
        if threshold == 0.5:
            true_at_50 = y_true

    tp = float(true_at_50.sum())
    fp = true_at_50.size - tp
    n_gt = int(counted.sum())
    # Precision is left undefined (None) without GT, like AP, and without any prediction.
    return {
        "ap_coco": _percent(np.mean([ap[t] for t in COCO_THRESHOLDS])),
        "ap_scannet": _percent(np.mean([ap[t] for t in SCANNET_THRESHOLDS])),
        "ap50": _percent(ap[0.5]),
        "ap25": _percent(ap[0.25]),
        "precision50": _percent(tp / (tp + fp)) if n_gt and tp + fp else math.nan,
        "recall50": _percent(tp / n_gt) if n_gt else math.nan,
        "gt_instances": n_gt,
    }


def _match(hit, counted, scores, counts_as_fp_if_unmatched):
    """ScanNet's greedy assignment at one threshold: (y_true, y_score, GT left unmatched).

    ``hit[k, g]``: IoU of prediction k (descending score) with GT g is over the
    threshold.  Only counted GT take predictions; as in ScanNet a duplicate is not
    marked taken, so (below IoU 0.5) it can be a duplicate of another GT too.
    """
    y_true, y_score = [], []
    taken = np.zeros(hit.shape[0], bool)
    missed = 0
    for g in np.flatnonzero(counted):
        candidates = np.flatnonzero(hit[:, g] & ~taken)
        if candidates.size == 0:
            missed += 1
            continue
        best, duplicates = candidates[0], candidates[1:]
        taken[best] = True
        y_true += [1.0] + [0.0] * duplicates.size
        y_score += [scores[best]] + list(scores[duplicates])

    unmatched = ~hit.any(axis=1) & counts_as_fp_if_unmatched
    y_true += [0.0] * int(unmatched.sum())
    y_score += list(scores[unmatched])
    return np.array(y_true), np.array(y_score, dtype=float), missed


def _average_precision(y_true: np.ndarray, y_score: np.ndarray, missed: int) -> float:
    """ScanNet's AP: PR points at each unique score plus (1, 0), centred-difference integral."""
    order = np.argsort(y_score)
    y_score_sorted, y_true_sorted = y_score[order], y_true[order]
    cumsum = np.cumsum(y_true_sorted)
    _, unique_indices = np.unique(y_score_sorted, return_index=True)

    n_examples = y_score_sorted.size
    n_true = cumsum[-1] if cumsum.size else 0.0
    precision = np.zeros(unique_indices.size + 1)
    recall = np.zeros(unique_indices.size + 1)
    # The appended 0 makes cumsum[index - 1] mean "nothing below" for index 0.
    cumsum = np.append(cumsum, 0.0)
    for i, index in enumerate(unique_indices):
        below = cumsum[index - 1]
        tp = n_true - below
        fp = n_examples - index - tp
        fn = below + missed
        precision[i] = tp / (tp + fp)
        recall[i] = tp / (tp + fn)
    precision[-1], recall[-1] = 1.0, 0.0

    recall_for_conv = np.append(recall[0], recall)
    recall_for_conv = np.append(recall_for_conv, 0.0)
    step_widths = np.convolve(recall_for_conv, [-0.5, 0, 0.5], "valid")
    return float(np.dot(precision, step_widths))


def _mean_over_classes_with_gt(per_class) -> dict:
    mean = {}
    for key in METRIC_KEYS:
        values = [m[key] for m in per_class if m["gt_instances"] > 0 and not math.isnan(m[key])]
        mean[key] = float(np.mean(values)) if values else math.nan
    return mean


def _percent(value) -> float:
    return 100.0 * float(value)


def _json_metrics(metrics: dict) -> dict:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()}


def _majority_per_group(groups: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _as_int_array(values, field: str) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 1 or not (np.issubdtype(array.dtype, np.integer) or array.dtype == bool):
        raise UserError(f"got an array of shape {array.shape} and type {array.dtype}; "
                        "allowed: one integer per point", field=field)
    return array.astype(np.int64)


def _checked_prediction(prediction: Prediction, n_points: int):
    labels = np.asarray(prediction.labels, dtype=np.int64).reshape(-1)
    scores = np.asarray(prediction.scores, dtype=float).reshape(-1)
    if not len(prediction.masks) == labels.size == scores.size:
        raise UserError(f"{len(prediction.masks)} masks, {labels.size} labels and {scores.size} scores; "
                        "allowed: one label and one score per mask", field="prediction")
    masks = [_mask_indices(mask, n_points, k) for k, mask in enumerate(prediction.masks)]
    return masks, labels, scores


def _mask_indices(mask, n_points: int, k: int) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.dtype == bool:
        if mask.shape != (n_points,):
            raise UserError(f"mask {k} is a boolean mask of shape {mask.shape} for a sample of {n_points} points; "
                            f"allowed: shape ({n_points},)", field="prediction")
        return np.flatnonzero(mask)
    if mask.ndim != 1 or not (mask.size == 0 or np.issubdtype(mask.dtype, np.integer)):
        raise UserError(f"mask {k} has shape {mask.shape} and type {mask.dtype}; "
                        "allowed: point indices or a boolean mask", field="prediction")
    indices = np.unique(mask.astype(np.int64))
    if indices.size and (indices[0] < 0 or indices[-1] >= n_points):
        raise UserError(f"mask {k} holds point index {indices[0] if indices[0] < 0 else indices[-1]}; "
                        f"allowed: 0 to {n_points - 1}", field="prediction")
    return indices


# ---------------------------------------------------------------- predictions

def prediction_from_instances(instance_ids: np.ndarray, semantic: np.ndarray | None = None,
                              scores: np.ndarray | None = None) -> Prediction:
    """One predicted instance per id > 0 of per-point ``instance_ids``.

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
        labels = _majority_per_group(ids, semantic[points])[1]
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
