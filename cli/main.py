"""Command line: ``python -m rebar_synth <command>`` (or through Blender, see scripts/blender_entry.py).

User mistakes print one line ``error: <field>: <what is wrong; what is allowed>``
and exit 2; Ctrl-C cancels cleanly with exit 130 and leaves no partial output.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from ..model import layouts
from ..model.appearance import hdri_files
from ..common.errors import UserError
from ..model.spec import GROUND_TYPES, LIGHTING_TYPES, LOD_LEVELS

EXIT_USER_ERROR = 2
EXIT_CANCELLED = 130
EXIT_RECONSTRUCTION_FAILED = 3  # the sample folder holds the capture and the reason, no points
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
    data.add_argument("--out", type=Path, required=True, help="dataset folder")
    data.add_argument("--workers", type=int, default=1, help="parallel sample processes, each its own Blender")
    data.add_argument("--split", type=float, default=0.8, help="share of samples in the train split (default 0.8)")
    data.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    data.add_argument("--level-of-detail", choices=LOD_LEVELS)
    data.add_argument("--hdri-dir", type=Path)
    data.add_argument("--ground", choices=GROUND_TYPES)
    data.add_argument("--lighting", choices=LIGHTING_TYPES)
    data.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)
    _capture_arguments(data)

    sweep = commands.add_parser("sweep", help="where sfm-mvs fails: one factor at a time, several seeds, CSV + chart",
                                description="Runs sample --mode sfm-mvs for every value of one factor and "
                                            "several seeds (finished runs are reused), then writes "
                                            "DIR/sweep_<factor>.csv and DIR/sweep_<factor>.png.")
    from ..pipeline.sweep import FACTORS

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
    sweep.add_argument("--level-of-detail", choices=LOD_LEVELS)
    sweep.add_argument("--hdri-dir", type=Path)
    _capture_arguments(sweep)
    sweep.set_defaults(mode="sfm-mvs")  # where photogrammetry fails; the other modes can be swept too

    ev = commands.add_parser("evaluate", help="instance AP of a per-point prediction against a sample's labels",
                             description="AP over IoU 0.50:0.05:0.95 (ap_coco) and 0.50:0.05:0.90 (ap_scannet, "
                                         "ScanNet's code), AP50, AP25, precision and recall at IoU 0.5, per class "
                                         "and overall.  Prediction formats: core/instance_metrics.py.")
    ev.add_argument("--sample", type=Path, required=True, help="sample folder (its points.ply holds the labels)")
    ev.add_argument("--pred", type=Path, required=True, help="per-point instance ids (.npy/.txt/.npz) or OneFormer3D .npz")
    ev.add_argument("--out", type=Path, help="write the full metrics here as JSON")
    ev.add_argument("--min-region-size", type=int, default=100, help="ignore smaller true instances (ScanNet: 100)")

    seg = commands.add_parser("segment", help="baseline instance segmentation of a sample's points (CPU, no training)")
    seg.add_argument("--sample", type=Path, required=True, help="sample folder with points.ply, or a .ply file")
    seg.add_argument("--out", type=Path, required=True, help="prediction .npz (instance, line, score_ids, score_values)")

    ins = commands.add_parser("inspect", help="scan against design: diameters, spacings, issues, report picture",
                              description="Writes DIR/report.json and DIR/plan.png.  Defaults: bar spacing +- "
                                          "max(10 %%, 15 mm), tie spacing +- 1/12 of the member.")
    ins.add_argument("--design", type=Path, required=True, help="design spec (.json) or IFC (.ifc)")
    ins.add_argument("--scan", type=Path, required=True, help="sample folder with points.ply, or a .ply file")
    ins.add_argument("--out", type=Path, required=True, help="report folder")
    ins.add_argument("--spacing-tolerance-mm", type=float, default=15.0)
    ins.add_argument("--spacing-tolerance-ratio", type=float, default=0.10)
    ins.add_argument("--tie-tolerance-share", type=float, default=1 / 12, help="of the member's least dimension")
    ins.add_argument("--diameters", default="auto",
                     help="candidate sizes: auto (the design's series), cns, astm, or designations D10,D13,...")
    ins.add_argument("--register", default="auto", choices=("auto", "always", "never"),
                     help="register the scan to the design first (auto: when few points lie on design bars)")
    ins.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)

    tr = commands.add_parser("track", help="issues across checkpoints: persisting, resolved, new")
    tr.add_argument("--reports", type=Path, nargs="+", required=True, help="report.json files (or folders), in time order")
    tr.add_argument("--out", type=Path, required=True, help="tracking .json")

    ifc = commands.add_parser("export-ifc", help="write a spec as IFC4 (IfcReinforcingBar, swept-disk bodies)")
    ifc.add_argument("--spec", type=Path, required=True)
    ifc.add_argument("--out", type=Path, required=True, help=".ifc file")

    val = commands.add_parser("validate", help="check a spec file (exit 0 valid, 2 otherwise)")
    val.add_argument("file", type=Path)
    val.add_argument("--all", action="store_true", help="list every problem, one per line")

    bench = commands.add_parser("bench", help="measure build time, memory and vertices; write BENCHMARKS.md")
    bench.add_argument("--out", type=Path, help="the report (default BENCHMARKS.md); with --suite tradeoffs, "
                                                 "the folder of its runs, CSVs, charts and tradeoffs.md "
                                                 "(default benchmarks/tradeoffs)")
    bench.add_argument("--benchmarks", type=Path, default=EXTENSION_DIR / "BENCHMARKS.md",
                       help="with --suite tradeoffs: the report that embeds its charts (default BENCHMARKS.md)")
    bench.add_argument("--repeats", type=int, default=3)
    bench.add_argument("--suite", choices=("all", "build", "sample", "sfm", "sweep", "inspect", "tradeoffs"),
                       default="all",
                       help="build: scene build per level of detail; sample: sample stages per mode and preset; "
                            "sfm: the photogrammetric sample on the slab default; sweep: where sfm-mvs fails; "
                            "inspect: segmentation, diameters and spacings against the truth; tradeoffs: speed "
                            "against accuracy over modes, presets, views and levels of detail (not in all)")
    size = bench.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_const", const="quick", dest="size",
                      help="tradeoffs on the small scene, under 15 minutes on 2 cores")
    size.add_argument("--size", choices=("tiny", "quick", "full"), help="tradeoffs grid (default full)")
    return parser


def _scene_arguments(parser) -> None:
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--layout", choices=layouts.LAYOUTS, help="layout rule (default: slab)")
    source.add_argument("--spec", type=Path, help="build from this spec.json instead of a layout rule")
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
    parser.add_argument("--defects", help="as-built defects: 'random' (one of each kind), a JSON list or a .json "
                                          "file, e.g. '[{\"type\": \"shift\", \"bar\": 3, \"by_m\": 0.04}]'; "
                                          "kinds: shift, diameter, missing, tie")


def _capture_arguments(parser) -> None:
    from ..capture.cameras import SAMPLERS
    from ..capture.render_presets import NAMES
    from ..pipeline.sample import MODES

    from ..pipeline.quality_presets import QUALITIES

    parser.add_argument("--quality", choices=tuple(QUALITIES),
                        help="fast (depth, 24 views, no beauty images), balanced (depth, 48 views, images) or "
                             "faithful (sfm-mvs, 48 views); the options below override it")
    parser.add_argument("--mode", choices=MODES, help="reconstruction mode (default: sfm-mvs)")
    parser.add_argument("--views", type=int, help="camera views (default 48, the paper's 48-79)")
    parser.add_argument("--resolution", help="WxH in pixels (default 640x480)")
    parser.add_argument("--preset", choices=NAMES,
                        help="render preset (default auto: draft, or standard where ribs are modelled)")
    parser.add_argument("--sampler", default="orbit", choices=SAMPLERS, help="camera sampler (default: orbit)")
    parser.add_argument("--distance", help="camera distance in m, NEAR-FAR or one value "
                                           "(default: 0.6-0.8, columns 0.3-0.5)")
    parser.add_argument("--images", action=argparse.BooleanOptionalAction, default=None,
                        help="render beauty images (default: yes, except in mesh mode)")
    parser.add_argument("--image-format", default="png", choices=("png", "jpeg"))
    from ..recon.sfm import MAPPERS, MATCHERS
    from ..recon.photogrammetry import POSE_SOURCES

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


def _resolution(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    if not sep or not width.isdigit() or not height.isdigit():
        raise UserError(f"{text!r} is not WxH; allowed: e.g. 640x480", field="--resolution")
    return int(width), int(height)


def _distance(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        parts = [float(p) for p in text.split("-")] if "-" in text.strip("-") else [float(text)] * 2
    except ValueError:
        parts = []
    if len(parts) != 2:
        raise UserError(f"{text!r} is not a distance; allowed: meters as NEAR-FAR or one value", field="--distance")
    return parts[0], parts[1]


def sample_options(args):
    from ..pipeline.sample import SampleOptions

    from ..pipeline import quality_presets as capture_quality
    from ..recon.sfm import SfmOptions
    from ..recon.photogrammetry import PhotogrammetryOptions

    chosen = capture_quality.resolve(args.quality, {name: getattr(args, name) for name in capture_quality.DEFAULTS})
    for name, value in chosen.items():  # resolved once, so a dataset forwards the very same settings
        setattr(args, name, value)

    photogrammetry = PhotogrammetryOptions(pose_source=args.pose_source,
                                           sfm=SfmOptions(matcher=args.matcher, mapper=args.mapper),
                                           min_registered=args.min_registered, dense_backend=args.dense_backend,
                                           icp=args.icp)
    return SampleOptions(mode=args.mode, views=args.views, resolution=_resolution(args.resolution),
                         preset=args.preset, sampler=args.sampler, distance_m=_distance(args.distance),
                         images=args.images, image_format=args.image_format,
                         gsd_mm=getattr(args, "gsd_mm", None), apriltag_mm=args.apriltag_mm,
                         photogrammetry=photogrammetry).check()


def _parse_params(items: list[str]) -> dict:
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
        from ..model import defects

        document = defects.apply(document, defects.parse_requests(args.defects))
    return document


def _design_from_args(args) -> dict:
    from ..model import spec as spec_mod

    if args.spec is not None:
        if args.param:
            raise UserError("layout parameters apply to --layout, not to --spec", field="--param")
        document = spec_mod.load(args.spec)
        geometry = document.setdefault("geometry", {}) if isinstance(document.get("geometry", {}), dict) else None
        if geometry is not None and args.level_of_detail:
            geometry["level_of_detail"] = args.level_of_detail
        if geometry is not None and args.gsd_mm is not None:
            geometry["target_gsd_mm"] = args.gsd_mm
        return spec_mod.check(document)
    return layouts.make_spec(args.layout or "slab", args.seed, _parse_params(args.param),
                             level_of_detail=args.level_of_detail or "auto", target_gsd_mm=args.gsd_mm,
                             hdri_files=hdri_files(args.hdri_dir), ground_type=args.ground,
                             lighting_type=args.lighting)


def cmd_generate(args) -> int:
    from ..formats import staged as output
    from ..model.spec import dumps

    if args.seed < 0 or args.seed >= 2**32:
        raise UserError(f"{args.seed} is out of range; allowed: 0 to {2**32 - 1}", field="--seed")
    document = make_spec_from_args(args)
    with output.staged_folder(args.out) as staging:
        (staging / "spec.json").write_text(dumps(document), encoding="utf-8")
        if not args.no_blend:
            from ..scene import interrupts

            with interrupts.deferred():  # importing bpy registers add-ons, which swallow Ctrl-C
                from ..scene import files

            files.build_and_save(document, staging / "scene.blend", EXTENSION_DIR / "assets")
    print(f"wrote {args.out / 'spec.json'}" + ("" if args.no_blend else f" and {args.out / 'scene.blend'}")
          + f" ({len(document['bars'])} bars, layout {document['layout']['rule']}, seed {document['seed']})")
    return 0


def cmd_sample(args) -> int:
    from tqdm import tqdm

    from ..pipeline.sample import run_sample

    options = sample_options(args)
    document = make_spec_from_args(args)
    with tqdm(desc="sample", bar_format="{desc}: {elapsed} {postfix}", leave=False, disable=None) as bar:
        metrics = run_sample(document, options, args.out, progress=lambda what: bar.set_postfix_str(what))
    if metrics["status"] == "failed":
        print(f"failed: {metrics['reason']} (wrote {args.out} without points; see its metrics.json)",
              file=sys.stderr)
        return EXIT_RECONSTRUCTION_FAILED
    labels = metrics["labels"]
    print(f"wrote {args.out}: {metrics['points']:,} points ({labels['rebar_points']:,} on {labels['instances']} bars), "
          f"{options.views} views, mode {options.mode}, {metrics['total_seconds']:.1f} s")
    return 0


def cmd_dataset(args) -> int:
    from ..pipeline.dataset import run_dataset

    sample_options(args)  # fail on a bad option before any worker starts
    hdri_files(args.hdri_dir)
    for name, value in _parse_params(args.param).items():
        layouts.resolve_params(args.layout, args.seed, {name: value})
    document = run_dataset(args.out, args.count, args.seed, _forwarded_sample_arguments(args), workers=args.workers, split=args.split,
                           progress_file=args.progress_file)
    ok = sum(s["status"] == "ok" for s in document["samples"])
    print(f"wrote {args.out}: {ok} of {args.count} samples ({len(document['splits']['train'])} train, "
          f"{len(document['splits']['val'])} val)" + (f", {args.count - ok} failed" if ok < args.count else ""))
    return 0 if ok == args.count else 1


def _forwarded_sample_arguments(args) -> list[str]:
    """The ``sample`` arguments of a dataset or sweep, for its worker processes."""
    forwarded = ["--layout", args.layout, "--mode", args.mode, "--views", str(args.views), "--resolution",
                 args.resolution, "--preset", args.preset, "--sampler", args.sampler, "--image-format",
                 args.image_format, "--pose-source", args.pose_source, "--matcher", args.matcher, "--mapper",
                 args.mapper, "--min-registered", str(args.min_registered), "--dense-backend", args.dense_backend]
    forwarded += [arg for p in args.param for arg in ("--param", p)]
    for flag, value in (("--distance", args.distance), ("--level-of-detail", args.level_of_detail),
                        ("--ground", args.ground), ("--lighting", args.lighting),
                        ("--apriltag-mm", None if args.apriltag_mm is None else str(args.apriltag_mm)),
                        ("--hdri-dir", str(args.hdri_dir.resolve()) if args.hdri_dir else None)):
        if value is not None:
            forwarded += [flag, value]
    if args.images is not None:
        forwarded.append("--images" if args.images else "--no-images")
    if args.icp:
        forwarded.append("--icp")
    return forwarded


def cmd_sweep(args) -> int:
    from ..pipeline.sweep import FACTORS, run_sweep, summary

    sample_options(args)
    hdri_files(args.hdri_dir)
    values = [v.strip() for v in (args.values or FACTORS[args.factor][1]).split(",") if v.strip()]
    if not values:
        raise UserError(f"{args.values!r} holds no values; allowed: comma-separated values", field="--values")
    rows = run_sweep(args.out, args.factor, values, args.seeds, args.seed, _forwarded_sample_arguments(args))
    for line in summary(values, rows):
        accuracy = "-" if line["accuracy_median_mm"] is None else f"{line['accuracy_median_mm']:.2f} mm"
        print(f"{args.factor} {line['value']}: {line['success_rate']:.0%} of {line['runs']} ok, median accuracy "
              f"{accuracy}" + (f"; failures: {'; '.join(line['reasons'])}" if line["reasons"] else ""))
    print(f"wrote {args.out / f'sweep_{args.factor}.csv'} and {args.out / f'sweep_{args.factor}.png'}")
    return 0


def _points_of(path: Path, field: str):
    """A sample folder's points.ply or a .ply file: the structured point array."""
    from ..formats import ply

    file = path / "points.ply" if path.is_dir() else path
    if not file.is_file():
        where = f"'{path}' holds no points.ply" if path.is_dir() else f"no such file '{path}'"
        raise UserError(f"{where}; allowed: a sample folder with points.ply (a failed sample has none) or a .ply file",
                        field=field)
    return ply.read(file)


def _xyz(data):
    import numpy as np

    return np.column_stack([data["x"], data["y"], data["z"]]).astype(float)


def cmd_evaluate(args) -> int:
    from ..inspection import instance_metrics

    data = _points_of(args.sample, "--sample")
    prediction = instance_metrics.load_prediction(args.pred, len(data))
    result = instance_metrics.evaluate(data["instance"], data["semantic"], prediction,
                                       instance_metrics.PRODUCT_CLASSES, min_region_size=args.min_region_size)
    if args.out:
        _write_json(args.out, result)
    overall = result["all"]
    print("all bars: " + ", ".join(f"{k} {'-' if overall[k] is None else f'{overall[k]:.1f}'}"
                                   for k in ("ap_coco", "ap_scannet", "ap50", "ap25", "precision50", "recall50"))
          + (f" (wrote {args.out})" if args.out else ""))
    return 0


def cmd_segment(args) -> int:
    import numpy as np

    from ..inspection import segment

    if args.out.suffix != ".npz":
        raise UserError(f"'{args.out}' must end in .npz", field="--out")
    data = _points_of(args.sample, "--sample")
    result = segment.segment(_xyz(data))
    ids = np.array(sorted(result.scores), dtype=np.int64)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.stem}.tmp.npz")
    np.savez_compressed(tmp, instance=result.instance.astype(np.int64), line=result.line.astype(np.int64),
                        score_ids=ids, score_values=np.array([result.scores[i] for i in ids]))
    tmp.replace(args.out)
    print(f"wrote {args.out}: {len(ids)} bar instances from {len(result.lines)} line instances, "
          f"{int((result.instance > 0).sum()):,} of {len(data):,} points ({sum(result.seconds.values()):.1f} s)")
    return 0


def load_design(path: Path) -> dict:
    from ..formats import ifc
    from ..model import spec as spec_mod

    if path.suffix.lower() == ".ifc":
        return spec_mod.check(ifc.read_design(path))
    return spec_mod.check(spec_mod.load(path))


def cmd_inspect(args) -> int:
    import numpy as np
    from tqdm import tqdm

    from ..inspection import design_check as inspection, report_plot
    from ..formats import staged as output

    design = load_design(args.design)
    points = _xyz(_points_of(args.scan, "--scan"))
    tolerances = inspection.Tolerances(spacing_mm=args.spacing_tolerance_mm, spacing_ratio=args.spacing_tolerance_ratio,
                                       tie_share_of_member=args.tie_tolerance_share).check()
    candidates = args.diameters if args.diameters in ("auto", "cns", "astm") else args.diameters.split(",")
    with tqdm(total=100, desc="inspect", leave=False, disable=None) as bar:
        def progress(what, share):
            bar.set_postfix_str(what)
            bar.update(int(share * 100) - bar.n)
            if args.progress_file:
                args.progress_file.write_text(json.dumps({"stage": what, "share": share}), encoding="utf-8")

        result = inspection.inspect(design, points, tolerances, candidates, args.register, progress)
    report = {"design": str(args.design), "scan": str(args.scan)} | result.report
    with output.staged_folder(args.out) as staging:
        _write_json(staging / "report.json", report)
        np.save(staging / "point_status.npy", result.point_status)
        report_plot.plan_view(design, report, staging / "plan.png")
    issues = report["issues"]
    print(f"wrote {args.out}: {len(issues)} issue{'s' if len(issues) != 1 else ''}"
          + "".join(f"\n  {issue['message']}" for issue in issues))
    return 0


def cmd_track(args) -> int:
    from ..inspection import design_check as inspection

    reports, names = [], []
    for path in args.reports:
        file = path / "report.json" if path.is_dir() else path
        if not file.is_file():
            raise UserError(f"no such report '{file}'; allowed: report.json files written by inspect", field="--reports")
        try:
            report = json.loads(file.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise UserError(f"'{file}' is not valid JSON ({exc})", field="--reports") from None
        if not isinstance(report, dict) or "issues" not in report:
            raise UserError(f"'{file}' is not an inspection report (no issues list)", field="--reports")
        reports.append(report)
        names.append(file.parent.name if file.name == "report.json" else file.stem)
    if len(reports) < 2:
        raise UserError("tracking needs at least two checkpoints' reports", field="--reports")
    result = inspection.track(reports, names)
    _write_json(args.out, result)
    for step in result["steps"]:
        print(f"{step['from']} -> {step['to']}: {len(step['persisting'])} persisting, {len(step['resolved'])} resolved"
              f" ({', '.join(step['resolved']) or '-'}), {len(step['new'])} new ({', '.join(step['new']) or '-'})")
    print(f"wrote {args.out}")
    return 0


def cmd_export_ifc(args) -> int:
    from ..formats import ifc
    from ..model import spec as spec_mod

    document = spec_mod.check(spec_mod.load(args.spec))
    ifc.export_spec(document, args.out)
    print(f"wrote {args.out} ({len(document['bars'])} IfcReinforcingBar)")
    return 0


def _write_json(path: Path, document) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def cmd_validate(args) -> int:
    from ..model import spec as spec_mod

    document = spec_mod.load(args.file)
    if not args.all:
        full = spec_mod.check(document)
        print(f"{args.file}: valid ({len(full['bars'])} bars)")
        return 0
    found = spec_mod.problems(spec_mod.normalize(document))
    for line in found:
        print(f"error: {line}", file=sys.stderr)
    if not found:
        print(f"{args.file}: valid")
    return EXIT_USER_ERROR if found else 0


def cmd_bench(args) -> int:
    from ..bench import suites as bench

    suites = bench.ALL if args.suite == "all" else (args.suite,)
    if args.size and args.suite != "tradeoffs":
        raise UserError("--quick and --size apply to --suite tradeoffs", field="--size")
    command = " ".join(["python -m rebar_synth"] + sys.argv[1:])
    if args.suite == "tradeoffs":
        folder = args.out or EXTENSION_DIR / "benchmarks" / "tradeoffs"
        bench.run(args.benchmarks, command=command, suites=suites, tradeoffs_dir=folder,
                  tradeoffs_size=args.size or "full")
        print(f"wrote {folder / 'tradeoffs.md'} and its section of {args.benchmarks}")
        return 0
    out = args.out or EXTENSION_DIR / "BENCHMARKS.md"
    bench.run(out, repeats=args.repeats, command=command, suites=suites)
    print(f"wrote {out}")
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        signal.signal(signal.SIGTERM, _interrupt)  # a terminated worker cleans up like Ctrl-C
        commands = {"generate": cmd_generate, "sample": cmd_sample, "dataset": cmd_dataset, "validate": cmd_validate,
                    "sweep": cmd_sweep, "bench": cmd_bench, "evaluate": cmd_evaluate, "segment": cmd_segment,
                    "inspect": cmd_inspect, "track": cmd_track, "export-ifc": cmd_export_ifc}
        return commands[args.command](args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("cancelled: nothing was written", file=sys.stderr)
        return EXIT_CANCELLED
