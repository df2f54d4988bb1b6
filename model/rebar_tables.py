"""Standard bar sizes, rib dimensions and minimum bends (shared/reference/rebar.md).

Every value is a default: a spec may override diameter and rib dimensions.
Designations: ASTM A615 ``#3``..``#18``, JIS G3112 ``D10``..``D32`` and
Taiwan CNS 560 ``CNS D10``..``CNS D32`` (the inspection paper's sizes).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BarSize:
    designation: str
    standard: str
    diameter_mm: float
    rib_height_mm: float
    rib_spacing_mm: float

    @property
    def diameter_m(self) -> float:
        return self.diameter_mm / 1000.0


_ASTM = [
    ("#3", 9.5, 0.38, 6.7), ("#4", 12.7, 0.51, 8.9), ("#5", 15.9, 0.71, 11.1),
    ("#6", 19.1, 0.97, 13.3), ("#7", 22.2, 1.12, 15.5), ("#8", 25.4, 1.27, 17.8),
    ("#9", 28.7, 1.42, 20.1), ("#10", 32.3, 1.63, 22.6), ("#11", 35.8, 1.80, 25.1),
    ("#14", 43.0, 2.16, 30.1), ("#18", 57.3, 2.59, 40.1),
]
_JIS = [
    ("D10", 9.53, 0.4, 6.7), ("D13", 12.7, 0.5, 8.9), ("D16", 15.9, 0.7, 11.1),
    ("D19", 19.1, 1.0, 13.4), ("D22", 22.2, 1.1, 15.5), ("D25", 25.4, 1.3, 17.8),
    ("D29", 28.6, 1.4, 20.2), ("D32", 31.8, 1.6, 22.3),
]
# CNS 560 keeps JIS deformations; only two nominal diameters differ.
_CNS_DIAMETERS = {"D10": 9.53, "D13": 12.7, "D16": 15.9, "D19": 19.1,
                  "D22": 22.2, "D25": 25.4, "D29": 28.7, "D32": 32.2}


def _build_table() -> dict[str, BarSize]:
    table: dict[str, BarSize] = {}
    for name, d, h, s in _ASTM:
        table[name] = BarSize(name, "ASTM A615", d, h, s)
    for name, d, h, s in _JIS:
        table[name] = BarSize(name, "JIS G3112", d, h, s)
        cns = f"CNS {name}"
        table[cns] = BarSize(cns, "CNS 560", _CNS_DIAMETERS[name], h, s)
    return table


BAR_SIZES: dict[str, BarSize] = _build_table()
DESIGNATIONS: tuple[str, ...] = tuple(BAR_SIZES)


def bar_size(designation: str) -> BarSize | None:
    return BAR_SIZES.get(designation)


def min_inside_bend_radius_m(diameter_m: float, role: str) -> float:
    """ACI 318 Table 25.3.1: minimum inside bend diameter, halved.

    6 d_b up to #8 (25.4 mm), 8 d_b up to #11 (35.8 mm), 10 d_b above;
    ties and stirrups #5 (15.9 mm) and smaller: 4 d_b.  Chairs are bent like
    ties from small bars and take the tie rule.
    """
    d_mm = diameter_m * 1000.0
    if role in ("tie", "stirrup", "chair") and d_mm <= 15.9 + 1e-6:
        factor = 4.0
    elif d_mm <= 25.4 + 1e-6:
        factor = 6.0
    elif d_mm <= 35.8 + 1e-6:
        factor = 8.0
    else:
        factor = 10.0
    return factor * diameter_m / 2.0


def seismic_hook_extension_m(diameter_m: float) -> float:
    """ACI 318 135-degree tie hook: max(6 d_b, 75 mm) past the bend."""
    return max(6.0 * diameter_m, 0.075)


HOOK_ANGLES_DEG = (90, 135, 180)


def hook_extension_m(diameter_m: float, angle_deg: int) -> float:
    """ACI 318 straight extension past the bend of a hook: 90 degrees 12 d_b, 135 (seismic) max(6 d_b, 75 mm),
    180 max(4 d_b, 65 mm)."""
    if angle_deg == 90:
        return 12.0 * diameter_m
    if angle_deg == 135:
        return seismic_hook_extension_m(diameter_m)
    if angle_deg == 180:
        return max(4.0 * diameter_m, 0.065)
    raise ValueError(f"{angle_deg!r} degrees is no hook; allowed: {', '.join(map(str, HOOK_ANGLES_DEG))}")
