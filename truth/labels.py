"""Per-point labels from the analytic bars: instance, semantic class and distance.

Also the synthetic-data paper's way (nearest neighbour in a uniform sampling
of the true surfaces), so the two can be compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .ground_truth import BarDistance, SurfaceSamples
from ..model.spec import ROLES

SEMANTIC_CLASSES = {0: "unlabelled", 1: "ground", 2: "main", 3: "distribution", 4: "tie", 5: "splice", 6: "chair"}
ROLE_CLASS = {"main": 2, "distribution": 3, "tie": 4, "stirrup": 4, "splice": 5, "chair": 6}
DEFAULT_THRESHOLD_M = 0.005  # farther than this from every bar: not rebar
EXACT_MARGIN_M = 0.01


@dataclass
class Labels:
    instance: np.ndarray  # int32, bar id, 0 = not rebar
    semantic: np.ndarray  # int32, SEMANTIC_CLASSES
    distance: np.ndarray  # float32, to the nearest nominal bar surface (m)


def bake(points: np.ndarray, bar_distance: BarDistance, threshold_m: float = DEFAULT_THRESHOLD_M,
         ground_z: float | None = 0.0) -> Labels:
    """Analytic labels: the nearest bar within the threshold, else ground (near z = ground_z) or unlabelled.

    Distances are exact up to EXACT_MARGIN_M past the threshold; beyond, they are never too short
    and mostly exact (measured on the default slab: median 0, 99th percentile 1.3 mm, at worst 18 mm
    too long), and no label depends on them (``BarDistance.query(exact_within=...)``).
    """
    ids, distance = bar_distance.query(points, exact_within=threshold_m + EXACT_MARGIN_M)
    rebar = distance <= threshold_m
    role_of = {bar.id: ROLE_CLASS[bar.role] for bar in bar_distance.bars}
    classes = np.zeros(max(role_of) + 1, dtype=np.int32)  # by every bar, not only those near some point
    for bar_id, cls in role_of.items():
        classes[bar_id] = cls
    semantic = np.where(rebar, classes[ids], 0).astype(np.int32)
    if ground_z is not None:
        semantic[~rebar & (np.abs(points[:, 2] - ground_z) <= threshold_m)] = 1
    return Labels(np.where(rebar, ids, 0).astype(np.int32), semantic, distance.astype(np.float32))


def nearest_neighbour(points: np.ndarray, truth: SurfaceSamples, threshold_m: float = DEFAULT_THRESHOLD_M) -> np.ndarray:
    """The paper's labels: the bar id of the nearest true-surface sample within the threshold."""
    distance, index = cKDTree(truth.points).query(points, distance_upper_bound=threshold_m, workers=-1)
    index = np.minimum(index, len(truth.points) - 1)  # misses come back as len(points), with distance inf
    return np.where(distance <= threshold_m, truth.bar_id[index], 0).astype(np.int32)


def statistics(labels: Labels) -> dict:
    names = SEMANTIC_CLASSES
    per_class = {names[int(c)]: int(n) for c, n in zip(*np.unique(labels.semantic, return_counts=True))}
    rebar = labels.instance > 0
    return {
        "points": int(len(labels.instance)),
        "rebar_points": int(rebar.sum()),
        "instances": int(len(np.unique(labels.instance[rebar]))),
        "points_per_class": per_class,
        "distance_mm_rebar": {
            "median": float(np.median(labels.distance[rebar]) * 1000) if rebar.any() else None,
            "p95": float(np.percentile(labels.distance[rebar], 95) * 1000) if rebar.any() else None,
        },
    }


def role_index_to_class(role_index: np.ndarray) -> np.ndarray:
    lookup = np.array([ROLE_CLASS[r] for r in ROLES], dtype=np.int32)
    return lookup[role_index]
