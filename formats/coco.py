"""COCO instance annotations from 16-bit instance masks (bar id per pixel, 0 = not rebar).

Each bar's segmentation is compressed RLE from ``pycocotools.mask.encode``, not a polygon.  A
polygon traced through the boundary pixels' centres (``cv2.findContours``) rasterises, in
pycocotools, half a pixel inside the mask all round: on bars 3-8 px wide that kept about half of
each bar, and a 1 px bar had no polygon at all.  RLE decodes to the mask exactly, at any width,
with holes.  Readers: pycocotools (``annToMask``, COCOeval) and mmdet's ``LoadAnnotations`` read
RLE as they are; detectron2 reads it with ``INPUT.MASK_FORMAT bitmask`` (its default ``polygon``
accepts polygons only).
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..truth.labels import ROLE_CLASS, SEMANTIC_CLASSES

CATEGORIES = [{"id": c, "name": SEMANTIC_CLASSES[c], "supercategory": "rebar"} for c in sorted(set(ROLE_CLASS.values()))]
LICENSE = {"id": 1, "name": "not specified: synthetic data made with Rebar Synth; its maker chooses the licence",
           "url": ""}


def annotations(mask: np.ndarray, image_id: int, role_of: dict[int, str], first_id: int) -> list[dict]:
    """One annotation per bar with at least one pixel in the mask: RLE segmentation, bbox, area."""
    from pycocotools import mask as rle_codec  # C extension: loaded when masks are written, not by the CLI's parser
    from scipy import ndimage  # heavy to import, and the command line's parser imports this module

    out = []
    for index, window in enumerate(ndimage.find_objects(mask)):  # one pass: each bar's bounding box
        bar_id = index + 1
        if window is None:
            continue
        rle = rle_codec.encode(np.asfortranarray(mask == bar_id, dtype=np.uint8))
        out.append({
            "id": first_id + len(out), "image_id": image_id, "category_id": ROLE_CLASS[role_of[bar_id]],
            "bar_id": bar_id, "segmentation": {"size": rle["size"], "counts": rle["counts"].decode("ascii")},
            "area": int(rle_codec.area(rle)),
            "bbox": [window[1].start, window[0].start, window[1].stop - window[1].start,
                     window[0].stop - window[0].start],
            "iscrowd": 0,
        })
    return out


def document(images: list[dict], anns: list[dict], description: str = "Rebar Synth instance masks",
             version: str = "") -> dict:
    """A whole COCO file: info, licenses, images (each under licence 1), annotations, categories."""
    return {"info": info(description, version), "licenses": [LICENSE],
            "images": [{"license": LICENSE["id"]} | image for image in images], "annotations": anns,
            "categories": CATEGORIES}


def info(description: str, version: str) -> dict:
    """COCO's ``info``.  Its date is written only under SOURCE_DATE_EPOCH (the reproducible-builds
    convention): a clock date would make the same seed write different bytes."""
    out = {"description": description, "version": version, "contributor": "Rebar Synth", "url": ""}
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "")
    if epoch.isdigit():
        created = time.gmtime(int(epoch))
        out |= {"year": created.tm_year, "date_created": time.strftime("%Y-%m-%dT%H:%M:%SZ", created)}
    return out
