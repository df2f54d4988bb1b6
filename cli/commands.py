"""What each command does, once its arguments are parsed: one ``cmd_<name>(args) -> exit code`` each.

Some commands import their domain module inside the function, as it costs start-up time every other
command would pay: segmentation brings scikit-learn (about a second), IFC ifcopenshell (0.3 s), the
benchmarks their suites, and the scene bpy (seconds, and Blender's add-ons).  Scan and mesh files
import trimesh and laspy inside formats/scans.py and formats/mesh_export.py, for the same reason.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .parser import (EXTENSION_DIR, executor_options, forwarded_sample_arguments, make_spec_from_args, parse_params,
                     sample_options)
from .parser import photo_scan_options
from ..common.errors import Unusable, UserError
from ..formats import mesh_export, ply, scans
from ..formats.staged import staged_file, staged_folder, write_text
from ..inspection import instance_metrics
from ..inspection.prediction_files import prediction_from_instances
from ..model import layouts, spec as spec_mod
from ..model.appearance import hdri_files
from ..pipeline.dataset import run_dataset
from ..pipeline.photo_scan import reconstruct_photos
from ..pipeline.sample import run_sample
from ..pipeline.sweep import FACTORS, run_sweep, summary

EXIT_USER_ERROR = 2
EXIT_UNUSABLE = 3  # a data outcome: a failed reconstruction (the sample folder holds the capture and the reason)


def cmd_generate(args) -> int:
    if args.seed < 0 or args.seed >= 2**32:
        raise UserError(f"{args.seed} is out of range; allowed: 0 to {2**32 - 1}", field="--seed")
    document = make_spec_from_args(args)
    with staged_folder(args.out) as staging:
        (staging / "spec.json").write_text(spec_mod.dumps(document), encoding="utf-8")
        if not args.no_blend:
            from ..scene import interrupts  # the scene is bpy: see the module docstring

            with interrupts.deferred():  # importing bpy registers add-ons, which swallow Ctrl-C
                from ..scene import files

            files.build_and_save(document, staging / "scene.blend", EXTENSION_DIR / "assets")
    print(f"wrote {args.out / 'spec.json'}" + ("" if args.no_blend else f" and {args.out / 'scene.blend'}")
          + f" ({len(document['bars'])} bars, layout {document['layout']['rule']}, seed {document['seed']})")
    return 0


def cmd_sample(args) -> int:
    options = sample_options(args)
    document = make_spec_from_args(args)
    with tqdm(desc="sample", bar_format="{desc}: {elapsed} {postfix}", leave=False, disable=None) as bar:
        metrics = run_sample(document, options, args.out, progress=lambda what: bar.set_postfix_str(what))
    if metrics["status"] == "failed":
        print(f"failed: {metrics['reason']} (wrote {args.out} without points; see its metrics.json)",
              file=sys.stderr)
        return EXIT_UNUSABLE
    labels = metrics["labels"]
    print(f"wrote {args.out}: {metrics['points']:,} points ({labels['rebar_points']:,} on {labels['instances']} bars), "
          f"{metrics['capture']['views']} views, mode {options.mode}, {metrics['total_seconds']:.1f} s{_bar_quality(metrics)}")
    coverage = metrics.get("capture_coverage")
    if coverage and coverage["covered_share"] < 1:
        print(f"note: {coverage['views']} views cover {coverage['covered_share']:.0%} of {coverage['what']}; "
              f"{coverage['hint']}", file=sys.stderr)
    return 0


def _bar_quality(metrics: dict) -> str:
    """How well the cloud holds the bars, where the sample measured it (every mode but mesh)."""
    quality = metrics.get("quality") or {}
    parts = []
    if quality.get("completeness_bars") is not None:
        parts.append(f"bars {quality['completeness_bars']:.1%} complete")
    if quality.get("fattened_share") is not None:
        parts.append(f"{quality['fattened_share']:.1%} fattened")
    if quality.get("rebar_median_mm") is not None:
        parts.append(f"rebar points {quality['rebar_median_mm']:.2f} mm from their bar")
    usable = metrics.get("usable") or {}
    if "ok" in usable:
        parts.append("usable" if usable["ok"] else "not usable: " + "; ".join(usable.get("failures", [])))
    return "; " + ", ".join(parts) if parts else ""


def cmd_dataset(args) -> int:
    sample_options(args)  # fail on a bad option before any worker starts
    hdri_files(args.hdri_dir)
    for name, value in parse_params(args.param).items():
        layouts.resolve_params(args.layout, args.seed, {name: value})
    document = run_dataset(args.out, args.count, args.seed, forwarded_sample_arguments(args), split=args.split,
                           progress_file=args.progress_file, executor=executor_options(args))
    ok = sum(s["status"] == "ok" for s in document["samples"])
    print(f"wrote {args.out}: {ok} of {args.count} samples ({len(document['splits']['train'])} train, "
          f"{len(document['splits']['val'])} val)" + (f", {args.count - ok} failed" if ok < args.count else ""))
    return 0 if ok == args.count else 1


def cmd_sweep(args) -> int:
    sample_options(args)
    hdri_files(args.hdri_dir)
    values = [v.strip() for v in (args.values or FACTORS[args.factor][1]).split(",") if v.strip()]
    if not values:
        raise UserError(f"{args.values!r} holds no values; allowed: comma-separated values", field="--values")
    rows = run_sweep(args.out, args.factor, values, args.seeds, args.seed, forwarded_sample_arguments(args),
                     executor=executor_options(args))
    for line in summary(values, rows):
        accuracy = "-" if line["accuracy_median_mm"] is None else f"{line['accuracy_median_mm']:.2f} mm"
        print(f"{args.factor} {line['value']}: {line['success_rate']:.0%} of {line['runs']} ok, median accuracy "
              f"{accuracy}" + (f"; failures: {'; '.join(line['reasons'])}" if line["reasons"] else ""))
    print(f"wrote {args.out / f'sweep_{args.factor}.csv'} and {args.out / f'sweep_{args.factor}.png'}")
    return 0


def _read_scan(path: Path, args, field: str) -> scans.Scan:
    """A sample folder's points or any scan file, as metric Z-up points (--units, --up, --sample-mm)."""
    return scans.read_scan(scans.points_file(path, field), args.units, args.up, args.sample_mm, field)


CLOUD_PREDICTIONS = (".ply", ".las", ".laz")  # clouds that carry named per-point fields


def cmd_evaluate(args) -> int:
    data = ply.read(scans.points_file(args.sample, "--sample"), "--sample")
    missing = [name for name in ("instance", "semantic") if name not in (data.dtype.names or ())]
    if missing:
        raise UserError(f"'{args.sample}' has no {' or '.join(missing)} property; allowed: a labelled cloud, "
                        "as a sample's points.ply", field="--sample")
    prediction, carried = _prediction(args, data)
    result = instance_metrics.evaluate(data["instance"], data["semantic"], prediction,
                                       instance_metrics.PRODUCT_CLASSES, min_region_size=args.min_region_size)
    if args.out:
        _write_json(args.out, result)
    overall = result["all"]
    print("all bars: " + ", ".join(f"{k} {'-' if overall[k] is None else f'{overall[k]:.1f}'}"
                                   for k in ("ap_coco", "ap_scannet", "ap50", "ap25", "precision50", "recall50"))
          + carried + (f" (wrote {args.out})" if args.out else ""))
    return 0


def _prediction(args, data: np.ndarray) -> tuple[instance_metrics.Prediction, str]:
    """The prediction over the sample's points, and a note on how it got there when made on another cloud."""
    is_cloud = args.pred.suffix.lower() in CLOUD_PREDICTIONS
    if args.scan is None and not is_cloud:
        return instance_metrics.load_prediction(args.pred, len(data), args.label_offset), ""
    if args.scan is not None and is_cloud:
        raise UserError(f"'{args.pred}' is a labelled cloud, its own scan; allowed: --scan only with a .npy, .txt "
                        "or .npz prediction", field="--scan")
    if not (np.isfinite(args.match_mm) and args.match_mm > 0):
        raise UserError(f"{args.match_mm!r} is not a distance; allowed: a distance > 0 mm", field="--match-mm")
    scan = _read_scan(args.scan, args, "--scan") if args.scan else _read_scan(args.pred, args, "--pred")
    on_scan = (_cloud_prediction(scan, args.pred) if is_cloud
               else instance_metrics.load_prediction(args.pred, len(scan.points), args.label_offset))
    nearest = scans.nearest_within(scan.points, ply.xyz_of(data), args.match_mm / 1000.0)
    missed = int((nearest < 0).sum())
    note = (f" (carried from {len(scan.points):,} scan points to the sample's {len(data):,}; {missed:,} had none "
            f"within {args.match_mm:g} mm)")
    return _carried_over(on_scan, nearest, len(scan.points)), note


def _cloud_prediction(scan: scans.Scan, path: Path) -> instance_metrics.Prediction:
    if "instance" not in scan.fields:
        raise UserError(f"'{path}' has no per-point 'instance' (it has {', '.join(scan.fields) or 'only x y z'}); "
                        "allowed: a PLY property or LAS extra dimension named instance", field="--pred")
    ids = scan.fields["instance"]
    if not np.issubdtype(ids.dtype, np.integer) and not np.array_equal(ids, np.round(ids)):
        raise UserError(f"'{path}' has instance values that are not whole numbers; allowed: integer ids",
                        field="--pred")
    return prediction_from_instances(ids.astype(np.int64), _optional(scan, "semantic", np.int64),
                                     _optional(scan, "score", float))


def _optional(scan: scans.Scan, name: str, dtype) -> np.ndarray | None:
    return scan.fields[name].astype(dtype) if name in scan.fields else None


def _carried_over(prediction, nearest: np.ndarray, scan_points: int) -> instance_metrics.Prediction:
    """Each sample point takes the instances of its nearest scan point (``nearest`` -1: none)."""
    found = nearest >= 0
    masks = []
    for mask in prediction.masks:
        on_scan = np.zeros(scan_points, dtype=bool)
        on_scan[mask] = True
        masks.append(np.flatnonzero(found & on_scan[np.maximum(nearest, 0)]))
    return instance_metrics.Prediction(masks, prediction.labels, prediction.scores)


def cmd_segment(args) -> int:
    from ..inspection import segment  # scikit-learn: see the module docstring

    if args.out.suffix != ".npz":
        raise UserError(f"'{args.out}' must end in .npz", field="--out")
    points = _read_scan(args.sample, args, "--sample").points
    result = segment.segment(points)
    ids = np.array(sorted(result.scores), dtype=np.int64)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with staged_file(args.out, suffix=".npz") as temporary:
        np.savez_compressed(temporary, instance=result.instance.astype(np.int64), line=result.line.astype(np.int64),
                            score_ids=ids, score_values=np.array([result.scores[i] for i in ids]))
    print(f"wrote {args.out}: {len(ids)} bar instances from {len(result.lines)} line instances, "
          f"{int((result.instance > 0).sum()):,} of {len(points):,} points ({sum(result.seconds.values()):.1f} s)")
    return 0


def load_design(path: Path) -> dict:
    if path.suffix.lower() == ".ifc":
        from ..formats import ifc_read  # ifcopenshell: see the module docstring

        return spec_mod.check(ifc_read.read_design(path))
    return spec_mod.check(spec_mod.load(path))


def cmd_inspect(args) -> int:
    design = load_design(args.design)
    report = _inspect_scan(design, args.design, _read_scan(args.scan, args, "--scan").points, args.scan, args.out,
                           args, args.progress_file)
    print(f"wrote {args.out}: {_report_lines(report)}")
    return 0


def _report_lines(report: dict) -> str:
    """A report's issue count, then each issue's message and each warning on its own line."""
    issues = report["issues"]
    return (f"{len(issues)} issue{'s' if len(issues) != 1 else ''}"
            + "".join(f"\n  {issue['message']}" for issue in issues)
            + "".join(f"\n  warning: {warning}" for warning in report.get("warnings", [])))


def _inspect_scan(design: dict, design_path: Path, points: np.ndarray, scan_path: Path, out: Path, args,
                  progress_file: Path | None = None) -> dict:
    """report.json, point_status.npy and plan.png of one scan against the design, in ``out``; the report."""
    from ..inspection import design_check, report_plot  # scikit-learn: see the module docstring

    tolerances = design_check.Tolerances(spacing_mm=args.spacing_tolerance_mm,
                                         spacing_ratio=args.spacing_tolerance_ratio,
                                         tie_share_of_member=args.tie_tolerance_share).check()
    candidates = args.diameters if args.diameters in ("auto", "cns", "astm") else args.diameters.split(",")
    with tqdm(total=100, desc="inspect", leave=False, disable=None) as bar:
        def progress(what, share):
            bar.set_postfix_str(what)
            bar.update(int(share * 100) - bar.n)
            if progress_file:
                write_text(progress_file, json.dumps({"stage": what, "share": share}))

        result = design_check.inspect(design, points, tolerances, candidates, args.register, progress,
                                      _photographs(scan_path, args))
    report = {"design": str(design_path), "scan": str(scan_path)} | result.report
    with staged_folder(out) as staging:
        _write_json(staging / "report.json", report)
        np.save(staging / "point_status.npy", result.point_status)
        report_plot.plan_view(design, report, staging / "plan.png")
    return report


def _photographs(scan: Path, args) -> list:
    """The scan's calibrated photographs (--silhouettes auto), where the scan is a folder that keeps them
    and its points were read in its own frame (no --units or --up that would move them off its cameras)."""
    from ..inspection import silhouette

    moved = getattr(args, "units", None) not in (None, "m") or getattr(args, "up", None) not in (None, "z")
    if args.silhouettes == "off" or moved or not Path(scan).is_dir():
        return []
    return silhouette.views_of_scan(scan)


def cmd_reconstruct(args) -> int:
    details = _reconstruct(args.images, args.out, photo_scan_options(args))
    scale = details["scale"]
    tags = "" if scale.get("spread_between_tags_pct") is None else \
        f", tags {scale['spread_between_tags_pct']:.2f} % apart"
    edges = "" if scale.get("edge_spread_pct") is None else f" (edges within {scale['edge_spread_pct']:.2f} %{tags})"
    print(f"wrote {args.out}: {details['points']:,} points from {details['sfm']['registered']} of "
          f"{len(details['images'])} images, scale from {scale['source']}{edges}, reprojection "
          f"{details['reprojection_error_px']:.2f} px, {sum(details['seconds'].values()):.0f} s"
          + "".join(f"\n  warning: {warning}" for warning in details.get("warnings", [])))
    return 0


def _reconstruct(images: Path, out: Path, options) -> dict:
    with tqdm(desc="reconstruct", bar_format="{desc}: {elapsed} {postfix}", leave=False, disable=None) as bar:
        return reconstruct_photos(images, out, options, progress=lambda what: bar.set_postfix_str(what))


def cmd_survey(args) -> int:
    """Each visit: reconstruct, inspect; then the tracking between the visits that gave a report."""
    from ..inspection import design_check  # scikit-learn: see the module docstring

    design = load_design(args.design)
    options = photo_scan_options(args)
    visits = sorted(args.visits, key=lambda path: path.name)
    if len({v.name for v in visits}) < len(visits):
        raise UserError("two visit folders share a name; allowed: one folder name per visit (its date)",
                        field="--visits")
    reports, names, failed = [], [], {}
    for visit in visits:
        folder = args.out / visit.name
        try:
            _reconstruct(visit, folder / "scan", options)
        except Unusable as error:
            failed[visit.name] = str(error)
            print(f"{visit.name}: unusable: {error} (see {folder / 'scan' / 'reconstruction.json'})", file=sys.stderr)
            continue
        points = scans.read_scan(folder / "scan" / "points.ply").points
        report = _inspect_scan(design, args.design, points, folder / "scan", folder / "report", args)
        reports.append(report)
        names.append(visit.name)
        print(f"{visit.name}: {_report_lines(report)}")
    summary = {"visits": [v.name for v in visits], "inspected": names, "failed": failed}
    if len(reports) >= 2:
        summary["tracking"] = design_check.track(reports, names)
        for step in summary["tracking"]["steps"]:
            print(f"{step['from']} -> {step['to']}: {len(step['persisting'])} persisting, "
                  f"{len(step['resolved'])} resolved, {len(step['not_checked'])} not checked, {len(step['new'])} new")
    _write_json(args.out / "survey.json", summary)
    print(f"wrote {args.out}: {len(names)} of {len(visits)} visits inspected")
    return EXIT_UNUSABLE if failed else 0


def _read_report(path: Path) -> tuple[dict, str]:
    """An inspection report and the checkpoint's name (its folder, or the file's stem)."""
    file = path / "report.json" if path.is_dir() else path
    if not file.is_file():
        raise UserError(f"no such report '{file}'; allowed: report.json files written by inspect", field="--reports")
    try:
        report = json.loads(file.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise UserError(f"'{file}' is not valid JSON ({exc})", field="--reports") from None
    if not isinstance(report, dict) or "issues" not in report:
        raise UserError(f"'{file}' is not an inspection report (no issues list)", field="--reports")
    return report, file.parent.name if file.name == "report.json" else file.stem


def cmd_track(args) -> int:
    from ..inspection import design_check  # scikit-learn: see the module docstring

    read = [_read_report(path) for path in args.reports]
    reports, names = [report for report, _ in read], [name for _, name in read]
    if len(reports) < 2:
        raise UserError("tracking needs at least two checkpoints' reports", field="--reports")
    result = design_check.track(reports, names)
    _write_json(args.out, result)
    for step in result["steps"]:
        print(f"{step['from']} -> {step['to']}: {len(step['persisting'])} persisting, {len(step['resolved'])} resolved"
              f" ({', '.join(step['resolved']) or '-'}), {len(step['not_checked'])} not checked"
              f" ({', '.join(step['not_checked']) or '-'}), {len(step['new'])} new ({', '.join(step['new']) or '-'})")
    print(f"wrote {args.out}")
    return 0


def cmd_export_ifc(args) -> int:
    from ..formats import ifc_write  # ifcopenshell: see the module docstring

    document = spec_mod.check(spec_mod.load(args.spec))
    ifc_write.export_spec(document, args.out)
    print(f"wrote {args.out} ({len(document['bars'])} IfcReinforcingBar)")
    return 0


def _design_of(path: Path) -> dict:
    """A spec or design file, or a sample folder's spec.json (the bars as built)."""
    file = path / "spec.json" if path.is_dir() else path
    if not file.is_file():
        where = f"'{path}' holds no spec.json" if path.is_dir() else f"no such file '{path}'"
        raise UserError(f"{where}; allowed: a spec .json, a design .ifc or a sample folder", field="--spec")
    return load_design(file)


def cmd_export_mesh(args) -> int:
    counts = mesh_export.write_mesh(_design_of(args.spec), args.out)
    print(f"wrote {args.out} ({counts['bars']} bars, {counts['faces']:,} faces)")
    return 0


def _write_json(path: Path, document) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(document, indent=1) + "\n")


def cmd_validate(args) -> int:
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
    from ..bench import suites  # the benchmarks are a leaf: see the module docstring

    chosen = suites.ALL if args.suite == "all" else (args.suite,)
    if args.size and args.suite not in suites.SIZES_OF:
        raise UserError(f"--quick and --size apply to --suite {', '.join(suites.SIZES_OF)}", field="--size")
    if args.size and args.size not in suites.SIZES_OF[args.suite]:
        raise UserError(f"{args.size!r} is not a size of --suite {args.suite}; allowed: "
                        f"{', '.join(suites.SIZES_OF[args.suite])}", field="--size")
    if args.factor and args.suite != "sweep":
        raise UserError("--factor applies to --suite sweep", field="--factor")
    if args.measure_at_most is not None and (args.suite != "photos" or args.measure_at_most < 0):
        raise UserError(f"{args.measure_at_most} is not allowed with --suite {args.suite}; allowed: a count of 0 or "
                        f"more, with --suite photos", field="--measure-at-most")
    _check_kept_scene_folders(args)
    executor = executor_options(args)
    if executor.kind != "local" and args.suite != "tradeoffs":
        raise UserError("--executor dask applies to --suite tradeoffs (scaleout runs both executors itself)",
                        field="--executor")
    command = " ".join(["python -m rebar_synth"] + sys.argv[1:])
    if args.suite == "tradeoffs":
        folder = args.out or EXTENSION_DIR / "benchmarks" / "tradeoffs"
        suites.run(args.benchmarks, command=command, suites=chosen, tradeoffs_dir=folder,
                   tradeoffs_size=args.size or "full", executor=executor)
        print(f"wrote {folder / 'tradeoffs.md'} and its section of {args.benchmarks}")
        return 0
    if args.suite in ("scaleout", "front", "photos", "photos-dense", "site", "inspect"):
        suites.run(args.benchmarks if args.out is None else args.out, command=command, suites=chosen,
                   scaleout_size=args.size or "full", photos_size=args.size or "full",
                   site_size=args.size or "full", front_size=args.size or "full", inspect_size=args.size or "full",
                   measure_at_most=args.measure_at_most, keep_scans=args.keep_scans, reinspect=args.reinspect)
        print(f"wrote the {args.suite} section of {args.out or args.benchmarks}")
        return 0
    out = args.out or EXTENSION_DIR / "BENCHMARKS.md"
    suites.run(out, repeats=args.repeats, command=command, suites=chosen, sweep_factors=_sweep_factors(args))
    print(f"wrote {out}")
    return 0


def _check_kept_scene_folders(args) -> None:
    if args.suite == "photos-dense" and args.reinspect is None:
        raise UserError("--suite photos-dense makes kept scans again; allowed: --reinspect DIR, a folder of scenes "
                        "kept by --suite photos --keep-scans", field="--reinspect")
    if args.reinspect is not None and (args.suite not in ("photos", "photos-dense") or not args.reinspect.is_dir()):
        raise UserError(f"{args.reinspect} is not allowed with --suite {args.suite}; allowed: a folder of scenes "
                        "kept by --keep-scans, with --suite photos or photos-dense", field="--reinspect")
    if args.keep_scans is None:
        return
    if args.suite != "photos":
        raise UserError("--keep-scans applies to --suite photos", field="--keep-scans")
    if args.keep_scans.exists() and (not args.keep_scans.is_dir() or any(args.keep_scans.iterdir())):
        raise UserError(f"{args.keep_scans} already holds something; allowed: a new or empty folder",
                        field="--keep-scans")


def _sweep_factors(args) -> tuple[str, ...]:
    from ..bench.photogrammetry import SWEEPS

    for factor in args.factor or ():
        if factor not in SWEEPS:
            raise UserError(f"{factor!r} is not a factor of the sweep suite; allowed: {', '.join(SWEEPS)}",
                            field="--factor")
    return tuple(args.factor or SWEEPS)


COMMANDS = {"generate": cmd_generate, "sample": cmd_sample, "dataset": cmd_dataset, "sweep": cmd_sweep,
            "reconstruct": cmd_reconstruct, "survey": cmd_survey, "evaluate": cmd_evaluate, "segment": cmd_segment, "inspect": cmd_inspect, "track": cmd_track,
            "export-ifc": cmd_export_ifc, "export-mesh": cmd_export_mesh, "validate": cmd_validate,
            "bench": cmd_bench}
