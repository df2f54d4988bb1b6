"""COCO instance annotations from 16-bit instance masks (bar id per pixel, 0 = not rebar)."""

from __future__ import annotations

import cv2
import numpy as np

from ..truth.labels import ROLE_CLASS, SEMANTIC_CLASSES

CATEGORIES = [{"id": c, "name": SEMANTIC_CLASSES[c], "supercategory": "rebar"} for c in sorted(set(ROLE_CLASS.values()))]


def annotations(mask: np.ndarray, image_id: int, role_of: dict[int, str], first_id: int) -> list[dict]:
    """One annotation per bar visible in the mask: polygons (outer contours), bbox, area."""
    from scipy import ndimage  # heavy to import, and the command line's parser imports this module

    out = []
    for index, window in enumerate(ndimage.find_objects(mask)):  # one pass: each bar's bounding box
        bar_id = index + 1
        if window is None:
            continue
        binary = np.ascontiguousarray(mask[window] == bar_id, dtype=np.uint8)
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE,
                                       offset=(window[1].start, window[0].start))
        polygons = [c.reshape(-1).astype(float).tolist() for c in contours if len(c) >= 3]
        if not polygons:
            continue
        out.append({
            "id": first_id + len(out), "image_id": image_id, "category_id": ROLE_CLASS[role_of[bar_id]],
            "bar_id": bar_id, "segmentation": polygons, "area": int(binary.sum()),
            "bbox": [window[1].start, window[0].start, window[1].stop - window[1].start,
                     window[0].stop - window[0].start],
            "iscrowd": 0,
        })
    return out


def document(images: list[dict], anns: list[dict]) -> dict:
    return {"info": {"description": "Rebar Synth instance masks"}, "images": images, "annotations": anns,
            "categories": CATEGORIES}
