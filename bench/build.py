"""One benchmark measurement in a fresh process: build a layout at a level of detail.

    python -m rebar_synth.bench.build '{"layout": "slab", "params": {...}, "level": "full", ...}'

Prints one JSON line: build seconds (cold and warm), peak memory above the
process's baseline, evaluated vertices.  bench/suites.py runs one process per
configuration so memory peaks do not mix.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import bpy

from ..common.memory import peak_rss_mb
from ..model import layouts
from ..scene.build import build, evaluated_mesh_arrays

ASSETS = Path(__file__).resolve().parent.parent / "assets"


def measure(config: dict) -> dict:
    spec = layouts.make_spec(config["layout"], config.get("seed", 0), config.get("params"),
                             level_of_detail=config["level"], target_gsd_mm=config.get("gsd_mm"),
                             lighting_type="sky", ground_type="concrete")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    baseline = peak_rss_mb()
    times = []
    for _ in range(config.get("repeats", 3)):
        start = time.perf_counter()
        result = build(spec, assets_dir=ASSETS)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        depsgraph.update()
        times.append(time.perf_counter() - start)
    vertices = [len(evaluated_mesh_arrays(obj, depsgraph)[0]) for obj in result.bar_objects.values()]
    return {
        "bars": len(vertices), "vertices": sum(vertices), "vertices_per_bar": sum(vertices) / len(vertices),
        "cold_s": times[0], "warm_s": statistics.median(times[1:]) if len(times) > 1 else times[0],
        "peak_mb": peak_rss_mb() - baseline,
        "levels": sorted({d.level for d in result.details.values()}),
        "ribbed_bars": sum(d.ribs for d in result.details.values()),
        "blender": bpy.app.version_string,
    }


if __name__ == "__main__":
    print(json.dumps(measure(json.loads(sys.argv[1]))))
