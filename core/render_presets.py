"""Named Cycles settings.  Their cost on 2 cores is in BENCHMARKS.md."""

from __future__ import annotations

from dataclasses import dataclass

from .errors import UserError


@dataclass(frozen=True)
class RenderPreset:
    samples: int
    denoise: bool
    max_bounces: int


PRESETS = {
    # draft skips the denoiser, which costs more than the path tracing at low sample counts
    # (shared/reference/blender.md); 8 samples kept SfM's camera error at 0.5 mm there.
    "draft": RenderPreset(8, False, 2),
    "standard": RenderPreset(16, True, 4),
    "final": RenderPreset(64, True, 8),
}


def preset(name: str) -> RenderPreset:
    if name not in PRESETS:
        raise UserError(f"{name!r} is not a render preset; allowed: {', '.join(PRESETS)}", field="--preset")
    return PRESETS[name]
