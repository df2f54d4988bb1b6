"""An exported sample's labelled cloud in the viewport: one vertex per point with its ``instance``,
``semantic`` and ``distance`` attributes, and colour attributes that show each (the viewport's
Attribute colour; ``instance_colour`` is the active one)."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

from ..formats import ply
from ..truth.labels import DEFAULT_THRESHOLD_M
from .point_objects import kept_indices, point_object

OBJECT_NAME = "Rebar Labelled Cloud"
MAX_POINTS = 500_000  # a viewport cloud: enough to read every bar, light enough to orbit
SEMANTIC_COLOURS = np.array([[0.5, 0.5, 0.5, 1], [0.45, 0.35, 0.25, 1], [0.9, 0.2, 0.1, 1], [0.1, 0.5, 0.9, 1],
                             [0.95, 0.8, 0.1, 1], [0.6, 0.2, 0.8, 1], [0.1, 0.8, 0.4, 1]], dtype=np.float32)
DISTANCE_SCALE_M = DEFAULT_THRESHOLD_M  # white on the surface, dark at the label threshold and beyond


def instance_colours(instance: np.ndarray) -> np.ndarray:
    """A fixed colour per bar id (golden-ratio hues), grey where no bar."""
    hue = (instance * 0.618034) % 1.0
    rgb = np.clip(np.abs((hue[:, None] * 6 + np.array([0, 4, 2])) % 6 - 3) - 1, 0, 1) * 0.85 + 0.1
    rgb[instance <= 0] = 0.5
    return np.column_stack([rgb, np.ones(len(instance))]).astype(np.float32)


def show_sample(folder: Path) -> tuple[bpy.types.Object, str]:
    """(Re)create the cloud object of the sample in ``folder``; returns it and its status line."""
    data = ply.read(folder / "points.ply")
    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    data = data[kept_indices(len(data), MAX_POINTS)]
    obj = _cloud(np.column_stack([data["x"], data["y"], data["z"]]).astype(np.float32),
                 data["instance"].astype(np.int32), data["semantic"].astype(np.int32),
                 data["distance"].astype(np.float32))
    completeness = (metrics.get("quality") or {}).get("completeness_bars")
    shown = f"{completeness:.1%}" if completeness is not None else "100% (true surfaces)"
    return obj, (f"{metrics['points']:,} points, {metrics['labels']['instances']} bars, "
                 f"bar completeness {shown}")


def _cloud(points, instance, semantic, distance) -> bpy.types.Object:
    obj = point_object(OBJECT_NAME, points)
    mesh = obj.data
    mesh.attributes.new("instance", "INT", "POINT").data.foreach_set("value", instance)
    mesh.attributes.new("semantic", "INT", "POINT").data.foreach_set("value", semantic)
    mesh.attributes.new("distance", "FLOAT", "POINT").data.foreach_set("value", distance)
    shade = np.clip(1 - distance / DISTANCE_SCALE_M, 0.1, 1)
    colours = {"instance_colour": instance_colours(instance),
               "semantic_colour": SEMANTIC_COLOURS[np.clip(semantic, 0, len(SEMANTIC_COLOURS) - 1)],
               "distance_colour": np.column_stack([shade, shade, shade, np.ones(len(shade))]).astype(np.float32)}
    for name, values in colours.items():
        mesh.color_attributes.new(name, "FLOAT_COLOR", "POINT").data.foreach_set("color", values.ravel())
    mesh.color_attributes.active_color = mesh.color_attributes["instance_colour"]
    mesh.update()
    return obj
