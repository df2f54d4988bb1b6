"""Instance-segmentation average precision on point clouds: ScanNet's protocol, and COCO's beside it.

Common to both, as in ScanNet's ``evaluate_semantic_instance.py`` (and mmdet3d's
``evaluation/functional/scannet_utils``, which OneFormer3D uses):

* A GT instance is the set of points sharing a ``gt_instance`` id > 0; its class
  is the majority ``gt_semantic`` of its points.  Only instances whose class is
  in ``classes`` are GT.  Those with fewer than ``min_region_size`` points are
  *ignored*: not counted, and a prediction on them is no false positive.
* Points in no GT instance of an evaluated class (``gt_instance`` 0, ground,
  unlabelled) are *void* (mmdet3d: ``gt_ids // 1000`` not a valid class).
* Predictions with fewer than ``min_region_size`` points (or none) are dropped.
  A prediction *hits* a GT of its class when IoU > threshold (strictly).
* A prediction that takes no GT and hits none (small GT included) is a false
  positive unless the share of its points on void or on small GT of its class
  exceeds the IoU threshold (ScanNet compares with the threshold, not 0.5).

ScanNet's protocol gives ``ap_scannet`` (mean over IoU 0.50:0.05:0.90),
``ap50``, ``ap25``, ``precision50`` and ``recall50``, with the script's matching:

* GT instances go in id order.  Each walks the predictions that overlap it in
  the order given (the prediction file's order, not by score), skipping those
  another GT took.  The first that hits takes the GT and is marked taken.  Each
  later hit is a false positive, not marked taken (it may still take a later
  GT).  The true positive carries the highest score of the GT's hits, the false
  positives the others (ScanNet's running max / min).  "The order given" is
  that of mmdet3d's port and of the script under Python 3.7+ (insertion-ordered
  dicts); under Python 2 the script walks its prediction dict in hash order.
* AP: precision/recall at every unique score, an artificial (precision 1,
  recall 0) end point, the curve integrated with centred differences of recall.

COCO-style matching gives ``ap_coco`` (mean over IoU 0.50:0.05:0.95):

* Predictions go in descending score, ties in the order given (pycocotools'
  stable sort).  Each takes, of the counted GT not yet taken that it hits, the
  one of highest IoU (ties: the lowest id).  One that takes none is ignored if
  it hits a small GT (COCO's ignored GT) or if the void rule above ignores it;
  otherwise it is a false positive.  The result does not depend on the order
  given except among tied scores.
* AP as pycocotools computes it: 101-point interpolated precision (precision
  made non-increasing in recall, read at recall 0, 0.01, ..., 1, 0 beyond the
  highest recall reached, averaged).
* Unlike pycocotools: IoU strictly above the threshold (pycocotools: at least),
  the void rule in place of area ranges, no cap on detections, and equal IoU
  going to the lowest GT id (pycocotools: the last).

Values are in percent, like the papers' tables.  A class with GT but no
prediction has AP 0; a class without GT has none (NaN, written None) and is left
out of the mean.  ``all`` is the class-agnostic evaluation: every GT instance of
an evaluated class is one class, every prediction (whatever its label) is a
candidate.  Prediction files are read by ``prediction_files`` (re-exported here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..common.errors import UserError
from .prediction_files import Prediction, load_prediction, majority_per_group, prediction_from_instances

__all__ = ["CONVENTIONS", "METRIC_KEYS", "PRODUCT_CLASSES", "Prediction", "evaluate", "load_prediction",
           "prediction_from_instances"]

# The product's instance classes: labels.SEMANTIC_CLASSES without 0 unlabelled
# and 1 ground (copied, not imported, to keep this module numpy-only).
PRODUCT_CLASSES = {2: "main", 3: "distribution", 4: "tie", 5: "splice", 6: "chair"}

# Exact decimal thresholds: "IoU > 0.6" must not match an IoU of exactly 0.6.
# ScanNet's np.arange values drift up by < 1e-15, which no point-count IoU hits.
COCO_THRESHOLDS = tuple(round(0.50 + 0.05 * i, 2) for i in range(10))
SCANNET_THRESHOLDS = COCO_THRESHOLDS[:9]
_SCANNET_EVALUATED = SCANNET_THRESHOLDS + (0.25,)  # AP25 is reported beside the mean
# pycocotools' recall points: np.linspace(0, 1, 101).
_RECALL_POINTS = np.linspace(0.0, 1.0, 101)

CONVENTIONS = {
    "ap_coco": "COCO-style: greedy by score, IoU 0.50:0.05:0.95, 101-point interpolated AP",
    "ap_scannet": "ScanNet's evaluate_semantic_instance.py: predictions matched in the order given, "
                  "IoU 0.50:0.05:0.90",
    "ap50": "ScanNet's, IoU 0.50",
    "ap25": "ScanNet's, IoU 0.25",
    "precision50": "TP / (TP + FP) at IoU 0.50, ScanNet's matching",
    "recall50": "TP / GT instances at IoU 0.50, ScanNet's matching",
}
METRIC_KEYS = tuple(CONVENTIONS)


# ---------------------------------------------------------------- evaluation

@dataclass
class _Overlaps:
    """Point counts of one sample, predictions in the order given (ScanNet's matching depends on it)."""

    gt_class: np.ndarray          # (G,) class id of each GT instance
    gt_size: np.ndarray           # (G,) points
    pred_label: np.ndarray        # (K,)
    pred_score: np.ndarray        # (K,)
    pred_size: np.ndarray         # (K,) points
    intersection: np.ndarray      # (K, G) shared points
    void_intersection: np.ndarray  # (K,) points on void


@dataclass
class _Candidates:
    """One class's (or all's) predictions against its GT: what both matchings read."""

    iou: np.ndarray        # (K, G), predictions in the order given, GT in id order
    counted: np.ndarray    # (G,) GT of at least min_region_size points
    ignorable: np.ndarray  # (K,) share of each prediction on void or on small GT
    scores: np.ndarray     # (K,)


def evaluate(gt_instance: np.ndarray, gt_semantic: np.ndarray, prediction: Prediction,
             classes: dict[int, str], min_region_size: int = 100) -> dict:
    """ScanNet's and COCO-style AP of ``prediction`` against per-point GT; see the module docstring.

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
        per_class[name] = _metrics(_candidates(overlaps, overlaps.gt_class == class_id,
                                               overlaps.pred_label == class_id, min_region_size))
    everything = _metrics(_candidates(overlaps, np.ones(overlaps.gt_size.size, bool),
                                      np.ones(overlaps.pred_size.size, bool), min_region_size))
    return {
        "classes": {name: _json_metrics(m) for name, m in per_class.items()},
        "all": _json_metrics(everything),
        "mean": _json_metrics(_mean_over_classes_with_gt(per_class.values())),
        "conventions": dict(CONVENTIONS),
    }


def _overlaps(gt_instance, gt_semantic, prediction, class_ids, min_region_size) -> _Overlaps:
    n_points = gt_instance.size
    instance_ids, instance_classes = majority_per_group(gt_instance[gt_instance > 0],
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
    counts = np.zeros((kept.size, gt_ids.size + 1), dtype=np.int64)
    for row, k in enumerate(kept):
        counts[row] = np.bincount(column[masks[k]], minlength=gt_ids.size + 1)
    return _Overlaps(gt_class=gt_class, gt_size=gt_size, pred_label=labels[kept], pred_score=scores[kept],
                     pred_size=sizes[kept], intersection=counts[:, :-1], void_intersection=counts[:, -1])


def _candidates(overlaps: _Overlaps, gt_selected, pred_selected, min_region_size) -> _Candidates:
    inter = overlaps.intersection[np.ix_(pred_selected, gt_selected)]
    gt_size = overlaps.gt_size[gt_selected]
    pred_size = overlaps.pred_size[pred_selected]
    counted = gt_size >= min_region_size
    # Points a prediction may spend on void or on small GT without being a false positive.
    ignorable = (overlaps.void_intersection[pred_selected] + inter[:, ~counted].sum(axis=1)) / pred_size
    return _Candidates(iou=inter / (gt_size[None, :] + pred_size[:, None] - inter), counted=counted,
                       ignorable=ignorable, scores=overlaps.pred_score[pred_selected])


def _metrics(candidates: _Candidates) -> dict:
    """Both conventions' AP at each of their thresholds, reduced to the reported keys."""
    n_gt = int(candidates.counted.sum())
    defined = n_gt > 0 and candidates.scores.size > 0
    # ScanNet and COCO agree: AP 0 for a class with GT and no prediction, none without GT.
    undefined = 0.0 if n_gt else math.nan

    scannet = {}
    for threshold in _SCANNET_EVALUATED:
        y_true, y_score, missed = _match_scannet(candidates, threshold)
        scannet[threshold] = _scannet_average_precision(y_true, y_score, missed) if defined else undefined
        if threshold == 0.5:
            true_at_50 = y_true
    coco = [_interpolated_precision(_match_coco(candidates, threshold), n_gt) if defined else undefined
            for threshold in COCO_THRESHOLDS]

    tp = float(true_at_50.sum())
    fp = true_at_50.size - tp
    # Precision is left undefined (None) without GT, like AP, and without any prediction.
    return {
        "ap_coco": _percent(np.mean(coco)),
        "ap_scannet": _percent(np.mean([scannet[t] for t in SCANNET_THRESHOLDS])),
        "ap50": _percent(scannet[0.5]),
        "ap25": _percent(scannet[0.25]),
        "precision50": _percent(tp / (tp + fp)) if n_gt and tp + fp else math.nan,
        "recall50": _percent(tp / n_gt) if n_gt else math.nan,
        "gt_instances": n_gt,
    }


def _match_scannet(candidates: _Candidates, threshold: float):
    """ScanNet's assignment at one threshold: (y_true, y_score, GT left unmatched).

    Counted GT in id order; for each, its hits among the predictions not yet
    taken, in the order given: the first is taken.  ScanNet keeps the max of
    the hits' scores on the true positive and appends the min as a false
    positive at each further hit, which leaves the TP with the highest score
    and the FPs with the others.
    """
    hit = candidates.iou > threshold
    taken = np.zeros(hit.shape[0], bool)
    y_true, y_score, missed = [], [], 0
    for g in np.flatnonzero(candidates.counted):
        hits = np.flatnonzero(hit[:, g] & ~taken)
        if hits.size == 0:
            missed += 1
            continue
        taken[hits[0]] = True
        scores = np.sort(candidates.scores[hits])
        y_true += [1.0] + [0.0] * (hits.size - 1)
        y_score += [scores[-1]] + list(scores[:-1])

    unmatched = ~hit.any(axis=1) & (candidates.ignorable <= threshold)
    y_true += [0.0] * int(unmatched.sum())
    y_score += list(candidates.scores[unmatched])
    return np.array(y_true), np.array(y_score, dtype=float), missed


def _scannet_average_precision(y_true: np.ndarray, y_score: np.ndarray, missed: int) -> float:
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


def _match_coco(candidates: _Candidates, threshold: float) -> np.ndarray:
    """COCO-style greedy assignment at one threshold: is-TP of each prediction not ignored, by descending score."""
    hit = candidates.iou > threshold
    free = candidates.counted.copy()
    outcomes = []
    for k in np.argsort(-candidates.scores, kind="stable"):
        open_hits = np.flatnonzero(hit[k] & free)
        if open_hits.size:
            free[open_hits[np.argmax(candidates.iou[k, open_hits])]] = False
            outcomes.append(True)
        elif not (hit[k] & ~candidates.counted).any() and candidates.ignorable[k] <= threshold:
            outcomes.append(False)
    return np.array(outcomes, dtype=bool)


def _interpolated_precision(is_tp: np.ndarray, n_gt: int) -> float:
    """pycocotools' AP: precision made non-increasing, read at 101 recall points, averaged."""
    if is_tp.size == 0:
        return 0.0
    tp, fp = np.cumsum(is_tp), np.cumsum(~is_tp)
    recall = tp / n_gt
    precision = np.maximum.accumulate((tp / (tp + fp))[::-1])[::-1]
    # First prediction reaching each recall point; points beyond the last recall read 0.
    first = np.searchsorted(recall, _RECALL_POINTS, side="left")
    reached = first < precision.size
    return float(precision[first[reached]].sum() / _RECALL_POINTS.size)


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
