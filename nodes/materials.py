"""Shader node trees: steel with rust and stains, and the procedural grounds.

One steel material serves every bar: each bar's colour, metallic, roughness,
rust and stain amounts are read from its object's custom properties
(Attribute node, type OBJECT), so 10 000 bars do not need 10 000 materials,
and the materials never hold a spec's values (get-or-create stays valid).
Textures use object-space coordinates in meters, so a scale is "per meter".
Musgrave is gone since Blender 4.1: its fBM lives in the Noise node.
"""

from __future__ import annotations

import bpy

from .builder import Tree

STEEL = "RebarSynth Steel v3"
GROUNDS = {"concrete": "RebarSynth Ground Concrete v3", "plywood": "RebarSynth Ground Plywood v4",
           "soil": "RebarSynth Ground Soil v3"}
# Texture detail (octaves) and bump cost render time on the CPU: every octave is another noise
# evaluation per shading point and Bump evaluates its height three times.  These levels keep
# millimetre texture for matching at about half the cost of 8-10 octaves with bump everywhere.
BAR_PROPERTIES = ("rebar_base_color", "rebar_metallic", "rebar_roughness", "rebar_rust", "rebar_stain",
                  "rebar_texture_offset", "rebar_rust_color", "rebar_texture_scale")
GROUND_PROPERTIES = ("ground_texture_scale", "ground_color_jitter", "ground_texture_offset")


def _material(name: str) -> tuple[bpy.types.Material, Tree, bool]:
    material = bpy.data.materials.get(name)
    if material is not None:
        return material, Tree(material.node_tree), False
    material = bpy.data.materials.new(name)
    if material.node_tree is None:  # before 5.0 node trees exist only after use_nodes
        material.use_nodes = True
    material.node_tree.nodes.clear()
    return material, Tree(material.node_tree), True


def _object_value(t: Tree, name: str, output: str = "Fac"):
    return t.node("ShaderNodeAttribute", attribute_type="OBJECT", attribute_name=name).outputs[output]


def _texture_coordinates(t: Tree, scale, offset):
    coords = t.node("ShaderNodeTexCoord").outputs["Object"]
    return t.vmath("ADD", t.vmath("SCALE", coords, scale=scale), offset)


def steel_material() -> bpy.types.Material:
    material, t, new = _material(STEEL)
    if not new:
        return material
    offset = _object_value(t, "rebar_texture_offset")
    coords = _texture_coordinates(t, _object_value(t, "rebar_texture_scale"), offset)
    rust_color = _object_value(t, "rebar_rust_color", "Color")
    dark_rust = t.mix(0.4, rust_color, (0.0, 0.0, 0.0, 1.0))
    rust_noise = t.node("ShaderNodeTexNoise", {"Vector": coords, "Scale": 0.02, "Detail": 3.0, "Roughness": 0.65},
                        noise_type="FBM")
    rust_mask = t.node("ShaderNodeMapRange", {"Value": rust_noise.outputs["Fac"],
                                              "From Min": t.math("SUBTRACT", 1.0, _object_value(t, "rebar_rust")),
                                              "From Max": t.math("ADD", t.math("SUBTRACT", 1.0, _object_value(t, "rebar_rust")), 0.15)})
    speckle = t.node("ShaderNodeTexVoronoi", {"Vector": coords, "Scale": 1.0})
    rust_mask_speckled = t.math("MULTIPLY", rust_mask.outputs["Result"],
                                t.math("ADD", 0.6, t.math("MULTIPLY", speckle.outputs["Distance"], 0.6)))
    stain_noise = t.node("ShaderNodeTexNoise", {"Vector": coords, "Scale": 0.05, "Detail": 1.0})
    stain_mask = t.math("MULTIPLY", t.math("GREATER_THAN", stain_noise.outputs["Fac"], 0.55),
                        _object_value(t, "rebar_stain"))
    base = _object_value(t, "rebar_base_color", "Color")
    stained = t.mix(t.math("MULTIPLY", stain_mask, 0.7), base, (0.03, 0.03, 0.03, 1.0))
    rust_tone = t.mix(speckle.outputs["Distance"], rust_color, dark_rust)
    color = t.mix(rust_mask_speckled, stained, rust_tone)
    metallic = t.mix(rust_mask_speckled, _object_value(t, "rebar_metallic"), 0.0, "FLOAT")
    roughness = t.mix(rust_mask_speckled, _object_value(t, "rebar_roughness"), 0.95, "FLOAT")
    # Mill scale: blotches of darker and lighter scale a few millimetres across, in colour as well as
    # in bump.  Bump alone left the bars uniform strips at a millimetre per pixel, which dense stereo
    # cannot place along their length (0.2 % of the bars' visible surface reconstructed within 2 mm).
    mill = t.node("ShaderNodeTexNoise", {"Vector": coords, "Scale": 1.0, "Detail": 2.0})
    blotches = t.node("ShaderNodeMapRange", {"Value": mill.outputs["Fac"], "From Min": 0.3, "From Max": 0.7,
                                            "To Min": 0.45, "To Max": 1.35})
    color = t.mix(1.0, color, t.node("ShaderNodeCombineXYZ", {"X": blotches.outputs["Result"],
                                                               "Y": blotches.outputs["Result"],
                                                               "Z": blotches.outputs["Result"]}).outputs[0],
                  blend_type="MULTIPLY")
    bump = t.node("ShaderNodeBump", {"Height": mill.outputs["Fac"], "Strength": 0.25, "Distance": 0.0005})
    bsdf = t.node("ShaderNodeBsdfPrincipled", {"Base Color": color, "Metallic": metallic,
                                               "Roughness": roughness, "Normal": bump})
    t.connect(bsdf, t.node("ShaderNodeOutputMaterial").inputs["Surface"])
    return material


def ground_material(kind: str):
    """High-frequency procedural grounds: their texture is what SfM registers against."""
    material, t, new = _material(GROUNDS[kind])
    if not new:
        return material
    offset = _object_value(t, "ground_texture_offset")
    coords = _texture_coordinates(t, _object_value(t, "ground_texture_scale"),
                                  t.node("ShaderNodeCombineXYZ", {"X": offset, "Y": t.math("MULTIPLY", offset, 0.5)}))
    fine = t.node("ShaderNodeTexNoise", {"Vector": coords, "Scale": 1.0, "Detail": 4.0, "Roughness": 0.6},
                  noise_type="FBM")
    cells = t.node("ShaderNodeTexVoronoi", {"Vector": coords, "Scale": 0.4})
    # fBM noise sits near 0.5 (a standard deviation of about 0.07): stretched to the full range it
    # gives SIFT's contrast threshold corners to find, where the raw noise gave a few hundred per image.
    stretched = t.node("ShaderNodeMapRange", {"Value": fine.outputs["Fac"], "From Min": 0.35, "From Max": 0.65})
    value = t.math("MULTIPLY", stretched.outputs["Result"],
                   t.math("ADD", 0.55, t.math("MULTIPLY", cells.outputs["Distance"], 0.6)))
    if kind == "plywood":
        grain = t.node("ShaderNodeTexWave", {"Vector": coords, "Scale": 0.02, "Distortion": 6.0, "Detail": 4.0},
                       wave_type="BANDS")
        # the grain shades the fine texture instead of being averaged with it: averaged, it halved the
        # texture's contrast, and a slab on plywood gave SfM a sixth of the features it found on soil
        value = t.math("MULTIPLY", value, t.math("ADD", 0.35, t.math("MULTIPLY", grain.outputs["Fac"], 0.65)))
        dark, light = (0.10, 0.055, 0.02), (0.66, 0.48, 0.28)
    elif kind == "soil":
        dark, light = (0.05, 0.04, 0.03), (0.38, 0.30, 0.22)
    else:
        dark, light = (0.12, 0.12, 0.11), (0.55, 0.54, 0.50)
    ramp = t.mix(value, dark + (1.0,), light + (1.0,))
    shift = t.math("ADD", 0.85, t.math("MULTIPLY", _object_value(t, "ground_color_jitter"), 0.3))
    shifted = t.mix(1.0, ramp, t.node("ShaderNodeCombineXYZ", {"X": shift, "Y": shift, "Z": shift}).outputs[0],
                    blend_type="MULTIPLY")
    bsdf = t.node("ShaderNodeBsdfPrincipled", {"Base Color": shifted, "Roughness": 0.85})
    t.connect(bsdf, t.node("ShaderNodeOutputMaterial").inputs["Surface"])
    return material
