"""Named Cycles settings.  Their cost on 2 cores is in BENCHMARKS.md."""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..common.errors import UserError


@dataclass(frozen=True)
class RenderPreset:
    samples: int
    denoise: bool
    max_bounces: int
    denoise_quality: str = "HIGH"  # OpenImageDenoise: HIGH, BALANCED or FAST (FAST also prefilters fast)


PRESETS = {
    # draft denoises at OpenImageDenoise's FAST quality: the default quality costs more than the path
    # tracing at low sample counts (shared/reference/blender.md), FAST costs little, and Monte-Carlo
    # noise is what breaks SfM at low resolution.  Measured on 12 walk views at 320x240 (2 cores):
    # 8 samples without the denoiser 17 s, 350 sparse points, cameras 5.6 mm RMS from the truth;
    # with FAST 25 s, 3114 points, 0.14 mm; 16 samples with FAST 41 s, 3383 points, 0.14 mm.
    # The render's time runs with the samples.  From 640x480 up, 4 denoised samples keep the cameras and
    # the AprilTag's scale as well as 8, and a little less of the bars, for a third less time
    # (BENCHMARKS.md, front-seeds).  Smaller images keep 8 (SMALL_DRAFT_SAMPLES).
    "draft": RenderPreset(4, True, 2, "FAST"),
    "standard": RenderPreset(16, True, 4),
    "final": RenderPreset(64, True, 8),
}


AUTO = "auto"
NAMES = (AUTO, *PRESETS)


def check(name: str) -> str:
    if name not in NAMES:
        raise UserError(f"{name!r} is not a render preset; allowed: {', '.join(NAMES)}", field="--preset")
    return name


def resolve(name: str, ribs_modelled: bool) -> str:
    """``auto`` follows the level of detail: draft for nominal cylinders; standard once ribs are
    geometry, since their shading is detail at the pixel scale that the draft denoiser smooths away."""
    check(name)
    if name != AUTO:
        return name
    return "standard" if ribs_modelled else "draft"


MAX_SAMPLES = 4096


def check_samples(samples: int | None) -> int | None:
    if samples is not None and not 1 <= samples <= MAX_SAMPLES:
        raise UserError(f"{samples} is not allowed; allowed: 1 to {MAX_SAMPLES} samples a pixel, or leave it out "
                        "for the preset's", field="--samples")
    return samples


# Below this many pixels a tag's edge or a bar spans few of them, and the draft's noise shows: at 4
# samples the tests' small scenes (320x240 and less) gave an AprilTag scale 0.29 % off (0.13 % at 8)
# and cameras turned 0.33 degrees (under 0.3 at 8).
SMALL_IMAGE_PIXELS = 640 * 480
SMALL_DRAFT_SAMPLES = 8


def of_capture(capture: dict) -> RenderPreset:
    """The capture's preset at its smallest image, with its own sample count where it gives one
    (``capture.samples``)."""
    sizes = capture.get("resolution") or []
    sizes = [sizes] if sizes and not isinstance(sizes[0], (list, tuple)) else sizes
    chosen = preset(capture["preset"], min((w * h for w, h in sizes), default=None))
    samples = check_samples(capture.get("samples"))
    return chosen if samples is None else replace(chosen, samples=samples)


def preset(name: str, pixels: int | None = None) -> RenderPreset:
    """The named preset for images of ``pixels`` (width x height; None: any size)."""
    if name not in PRESETS:
        raise UserError(f"{name!r} is not a render preset; allowed: {', '.join(PRESETS)}", field="--preset")
    if name == "draft" and pixels is not None and pixels < SMALL_IMAGE_PIXELS:
        return replace(PRESETS[name], samples=SMALL_DRAFT_SAMPLES)
    return PRESETS[name]
