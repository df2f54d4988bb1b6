"""Write the two small built-in HDRIs (assets/hdri/*.hdr): run with the bpy module.

    .venv/bin/python scripts/make_hdris.py

Equirectangular, 512 x 256, linear Radiance RGBE.  An overcast sky (soft,
shadowless light) and a low sun (hard shadows, a bright disc) span the two
lighting regimes the renders need to cover.  They are committed; rerun only
to change them.
"""

from pathlib import Path

import bpy
import numpy as np

WIDTH, HEIGHT = 512, 256
OUT = Path(__file__).resolve().parent.parent / "assets" / "hdri"


def directions():
    u = (np.arange(WIDTH) + 0.5) / WIDTH
    v = (np.arange(HEIGHT) + 0.5) / HEIGHT  # bottom row first, as Blender stores pixels
    lon = (u - 0.5) * 2 * np.pi
    lat = (v - 0.5) * np.pi
    lon, lat = np.meshgrid(lon, lat)
    return lon, lat


def overcast(lon, lat):
    sky = 0.6 + 0.6 * np.clip(np.sin(lat), 0, 1) ** 0.5
    rgb = np.stack([sky * 0.95, sky, sky * 1.05], axis=-1)
    ground = lat < 0
    rgb[ground] = np.array([0.18, 0.16, 0.14])
    return rgb


def low_sun(lon, lat, sun_lon=0.6, sun_lat=np.radians(22.0)):
    up = np.clip(np.sin(lat), 0, 1)
    rgb = np.stack([0.25 + 0.2 * (1 - up), 0.4 + 0.2 * (1 - up), 0.9 - 0.2 * up], axis=-1)
    cos_angle = np.sin(lat) * np.sin(sun_lat) + np.cos(lat) * np.cos(sun_lat) * np.cos(lon - sun_lon)
    angle = np.arccos(np.clip(cos_angle, -1, 1))
    rgb += (angle < np.radians(1.5))[..., None] * np.array([4000.0, 3600.0, 3000.0])
    rgb += np.exp(-angle / 0.15)[..., None] * np.array([2.0, 1.6, 1.0])
    rgb[lat < 0] = np.array([0.22, 0.18, 0.13])
    return rgb


def save(name, rgb):
    image = bpy.data.images.new(name, WIDTH, HEIGHT, float_buffer=True, alpha=False)
    rgba = np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,))], axis=-1).astype(np.float32)
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw = str(OUT / name)
    image.file_format = "HDR"
    image.save()


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    lon, lat = directions()
    save("overcast_sky.hdr", overcast(lon, lat))
    save("low_sun.hdr", low_sun(lon, lat))
    print("wrote", sorted(p.name for p in OUT.iterdir()))
