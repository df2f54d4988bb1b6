"""The command line's arguments: the parser of every command, and what turns arguments into options.

A usage mistake is a ``UserError`` like any other (one line, exit 2), raised by ``_Parser.error``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ..capture.cameras import AUTO_VIEWS, LOOP, MAX_VIEWS, SAMPLERS, WALK_STEP_MM
from ..capture.render_presets import NAMES as RENDER_PRESETS
from ..common.errors import UserError
from ..formats import scans
from ..formats.mesh_export import SUFFIXES as MESH_EXPORT_SUFFIXES
from ..formats.oneformer3d import REBAR_CLASS_IDS
from ..model import defects, layouts, spec as spec_mod
from ..model.appearance import DEFAULT_FINISH, hdri_files
from ..model.spec import GROUND_TYPES, LIGHTING_TYPES, LOD_LEVELS, STEEL_FINISHES
from ..pipeline import quality_presets
from ..pipeline.photo_scan import CAMERA_MODELS, PhotoScanOptions
from ..pipeline.executors import CLUSTERS, DEFAULT_TIMEOUT_S, EXECUTORS, ExecutorOptions
from ..pipeline.sample import MODES, SampleOptions
from ..pipeline.storage import is_url, local_path
from ..pipeline.sweep import FACTORS
from ..recon.photogrammetry import POSE_SOURCES, PhotogrammetryOptions
from ..recon.sfm import MAPPERS, MATCHERS, SfmOptions

EXTENSION_DIR = Path(__file__).resolve().parent.parent


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line and exit 2 like every other user error."""

    def error(self, message: str):
        raise UserError(f"{message} (see {self.prog} --help)", field="arguments")


def _layout_help() -> str:
    lines = ["layout parameters (--param NAME=VALUE; drawn from the seed when left out):"]
    for layout, params in layouts.PARAMS.items():
        lines.append(f"  {layout}: " + ", ".join(params))
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="rebar_synth", description="Labelled synthetic rebar scenes in Blender.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _make_commands(commands)
    _inspect_commands(commands)
    _photo_commands(commands)
    _bench_command(commands)
    return parser


def _make_commands(commands) -> None:
    """generate, sample, dataset and sweep: the commands that make scenes and samples."""
    gen = commands.add_parser("generate", help="make a spec and its Blender scene",
                              description="Write DIR/spec.json and DIR/scene.blend from a layout rule "
                                          "and a seed, or from a spec file.",
                              epilog=_layout_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    _scene_arguments(gen)
    gen.add_argument("--no-blend", action="store_true", help="write spec.json only (no Blender needed)")

    sample = commands.add_parser("sample", help="render and reconstruct one labelled sample",
                                 description="spec -> scene -> cameras -> renders -> reconstruction -> labels, "
                                             "written to DIR as one complete folder.",
                                 epilog=_layout_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    _scene_arguments(sample)
    _capture_arguments(sample)

    data = commands.add_parser("dataset", help="many samples from consecutive seeds, resumable",
                               description="Samples seeded SEED, SEED+1, ... in DIR/samples/, then the "
                                           "OneFormer3D/mmdet3d and COCO files.  Rerun to resume.",
                               epilog=_layout_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    data.add_argument("--layout", choices=layouts.LAYOUTS, default="slab", help="layout rule (default: slab)")
    data.add_argument("--count", type=int, required=True, help="number of samples")
    data.add_argument("--seed", type=int, default=0, help="seed of the first sample (default 0)")
    data.add_argument("--out", type=dataset_target, required=True,
                      help="dataset folder (shared by the workers, for a cluster) or an fsspec URL (s3://, gs://, "
                           "file://...; the backend's package installed, e.g. s3fs)")
    data.add_argument("--split", type=float, default=0.8, help="share of samples in the train split (default 0.8)")
    data.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    data.add_argument("--level-of-detail", choices=LOD_LEVELS)
    data.add_argument("--hdri-dir", type=Path)
    data.add_argument("--ground", choices=GROUND_TYPES)
    data.add_argument("--lighting", choices=LIGHTING_TYPES)
    data.add_argument("--steel", choices=STEEL_FINISHES)
    data.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)
    _executor_arguments(data)
    _capture_arguments(data)

    sweep = commands.add_parser("sweep", help="where sfm-mvs fails: one factor at a time, several seeds, CSV + chart",
                                description="Runs sample --mode sfm-mvs for every value of one factor and "
                                            "several seeds (finished runs are reused), then writes "
                                            "DIR/sweep_<factor>.csv and DIR/sweep_<factor>.png.")
    sweep.add_argument("--factor", required=True, choices=tuple(FACTORS))
    sweep.add_argument("--values", help="comma-separated values (default per factor: "
                                        + "; ".join(f"{k} {v[1]}" for k, v in FACTORS.items()) + ")")
    sweep.add_argument("--seeds", type=int, default=3, help="seeds per value (default 3)")
    sweep.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    sweep.add_argument("--out", type=Path, required=True)
    sweep.add_argument("--layout", choices=layouts.LAYOUTS, default="slab")
    sweep.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    sweep.add_argument("--ground", choices=GROUND_TYPES)
    sweep.add_argument("--lighting", choices=LIGHTING_TYPES)
    sweep.add_argument("--steel", choices=STEEL_FINISHES)
    sweep.add_argument("--level-of-detail", choices=LOD_LEVELS)
    sweep.add_argument("--hdri-dir", type=Path)
    _executor_arguments(sweep)
    _capture_arguments(sweep)
    sweep.set_defaults(mode="sfm-mvs")  # where photogrammetry fails; the other modes can be swept too


SCAN_FILES = "a sample folder (its points.ply) or a scan file: " + ", ".join(s[1:] for s in scans.SUFFIXES)
SCAN_FORMATS = ("Scans: PLY (ASCII or binary, any properties; with faces, a mesh), OBJ, GLB/glTF, OFF and STL meshes "
                "(sampled every --sample-mm), XYZ/TXT/PTS point lists (x y z first on each line), LAS and LAZ.  "
                "Units: metres, except glTF (metres by its specification) and LAS with a coordinate system "
                "(its unit); --units overrides.  Up: Z, except glTF (Y); --up overrides.")


def _scan_arguments(parser, what: str) -> None:
    """--units, --up and --sample-mm: how a foreign scan file becomes metric Z-up points."""
    group = parser.add_argument_group(f"reading {what}")
    group.add_argument("--units", choices=tuple(scans.UNITS),
                       help="the file's unit (default: the file's own where it has one, else m)")
    group.add_argument("--up", choices=scans.UP_AXES, help="the file's up axis (default: y for glTF, else z)")
    group.add_argument("--sample-mm", type=float, default=scans.DEFAULT_SAMPLE_MM,
                       help="a mesh becomes one point per SAMPLE_MM x SAMPLE_MM mm of its surface, a grid's density "
                            f"(default {scans.DEFAULT_SAMPLE_MM}, the labels' own sampling)")


def _inspect_commands(commands) -> None:
    """evaluate, segment, inspect, track, export-ifc, export-mesh and validate: the commands that read and judge."""
    ev = commands.add_parser("evaluate", help="instance AP of a per-point prediction against a sample's labels",
                             description="AP over IoU 0.50:0.05:0.95 (ap_coco) and 0.50:0.05:0.90 (ap_scannet, "
                                         "ScanNet's code), AP50, AP25, precision and recall at IoU 0.5, per class "
                                         "and overall.  Prediction formats: inspection/prediction_files.py.  A "
                                         "prediction made on another cloud (--scan, or a labelled cloud as --pred) "
                                         "is carried to the sample's points, each taking its nearest scan point's "
                                         "within --match-mm; that cloud must be in the sample's frame.  "
                                         + SCAN_FORMATS)
    ev.add_argument("--sample", type=Path, required=True, help="sample folder (its points.ply holds the labels)")
    ev.add_argument("--pred", type=Path, required=True,
                    help="per-point instance ids (.npy/.txt/.npz) or OneFormer3D .npz, over the sample's points or "
                         "--scan's; or a cloud (.ply, .las, .laz) whose points carry an 'instance' property or "
                         "LAS extra dimension (optional: 'semantic', 'score')")
    ev.add_argument("--scan", type=Path, help="the scan file the prediction's ids index, when not the sample's own "
                                              "points.ply: " + ", ".join(s[1:] for s in scans.SUFFIXES))
    ev.add_argument("--match-mm", type=float, default=10.0,
                    help="with another cloud: a sample point farther than this from every scan point gets no "
                         "prediction (default 10)")
    ev.add_argument("--out", type=Path, help="write the full metrics here as JSON")
    ev.add_argument("--min-region-size", type=int, default=100, help="ignore smaller true instances (ScanNet: 100)")
    ev.add_argument("--label-offset", type=int, default=REBAR_CLASS_IDS[0],
                    help="added to a OneFormer3D .npz's 0-based instance labels to make class ids (default "
                         f"{REBAR_CLASS_IDS[0]}: a model trained on this project's infos, classes main..chair)")
    _scan_arguments(ev, "--scan or a cloud --pred")

    seg = commands.add_parser("segment", help="baseline instance segmentation of a sample's points (CPU, no training)",
                              description="Writes per-point ids over the scan's points in the order read (a mesh: "
                                          "its seeded samples, the same at the same --sample-mm).  " + SCAN_FORMATS)
    seg.add_argument("--sample", type=Path, required=True, help=SCAN_FILES)
    seg.add_argument("--out", type=Path, required=True, help="prediction .npz (instance, line, score_ids, score_values)")
    _scan_arguments(seg, "--sample")

    ins = commands.add_parser("inspect", help="scan against design: diameters, spacings, issues, report picture",
                              description="Writes DIR/report.json and DIR/plan.png.  Defaults: bar spacing +- "
                                          "max(10 %%, 15 mm), tie spacing +- 1/12 of the member.  " + SCAN_FORMATS)
    ins.add_argument("--design", type=Path, required=True, help="design spec (.json) or IFC (.ifc)")
    ins.add_argument("--scan", type=Path, required=True, help=SCAN_FILES)
    ins.add_argument("--out", type=Path, required=True, help="report folder")
    _inspection_arguments(ins)
    ins.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)
    _scan_arguments(ins, "--scan")

    tr = commands.add_parser("track", help="issues across checkpoints: persisting, resolved, not checked, new")
    tr.add_argument("--reports", type=Path, nargs="+", required=True, help="report.json files (or folders), in time order")
    tr.add_argument("--out", type=Path, required=True, help="tracking .json")

    ifc = commands.add_parser("export-ifc", help="write a spec as IFC4 (IfcReinforcingBar, swept-disk bodies)")
    ifc.add_argument("--spec", type=Path, required=True)
    ifc.add_argument("--out", type=Path, required=True, help=".ifc file")

    mesh = commands.add_parser("export-mesh",
                               help="write the rebar as a triangle mesh labelled per face (PLY, GLB, OBJ)",
                               description="Each bar's nominal tube, in metres.  PLY: one mesh with the face "
                                           "properties bar_id and semantic (the role's class, as in the point "
                                           "labels), Z up.  GLB (Y up, as glTF requires) and OBJ (Z up): one "
                                           "object per bar named bar_00001_main.  For CloudCompare, MeshLab, "
                                           "Open3D or Blender.")
    mesh.add_argument("--spec", type=Path, required=True,
                      help="spec (.json), design IFC (.ifc), or a sample folder (its spec.json: the bars as built)")
    mesh.add_argument("--out", type=Path, required=True, help="mesh file: " + ", ".join(MESH_EXPORT_SUFFIXES))

    val = commands.add_parser("validate", help="check a spec file (exit 0 valid, 2 otherwise)")
    val.add_argument("file", type=Path)
    val.add_argument("--all", action="store_true", help="list every problem, one per line")


def _inspection_arguments(parser) -> None:
    """Tolerances, sizes and registration: what inspect and survey judge a scan by."""
    parser.add_argument("--spacing-tolerance-mm", type=float, default=15.0,
                        help="bar spacing tolerance floor in mm (default 15)")
    parser.add_argument("--spacing-tolerance-ratio", type=float, default=0.10,
                        help="bar spacing tolerance as a share of the design spacing (default 0.10; 0: a plain "
                             "+- --spacing-tolerance-mm)")
    parser.add_argument("--tie-tolerance-share", type=float, default=1 / 12, help="of the member's least dimension")
    parser.add_argument("--diameters", default="auto",
                        help="candidate sizes: auto (the design's series), cns, astm, or designations D10,D13,...")
    parser.add_argument("--register", default="auto", choices=("auto", "always", "never"),
                        help="register the scan to the design first (auto: unless nearly all rebar lies on "
                             "design bars; it turns the scan about Z only)")
    parser.add_argument("--silhouettes", default="auto", choices=("auto", "off"),
                        help="size bars by their outlines in the scan's photographs (auto: where the scan "
                             "folder keeps its sparse model and photographs, as sample and reconstruct leave "
                             "them; off: by the cloud's circles alone)")


PHOTO_HELP = ("Photographs: JPEG, PNG or HEIC (with pillow-heif), any size, about 10 to several hundred, with an "
              "AprilTag 36h11 of known size lying flat in view of at least two of them.  The focal length comes "
              "from EXIF (35 mm equivalent, or focal length and sensor width) or --camera; SfM refines it with "
              "a distortion model.  Exit 3, with SCAN/reconstruction.json saying what was found, when no scan "
              "can be made (too few images registered, no tag, no focal length, blurred images).")


def _photo_commands(commands) -> None:
    """reconstruct and survey: a user's own photographs to a metric scan, and visits to reports."""
    rec = commands.add_parser("reconstruct", help="a folder of photographs -> a metric scan (SfM, tag scale, MVS)",
                              description="Writes SCAN/points.ply (metres, colours, Z up, origin at the tag), "
                                          "SCAN/sparse (the COLMAP model) and SCAN/reconstruction.json.  "
                                          + PHOTO_HELP)
    rec.add_argument("--images", type=Path, required=True, help="folder of photographs (searched recursively)")
    rec.add_argument("--out", type=Path, required=True, help="scan folder SCAN")
    _photo_arguments(rec)

    survey = commands.add_parser("survey", help="dated photo folders -> a scan and a report per visit, and "
                                                "the issues tracked between visits",
                                 description="For each visit folder (in name order: name them by date, e.g. "
                                             "2026-03-02): reconstruct into OUT/<visit>/scan, inspect into "
                                             "OUT/<visit>/report; then OUT/tracking.json.  " + PHOTO_HELP)
    survey.add_argument("--design", type=Path, required=True, help="design spec (.json) or IFC (.ifc)")
    survey.add_argument("--visits", type=Path, nargs="+", required=True, help="photo folders, one per visit")
    survey.add_argument("--out", type=Path, required=True, help="survey folder")
    _photo_arguments(survey)
    _inspection_arguments(survey)


def _photo_arguments(parser) -> None:
    group = parser.add_argument_group("photographs")
    group.add_argument("--apriltag-mm", help="black square of the tag(s) in mm: one size for every 36h11 tag "
                                             "(80), or per id (0:80,1:120; several tags check each other)")
    group.add_argument("--scale-points", help="instead of a tag: a known distance, as a .json file of two points "
                                              "each clicked in two or more photographs ({\"distance_mm\": 500, "
                                              "\"points\": [{\"IMG_1.jpg\": [x, y], \"IMG_2.jpg\": [x, y]}, "
                                              "{...}]}), or ID,ID,MM: two sparse point ids of this run's model; up "
                                              "from the dominant ground plane")
    group.add_argument("--camera", help="overrides EXIF: FOCAL_MM,SENSOR_WIDTH_MM or FOCAL_PX")
    group.add_argument("--camera-model", default="SIMPLE_RADIAL", choices=CAMERA_MODELS,
                       help="distortion model refined by SfM (default SIMPLE_RADIAL; OPENCV for wide lenses)")
    group.add_argument("--matcher", default="auto", choices=MATCHERS,
                       help="feature matching (default auto: exhaustive up to 150 images, beyond sequential in "
                            "EXIF time order)")
    group.add_argument("--mapper", default="incremental", choices=MAPPERS)
    group.add_argument("--max-image-size", type=int, default=1600,
                       help="dense stereo works on images at most this many px on their long side (default 1600)")
    group.add_argument("--min-registered", type=float, default=0.5,
                       help="share of the images SfM must register (default 0.5)")
    group.add_argument("--dense-backend", default="auto", choices=("auto", "cuda", "cpu"))
    group.add_argument("--seed", type=int, default=0)


def photo_scan_options(args):
    return PhotoScanOptions(apriltag_mm=_tag_sizes(args.apriltag_mm), scale_points=_scale_points(args.scale_points),
                            camera=_camera(args.camera), camera_model=args.camera_model,
                            sfm=SfmOptions(matcher=args.matcher, mapper=args.mapper, seed=args.seed),
                            max_image_size=args.max_image_size, min_registered=args.min_registered,
                            dense_backend=args.dense_backend).check()


def _numbers(text: str, separator: str, flag: str, allowed: str) -> list[float]:
    try:  # float() of the user's text: the only ValueError this can catch is a malformed number
        return [float(part) for part in text.split(separator)]
    except ValueError:
        raise UserError(f"{text!r} is not allowed; allowed: {allowed}", field=flag) from None


def _tag_sizes(text: str | None) -> dict:
    if text is None:
        return {}
    allowed = "a size in mm (80) or ID:MM pairs (0:80,1:120)"
    if ":" not in text:
        return {None: _numbers(text, ",", "--apriltag-mm", allowed)[0]}
    sizes = {}
    for item in text.split(","):
        tag_id, _, size = item.partition(":")
        if not tag_id.strip().isdigit():
            raise UserError(f"{item!r} is not allowed; allowed: {allowed}", field="--apriltag-mm")
        sizes[int(tag_id)] = _numbers(size, ",", "--apriltag-mm", allowed)[0]
    return sizes


def _scale_points(text: str | None) -> tuple | dict | None:
    if text is None:
        return None
    if text.lower().endswith(".json"):
        return _clicked_scale_points(Path(text))
    values = _numbers(text, ",", "--scale-points", "ID,ID,MM, e.g. 1204,3310,500")
    if len(values) != 3 or not values[0].is_integer() or not values[1].is_integer() or values[2] <= 0:
        raise UserError(f"{text!r} is not allowed; allowed: ID,ID,MM, e.g. 1204,3310,500", field="--scale-points")
    return int(values[0]), int(values[1]), values[2]


def _clicked_scale_points(path: Path) -> dict:
    """{"distance_mm": 500, "points": [{"IMG_1.jpg": [x, y], "IMG_2.jpg": [x, y]}, {...}]}: two points, each
    in two or more photographs' pixels (the top-left pixel's centre at 0.5, 0.5), and their distance."""
    allowed = ('a .json file {"distance_mm": 500, "points": [{"IMG_1.jpg": [x, y], "IMG_2.jpg": [x, y]}, '
               '{...}]}: two points, each in 2 or more photographs')
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"'{path}' is not readable as JSON ({exc}); allowed: {allowed}", field="--scale-points") from None
    points = document.get("points") if isinstance(document, dict) else None
    distance = document.get("distance_mm") if isinstance(document, dict) else None
    if (not isinstance(distance, (int, float)) or isinstance(distance, bool) or not distance > 0
            or not isinstance(points, list) or len(points) != 2
            or not all(isinstance(p, dict) and len(p) >= 2 and all(_is_pixel(xy) for xy in p.values()) for p in points)):
        raise UserError(f"'{path}' is not allowed; allowed: {allowed}", field="--scale-points")
    return {"distance_mm": float(distance), "points": [{name: tuple(map(float, xy)) for name, xy in p.items()}
                                                       for p in points]}


def _is_pixel(xy) -> bool:
    return (isinstance(xy, list) and len(xy) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in xy))


def _camera(text: str | None) -> tuple | None:
    if text is None:
        return None
    values = _numbers(text, ",", "--camera", "FOCAL_MM,SENSOR_WIDTH_MM (4.25,5.6) or FOCAL_PX (3100)")
    if len(values) not in (1, 2) or min(values) <= 0:
        raise UserError(f"{text!r} is not allowed; allowed: FOCAL_MM,SENSOR_WIDTH_MM (4.25,5.6) or FOCAL_PX (3100)",
                        field="--camera")
    return tuple(values)


def _bench_command(commands) -> None:
    bench = commands.add_parser("bench", help="measure build time, memory and vertices; write BENCHMARKS.md")
    bench.add_argument("--out", type=Path, help="the report (default BENCHMARKS.md); with --suite tradeoffs, "
                                                 "the folder of its runs, CSVs, charts and tradeoffs.md "
                                                 "(default benchmarks/tradeoffs)")
    bench.add_argument("--benchmarks", type=Path, default=EXTENSION_DIR / "BENCHMARKS.md",
                       help="with --suite tradeoffs: the report that embeds its charts (default BENCHMARKS.md)")
    bench.add_argument("--repeats", type=int, default=3)
    bench.add_argument("--suite", choices=("all", "build", "sample", "sfm", "front", "sweep", "inspect", "photos",
                                            "photos-dense", "site", "tradeoffs", "scaleout"),
                       default="all",
                       help="build: scene build per level of detail; sample: sample stages per mode and preset; "
                            "sfm: the photogrammetric sample on the slab default; front: its resolution, render samples and "
                            "views against each other at equal time; sweep: where sfm-mvs fails; "
                            "inspect: segmentation, diameters and spacings against the truth; photos: reconstruct from "
                            "phone-like JPEGs, then inspect, no truth used; photos-dense: the scans --reinspect DIR holds, "
                            "their clouds made again at smaller dense sizes and inspected; site: false alarms and missed defects on "
                            "3 m and 6 m slabs over 8 seeds; tradeoffs: speed "
                            "against accuracy over modes, presets, views and levels of detail; scaleout: samples "
                            "per hour, local against Dask, 1 and 2 workers, projected to more (these six not in all)")
    bench.add_argument("--factor", action="append", metavar="F",
                       help="with --suite sweep: rerun only this factor's section (repeatable; default: every "
                            "factor; a wrong name lists them)")
    bench.add_argument("--measure-at-most", type=int, metavar="N",
                       help="with --suite photos: measure at most N of the scenes not yet kept in benchmarks/photos/SIZE "
                            "in this run; the section lists the rest as not measured yet (0: the section from the kept rows alone; "
                            "default: all)")
    bench.add_argument("--keep-scans", type=Path, metavar="DIR",
                       help="with --suite photos: keep each measured scene's capture, hidden truth, photographs and "
                            "scan under DIR/LAYOUT-SEED, to look into (DIR: a new or empty folder; default: deleted)")
    bench.add_argument("--reinspect", type=Path, metavar="DIR",
                       help="with --suite photos: inspect the kept scans under DIR (from --keep-scans) again, each "
                            "row keeping its reconstruction's figures and commit; other rows stay as kept; with "
                            "--suite photos-dense (where it is needed): the scans to make again at smaller dense sizes")
    size = bench.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_const", const="quick", dest="size",
                      help="tradeoffs on the small scene, under 15 minutes on 2 cores")
    size.add_argument("--size", choices=("tiny", "quick", "seeds", "full"),
                      help="tradeoffs grid, scaleout samples, front captures (seeds: the default capture at 4 and 8 "
                           "render samples on more seeds), photos and site scenes, or inspect seeds (default full)")
    _executor_arguments(bench, "with --suite tradeoffs: where its runs run")


def _executor_arguments(parser, title: str = "where the samples run") -> None:
    """--executor and its options: this machine's processes, or a Dask cluster (pipeline/executors.py)."""
    group = parser.add_argument_group(title)
    group.add_argument("--executor", choices=EXECUTORS, default="local",
                       help="local: processes on this machine (default); dask: a Dask cluster's workers")
    group.add_argument("--workers", type=int, default=1,
                       help="local: parallel sample processes, each its own Blender (default 1); dask --cluster local "
                            "without --cluster-config: worker processes")
    group.add_argument("--scheduler", metavar="ADDRESS", help="dask: a running scheduler, e.g. tcp://head:8786")
    group.add_argument("--cluster", choices=CLUSTERS, help="dask: start a cluster here (local), on SSH hosts or as "
                                                           "SLURM jobs, from --cluster-config")
    group.add_argument("--cluster-config", type=Path, metavar="FILE",
                       help="TOML: cores, memory and GPU slots per sample and per worker, a timeout, SSH hosts, "
                            "SLURM walltime/queue (README: More than one machine)")
    group.add_argument("--sample-timeout", type=float, metavar="SECONDS",
                       help=f"stop a sample process running longer (default: the config file's, else "
                            f"{DEFAULT_TIMEOUT_S:g})")


def dataset_target(text: str) -> Path | str:
    """A dataset's --out: a folder, or an fsspec URL kept as text (a Path would fold its //)."""
    return text if is_url(text) else Path(local_path(text))


def executor_options(args) -> ExecutorOptions:
    return ExecutorOptions.from_arguments(args.executor, args.workers, args.scheduler, args.cluster,
                                          args.cluster_config, args.sample_timeout)


def _scene_arguments(parser) -> None:
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--layout", choices=layouts.LAYOUTS, help="layout rule (default: slab)")
    source.add_argument("--spec", type=Path, help="build from this spec.json instead of a layout rule; a sample's "
                                                  "spec.json also gives its capture to the flags not given")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a layout parameter (repeatable); VALUE is JSON or a bare word")
    parser.add_argument("--level-of-detail", choices=LOD_LEVELS, help="geometry detail (default: auto, from the GSD)")
    parser.add_argument("--gsd-mm", type=float, help="target ground sampling distance, mm per pixel "
                                                     "(default: from the capture, or a phone at 0.7 m, 1024 px)")
    parser.add_argument("--hdri-dir", type=Path, help="folder of .hdr/.exr files to light with")
    parser.add_argument("--ground", choices=GROUND_TYPES, help="ground material (default: drawn from the seed)")
    parser.add_argument("--lighting", choices=LIGHTING_TYPES, help="hdri or sky (default: drawn from the seed)")
    parser.add_argument("--steel", choices=STEEL_FINISHES,
                        help="the bars' finish: mixed (mill scale, some rust; the default), rusty or bright "
                             "(shiny steel mirrors the sky, which photogrammetry places inside the bar)")
    parser.add_argument("--defects", help="as-built defects: 'random' (one of each kind), a JSON list or a .json "
                                          "file, e.g. '[{\"type\": \"shift\", \"bar\": 3, \"by_m\": 0.04}]'; "
                                          f"kinds: {', '.join(defects.KINDS)}")


def _capture_arguments(parser) -> None:
    parser.add_argument("--quality", choices=tuple(quality_presets.QUALITIES),
                        help="fast (depth, 24 views, no beauty images), balanced (depth, 48 views, images) or "
                             "faithful (sfm-mvs, 48 views); the options below override it")
    parser.add_argument("--mode", choices=MODES, help="reconstruction mode (default: sfm-mvs)")
    parser.add_argument("--views", help="camera views, or auto (default): as many as the sampler takes to cover "
                                        "the bars (lanes over a slab, a walk at its step), 48 for an orbit (the paper's 48-79)")
    parser.add_argument("--resolution", help="WxH in pixels (default 640x480)")
    parser.add_argument("--preset", choices=RENDER_PRESETS,
                        help="render preset (default auto: draft, or standard where ribs are modelled)")
    parser.add_argument("--samples", type=int, help="Cycles samples a pixel (default: the preset's)")
    parser.add_argument("--sampler", default="auto", choices=("auto", *SAMPLERS),
                        help="camera sampler (default auto: lanes over a slab, orbit around a column, wall or beam)")
    parser.add_argument("--distance", help="camera distance in m, NEAR-FAR or one value "
                                           "(default: 0.6-0.8, columns 0.3-0.5)")
    parser.add_argument("--walk-step-mm", default=str(WALK_STEP_MM), type=_walk_step,
                        help=f"walk sampler: mm between frames (default {WALK_STEP_MM:g}), or loop: the views spread "
                             "evenly round one whole walk")
    parser.add_argument("--images", action=argparse.BooleanOptionalAction, default=None,
                        help="render beauty images (default: yes, except in mesh mode)")
    parser.add_argument("--image-format", default="png", choices=("png", "jpeg"))
    photo = parser.add_argument_group("sfm-mvs mode")
    photo.add_argument("--pose-source", default="gt-align", choices=POSE_SOURCES,
                       help="how the model reaches the true frame: camera centres (default), an AprilTag in the "
                            "scene, or the exact poses (no SfM)")
    photo.add_argument("--matcher", default="auto", choices=MATCHERS,
                       help="feature matching (default auto: sequential for walk, exhaustive up to 150 views)")
    photo.add_argument("--mapper", default="incremental", choices=MAPPERS, help="SfM mapper (default: incremental)")
    photo.add_argument("--min-registered", type=float, default=0.5,
                       help="share of images the model must register to count as success (default 0.5)")
    photo.add_argument("--dense-backend", default="auto", choices=("auto", "cuda", "cpu"),
                       help="dense stereo: auto picks CUDA PatchMatch where pycolmap has CUDA, else the CPU sweep")
    photo.add_argument("--icp", action="store_true", help="refine the alignment by ICP against the true surface")
    photo.add_argument("--apriltag-mm", type=float,
                       help="place an AprilTag 36h11 of this size beside the bars (default: with --pose-source "
                            "apriltag, 80 mm)")


# ---------------------------------------------------------------- arguments to options

def _views(text) -> int | str:
    if text == AUTO_VIEWS or isinstance(text, int):
        return text
    if not str(text).isdigit():
        raise UserError(f"{text!r} is not a view count; allowed: 1 to {MAX_VIEWS}, or {AUTO_VIEWS}", field="--views")
    return int(text)


def _resolution(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    if not sep or not width.isdigit() or not height.isdigit():
        raise UserError(f"{text!r} is not WxH; allowed: e.g. 640x480", field="--resolution")
    return int(width), int(height)


def _distance(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:  # float() of the user's text: the only ValueError this can catch is a malformed number
        parts = [float(p) for p in text.split("-")] if "-" in text.strip("-") else [float(text)] * 2
    except ValueError:
        parts = []
    if len(parts) != 2:
        raise UserError(f"{text!r} is not a distance; allowed: meters as NEAR-FAR or one value", field="--distance")
    return parts[0], parts[1]


def _walk_step(text: str) -> float | str:
    if text == LOOP:
        return LOOP
    try:
        return float(text)
    except ValueError:
        raise UserError(f"{text!r} is not allowed; allowed: mm between frames, or loop", field="--walk-step-mm") from None


def _recorded_capture(args) -> None:
    """With --spec and no --quality: every capture flag not given takes what the spec's own capture
    block recorded, so the spec.json a sample wrote makes that same sample again."""
    if getattr(args, "spec", None) is None or args.quality is not None:
        return
    capture = spec_mod.load(args.spec).get("capture")
    if not isinstance(capture, dict):
        return
    resolution, distance = _pair(capture.get("resolution")), _pair(capture.get("distance_m"))
    recorded = {"mode": capture.get("mode"), "views": capture.get("views"), "preset": capture.get("preset"),
                "samples": capture.get("samples"),
                "resolution": "x".join(str(int(v)) for v in resolution) if resolution else None,
                "distance": "-".join(f"{v:g}" for v in distance) if distance else None}
    for name, allowed in (("mode", MODES), ("preset", RENDER_PRESETS)):
        if getattr(args, name) is None and recorded[name] is not None and recorded[name] not in allowed:
            raise UserError(f"{recorded[name]!r} is not allowed; allowed: {', '.join(allowed)}", field=f"capture.{name}")
    for name, value in recorded.items():
        if getattr(args, name, None) is None and value is not None:
            setattr(args, name, value)
    if args.sampler == "auto" and capture.get("sampler") in SAMPLERS:
        args.sampler = capture["sampler"]


def _pair(value) -> tuple[float, float] | None:
    """Two numbers of a spec's capture block, or None: a hand-written block may hold anything, and the flags
    then keep their own defaults."""
    if isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                           for v in value):
        return float(value[0]), float(value[1])
    return None


def sample_options(args) -> SampleOptions:
    _recorded_capture(args)
    chosen = quality_presets.resolve(args.quality, {name: getattr(args, name) for name in quality_presets.DEFAULTS})
    for name, value in chosen.items():  # resolved once, so a dataset forwards the very same settings
        setattr(args, name, value)
    args.views = _views(args.views)

    photogrammetry = PhotogrammetryOptions(pose_source=args.pose_source,
                                           sfm=SfmOptions(matcher=args.matcher, mapper=args.mapper),
                                           min_registered=args.min_registered, dense_backend=args.dense_backend,
                                           icp=args.icp)
    return SampleOptions(mode=args.mode, views=args.views, resolution=_resolution(args.resolution),
                         preset=args.preset, samples=args.samples, sampler=args.sampler, distance_m=_distance(args.distance),
                         walk_step_mm=args.walk_step_mm,
                         images=args.images, image_format=args.image_format,
                         gsd_mm=getattr(args, "gsd_mm", None), apriltag_mm=args.apriltag_mm,
                         photogrammetry=photogrammetry).check()


def parse_params(items: list[str]) -> dict:
    params = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise UserError(f"{item!r} is not NAME=VALUE", field="--param")
        try:
            params[name] = json.loads(raw)
        except json.JSONDecodeError:
            params[name] = raw
    return params


def make_spec_from_args(args) -> dict:
    document = _design_from_args(args)
    if getattr(args, "defects", None):
        document = defects.apply(document, defects.parse_requests(args.defects))
    return document


def _design_from_args(args) -> dict:
    if args.spec is not None:
        if args.param:
            raise UserError("layout parameters apply to --layout, not to --spec", field="--param")
        if args.steel:
            raise UserError(f"{args.steel!r} applies to --layout; a spec's bars carry their own appearance",
                            field="--steel")
        document = spec_mod.load(args.spec)
        geometry = document.setdefault("geometry", {}) if isinstance(document.get("geometry", {}), dict) else None
        if geometry is not None and args.level_of_detail:
            geometry["level_of_detail"] = args.level_of_detail
        if geometry is not None and args.gsd_mm is not None:
            geometry["target_gsd_mm"] = args.gsd_mm
        return spec_mod.check(document)
    return layouts.make_spec(args.layout or "slab", args.seed, parse_params(args.param),
                             level_of_detail=args.level_of_detail or "auto", target_gsd_mm=args.gsd_mm,
                             hdri_files=hdri_files(args.hdri_dir), ground_type=args.ground,
                             lighting_type=args.lighting, steel_finish=args.steel or DEFAULT_FINISH)


def forwarded_sample_arguments(args) -> list[str]:
    """The ``sample`` arguments of a dataset or sweep, for its worker processes."""
    forwarded = ["--layout", args.layout, "--mode", args.mode, "--views", str(args.views), "--resolution",
                 args.resolution, "--preset", args.preset, "--sampler", args.sampler,
                 "--walk-step-mm", f"{args.walk_step_mm}", "--image-format",
                 args.image_format, "--pose-source", args.pose_source, "--matcher", args.matcher, "--mapper",
                 args.mapper, "--min-registered", str(args.min_registered), "--dense-backend", args.dense_backend]
    forwarded += [arg for p in args.param for arg in ("--param", p)]
    for flag, value in (("--distance", args.distance), ("--level-of-detail", args.level_of_detail),
                        ("--ground", args.ground), ("--lighting", args.lighting), ("--steel", args.steel),
                        ("--samples", None if args.samples is None else str(args.samples)),
                        ("--apriltag-mm", None if args.apriltag_mm is None else str(args.apriltag_mm)),
                        ("--hdri-dir", str(args.hdri_dir.resolve()) if args.hdri_dir else None)):
        if value is not None:
            forwarded += [flag, value]
    if args.images is not None:
        forwarded.append("--images" if args.images else "--no-images")
    if args.icp:
        forwarded.append("--icp")
    return forwarded
