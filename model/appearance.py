"""Seeded steel appearance, lighting and ground choices, recorded in the spec.

The Blender side only reads these numbers; every random draw happens here so
the spec alone reproduces the scene.
"""

from __future__ import annotations

from pathlib import Path

from ..common.errors import UserError
from ..common.rng import stream

BUILTIN_HDRIS = ("overcast_sky.hdr", "low_sun.hdr")


def hdri_files(folder: Path | None, field: str = "--hdri-dir") -> list[str] | None:
    """The .hdr and .exr files of a user's HDRI folder, sorted, as absolute paths."""
    if folder is None:
        return None
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"'{folder}' is not a folder", field=field)
    files = sorted(str(p.resolve()) for p in folder.iterdir() if p.suffix.lower() in (".hdr", ".exr"))
    if not files:
        raise UserError(f"'{folder}' holds no .hdr or .exr file", field=field)
    return files


# The steel's finish: (metallic, roughness, rust) ranges each bar draws from.  Shiny steel mirrors the
# sky, and multi-view stereo places a convex mirror's reflections behind its surface, so the finish
# decides how much of a photogrammetric bar lies inside the steel (bench --suite sweep --factor steel).
STEEL_FINISHES = {
    "mixed": ((0.55, 1.0), (0.30, 0.75), (0.0, 0.6)),  # mill scale, some of it rusting: the default
    "rusty": ((0.0, 0.3), (0.75, 0.95), (0.5, 1.0)),  # weeks on site: oxide over most of the bar
    "bright": ((0.9, 1.0), (0.20, 0.35), (0.0, 0.1)),  # fresh from the mill, lightly oiled
}
DEFAULT_FINISH = "mixed"


def random_steel_defaults(seed: int, finish: str = DEFAULT_FINISH) -> dict:
    """Scene-wide steel look: the finish its bars draw from, rust colour and the scale of the stain textures."""
    rng = stream(seed, "appearance")
    return {
        "finish": finish,
        "rust_color": [float(rng.uniform(0.28, 0.42)), float(rng.uniform(0.10, 0.17)), float(rng.uniform(0.03, 0.07))],
        "texture_scale": float(rng.uniform(150.0, 400.0)),  # per meter: speckle at mm scale
    }


def random_bar_appearance(seed: int, bar_id: int, finish: str = DEFAULT_FINISH) -> dict:
    """Mill-scale grey to brown steel of the ``finish`` (STEEL_FINISHES), with seeded rust and stain amounts."""
    rng = stream(seed, "appearance", bar_id)
    metallic, roughness, rust = STEEL_FINISHES[finish]
    grey = float(rng.uniform(0.08, 0.30))
    warmth = float(rng.uniform(0.0, 0.06))
    return {
        "base_color": [grey + warmth, grey + 0.3 * warmth, grey - 0.2 * warmth],
        "metallic": float(rng.uniform(*metallic)),
        "roughness": float(rng.uniform(*roughness)),
        "rust": float(rng.uniform(*rust)),
        "stain": float(rng.uniform(0.0, 0.5)),
        "texture_offset": float(rng.uniform(0.0, 1000.0)),
    }


def random_lighting(seed: int, hdri_files: list[str] | None = None, kind: str | None = None) -> dict:
    """An HDRI (the user's, else a built-in one) most of the time, else sky and sun; ``kind`` forces one."""
    rng = stream(seed, "lighting")
    choices = list(hdri_files) if hdri_files else [f"builtin:{name}" for name in BUILTIN_HDRIS]
    use_sky = rng.uniform() < (0.0 if hdri_files else 0.3)
    if kind is not None:
        use_sky = kind == "sky"
    rotation = float(rng.uniform(0.0, 360.0))
    strength = float(rng.uniform(0.6, 1.6))
    if use_sky:
        return {"type": "sky", "strength": strength,
                "sun_elevation_deg": float(rng.uniform(15.0, 70.0)), "sun_azimuth_deg": rotation,
                "sun_strength": float(rng.uniform(2.0, 5.0))}
    return {"type": "hdri", "file": choices[int(rng.integers(len(choices)))],
            "rotation_deg": rotation, "strength": strength}


def random_ground(seed: int, kind: str | None = None) -> dict:
    """Formwork, concrete or soil: textured at mm scale, since the ground feeds SfM its features."""
    rng = stream(seed, "ground")
    drawn = ("concrete", "plywood", "soil")[int(rng.integers(3))]
    kind = kind or drawn
    return {"type": kind, "size_m": 4.0, "texture_scale": float(rng.uniform(200.0, 320.0)),
            "texture_follows_capture": True,
            "color_jitter": float(rng.uniform(0.0, 1.0)), "texture_offset": float(rng.uniform(0.0, 1000.0))}
