"""What a photograph's EXIF says about the camera that took it, read with Pillow.

A focal length in pixels needs the sensor's width: EXIF gives it as the 35 mm-equivalent focal
length (FocalLengthIn35mmFilm, which refers to the 43.27 mm diagonal of a full frame), or as the
focal plane resolution (pixels per unit of the sensor), or not at all, when the small sensor table
below (common phones and cameras, by EXIF model) or the user's ``--camera`` must give it.

HEIC (iPhone) photographs open through pillow-heif where it is installed.  Writing EXIF
(``write_jpeg``) is for tests and examples: photographs with a known camera.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from ..common.errors import UserError

SUFFIXES = (".jpg", ".jpeg", ".png", ".heic", ".heif")
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)
# Sensor widths (mm) of cameras whose EXIF often lacks a 35 mm equivalent, by EXIF Model.
SENSOR_WIDTH_MM = {"iPhone 12": 5.76, "iPhone 13": 5.76, "iPhone 14": 7.01, "iPhone 15": 7.01,
                   "Pixel 6": 8.19, "Pixel 7": 8.19, "Pixel 8": 8.19, "ILCE-7M3": 35.6, "EOS 5D Mark IV": 36.0,
                   "Canon EOS 5D Mark IV": 36.0, "FC3170": 6.3, "FC7303": 6.3}
_TAGS = {"make": 0x010F, "model": 0x0110, "orientation": 0x0112}
_EXIF_IFD = 0x8769
_EXIF_TAGS = {"focal_mm": 0x920A, "focal_35mm": 0xA405, "time": 0x9003, "plane_x_res": 0xA20E,
              "plane_unit": 0xA210}
_PLANE_UNIT_MM = {2: 25.4, 3: 10.0, 4: 1.0}  # EXIF FocalPlaneResolutionUnit: inch, cm, mm


@dataclass
class Photo:
    name: str
    width: int
    height: int
    make: str = ""
    model: str = ""
    focal_mm: float | None = None
    focal_35mm: float | None = None
    sensor_width_mm: float | None = None  # from the focal plane resolution or the table
    time: str | None = None  # ISO 8601, from DateTimeOriginal
    orientation: int = 1

    @property
    def camera_key(self) -> tuple:
        """Images that share this came from one camera with one zoom setting."""
        return (self.make, self.model, self.width, self.height, self.focal_mm, self.focal_35mm)

    def focal_px(self) -> tuple[float, str] | None:
        """Focal length in pixels and where it came from, or None when EXIF cannot give it."""
        if self.focal_35mm:
            return self.focal_35mm / FULL_FRAME_DIAGONAL_MM * math.hypot(self.width, self.height), \
                "EXIF 35 mm-equivalent focal length"
        if self.focal_mm and self.sensor_width_mm:
            return self.focal_mm / self.sensor_width_mm * max(self.width, self.height), \
                "EXIF focal length and sensor width"
        return None

    def to_dict(self) -> dict:
        return asdict(self)


def _number(value) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return number if math.isfinite(number) and number > 0 else None


def open_photo(path: Path):
    """The photograph opened by Pillow (HEIC through pillow-heif), or a UserError naming it."""
    from PIL import Image  # Pillow: only where photographs are read

    if path.suffix.lower() in (".heic", ".heif"):
        try:
            from pillow_heif import register_heif_opener
        except ImportError:
            raise UserError(f"'{path.name}' is HEIC and pillow-heif is not installed; allowed: JPEG or PNG, or "
                            "pip install pillow-heif", field="--images") from None
        register_heif_opener()
    try:
        return Image.open(path)
    except OSError as exc:
        raise UserError(f"'{path}' is not a readable image ({exc})", field="--images") from None


def read_photo(path: Path, root: Path) -> Photo:
    image = open_photo(path)
    with image:
        exif = image.getexif()
        inner = exif.get_ifd(_EXIF_IFD)
        photo = Photo(str(path.relative_to(root).as_posix()), image.width, image.height,
                      str(exif.get(_TAGS["make"], "")).strip("\x00 "), str(exif.get(_TAGS["model"], "")).strip("\x00 "),
                      _number(inner.get(_EXIF_TAGS["focal_mm"])), _number(inner.get(_EXIF_TAGS["focal_35mm"])),
                      orientation=int(exif.get(_TAGS["orientation"], 1) or 1))
        photo.time = _iso_time(inner.get(_EXIF_TAGS["time"]))
        plane_res, unit = _number(inner.get(_EXIF_TAGS["plane_x_res"])), inner.get(_EXIF_TAGS["plane_unit"])
        if plane_res and unit in _PLANE_UNIT_MM:
            photo.sensor_width_mm = image.width / plane_res * _PLANE_UNIT_MM[unit]
        elif photo.model in SENSOR_WIDTH_MM:
            photo.sensor_width_mm = SENSOR_WIDTH_MM[photo.model]
    return photo


def _iso_time(text) -> str | None:
    try:
        return datetime.strptime(str(text).strip("\x00 "), "%Y:%m:%d %H:%M:%S").isoformat()
    except ValueError:
        return None


def list_photos(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise UserError(f"'{folder}' is not a folder of photographs", field="--images")
    found = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in SUFFIXES
                   and not p.name.startswith("."))
    if not found:
        raise UserError(f"'{folder}' holds no photographs; allowed: {', '.join(SUFFIXES)}", field="--images")
    return found


def write_jpeg(path: Path, rgb: np.ndarray, focal_mm: float | None, focal_35mm: float | None, make: str, model: str,
               time: datetime | None = None, quality: int = 92) -> None:
    """A JPEG with the EXIF a phone writes: make, model, focal length (and its 35 mm equivalent), time."""
    from PIL import Image  # Pillow: only where photographs are written

    image = Image.fromarray(np.asarray(rgb, dtype=np.uint8))
    exif = Image.Exif()
    exif[_TAGS["make"]], exif[_TAGS["model"]] = make, model
    inner = exif.get_ifd(_EXIF_IFD)
    if focal_mm is not None:
        inner[_EXIF_TAGS["focal_mm"]] = float(focal_mm)
    if focal_35mm is not None:
        inner[_EXIF_TAGS["focal_35mm"]] = int(round(focal_35mm))
    if time is not None:
        inner[_EXIF_TAGS["time"]] = time.strftime("%Y:%m:%d %H:%M:%S")
    image.save(path, "JPEG", quality=quality, subsampling=0, exif=exif)
