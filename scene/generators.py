"""Live generators: a slab mesh, column cage, beam cage or wall as an object whose properties are the
layout's parameters; changing one rebuilds that generator's bars.

One definition of each layout: the rule in model/layouts.py makes the bars (``layouts.make_spec``), and
this module only puts them on screen, parented to the generator (an Empty: move it and its cage goes
with it).  The geometry nodes draw each bar (nodes/bar.py) and compute no layout.

Hand edits are kept.  A rebuild replaces only the bars nobody touched: a bar edited by hand
(bar_state.is_edited) stays as the user left it and its slot is not rebuilt, a bar the user deleted stays
deleted, and a duplicate becomes a free bar of its own.  ``reset_edits`` (the Reset Edits button, which
asks first) drops the edits and rebuilds every slot.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import bpy

from ..common.errors import UserError
from ..model import appearance, layouts
from ..model.spec import DEFAULT_GSD_MM, bar_models
from . import bar_state, lighting

KINDS = ("slab", "column", "beam", "wall")
COLLECTION = "Rebar Synth Generators"
ENVIRONMENT = "Rebar Synth Generator Environment"
LOOK = "rebar_synth_look"  # the scene's appearance, lighting, ground and detail, as JSON
ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
IDS_PER_GENERATOR = 1000  # bar ids of generator u are u * 1000 + 1, ...: unique across the scene
# The generator properties that are each layout's parameters (same names as model/layouts.PARAMS).
PARAMS_OF = {
    "slab": ("bars_x", "bars_y", "spacing_x_m", "spacing_y_m", "designation_x", "designation_y", "cover_m",
             "chairs", "bow_m"),
    "column": ("shape", "width_m", "depth_m", "height_m", "cover_m", "main_designation", "bars_per_side",
               "main_count", "tie_designation", "tie_spacing_m", "hook_angle_deg", "lap_splices"),
    "beam": ("length_m", "width_m", "depth_m", "cover_m", "main_designation", "bars_across", "bars_up",
             "stirrup_designation", "stirrup_spacing_m", "hook_angle_deg"),
    "wall": ("length_m", "height_m", "thickness_m", "cover_m", "vertical_designation", "horizontal_designation",
             "vertical_spacing_m", "horizontal_spacing_m", "bow_m"),
}
# Sizes a member of each kind starts with (the properties are shared between kinds).
KIND_DEFAULTS = {
    "slab": {"cover_m": 0.05},
    "column": {"cover_m": 0.04, "width_m": 0.4, "depth_m": 0.4, "height_m": 1.5, "main_designation": "D25"},
    "beam": {"cover_m": 0.04, "width_m": 0.3, "depth_m": 0.5, "length_m": 2.0, "main_designation": "D22"},
    "wall": {"cover_m": 0.03, "length_m": 1.2, "height_m": 1.2},
}
SHOWN_FOR_SHAPE = {"rectangular": {"main_count"},  # hidden, unused: a circular hoop ends in a lap, no hook
                   "circular": {"depth_m", "bars_per_side", "hook_angle_deg"}}


def shown_params(props) -> tuple[str, ...]:
    hidden = SHOWN_FOR_SHAPE[props.shape] if props.kind == "column" else set()
    return tuple(name for name in PARAMS_OF[props.kind] if name not in hidden)


def is_generator(obj) -> bool:
    return obj is not None and obj.type == "EMPTY" and getattr(obj, "rebar_generator", None) is not None \
        and obj.rebar_generator.uid > 0


def generators(scene) -> list[bpy.types.Object]:
    return sorted((o for o in scene.objects if is_generator(o)), key=lambda o: o.rebar_generator.uid)


def bars_of(obj) -> list[bpy.types.Object]:
    uid = obj.rebar_generator.uid
    return sorted((o for o in bpy.data.objects if o.get("rebar_generator_uid") == uid and bar_state.is_bar(o)),
                  key=lambda o: o.name)


def add(scene, kind: str, location=(0.0, 0.0, 0.0), **params) -> bpy.types.Object:
    """A new generator of ``kind`` at ``location`` with its bars built; ``params`` set its properties."""
    if kind not in KINDS:
        raise UserError(f"{kind!r} is not a generator; allowed: {', '.join(KINDS)}", field="kind")
    uid = _free_uid()
    obj = bpy.data.objects.new(f"Rebar {kind.title()}", None)
    obj.empty_display_type = "CUBE"
    obj.empty_display_size = 0.05
    obj.location = location
    _collection(scene, COLLECTION).objects.link(obj)
    props = obj.rebar_generator
    props.building = True  # no rebuild per property while it is being set up
    try:
        props.kind = kind
        props.uid, props.made_as = uid, obj.name
        for name, value in (KIND_DEFAULTS[kind] | params).items():
            setattr(props, name, value)
    finally:
        props.building = False
    rebuild(obj)
    ensure_environment(scene, obj)
    return obj


def _free_uid() -> int:
    """One past every generator's uid and every generator bar's: the bars of a deleted generator keep
    theirs, and no new generator takes them over."""
    taken = [o.rebar_generator.uid for o in bpy.data.objects if getattr(o, "rebar_generator", None) is not None]
    taken += [int(o["rebar_generator_uid"]) for o in bpy.data.objects if "rebar_generator_uid" in o]
    uid = 1 + max(taken, default=0)
    most = bar_state.MAX_BAR_ID
    if (uid + 1) * IDS_PER_GENERATOR > most:
        raise UserError(f"generator {uid} would give bar ids past {most} (Blender's object index, which renders "
                        f"the instance masks); allowed: {most // IDS_PER_GENERATOR - 1} generators in a file",
                        field="generators")
    return uid


def _claim_uid(obj) -> None:
    """A copy of a generator (Shift+D copies its properties, its uid too) becomes a generator of its own,
    so that rebuilding it leaves the original's bars alone.  The original is the parent of the bars, or
    where it has none left, the one of the name it was made or last rebuilt under."""
    props = obj.rebar_generator
    twins = [o for o in bpy.data.objects if o != obj and is_generator(o) and o.rebar_generator.uid == props.uid]
    parents = {o.parent.name for o in bars_of(obj) if o.parent is not None}
    if twins and (obj.name not in parents if parents else props.made_as != obj.name):
        props.uid, props.built_count, props.skipped_slots = _free_uid(), 0, "[]"
    props.made_as = obj.name


def _collection(scene, name: str) -> bpy.types.Collection:
    collection = bpy.data.collections.get(name)
    if collection is None:
        collection = bpy.data.collections.new(name)
    if collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    return collection


def look(scene) -> dict:
    """The scene's appearance, lighting, ground and detail; the seed's defaults until a generator sets them."""
    text = scene.get(LOOK)
    if text:
        return json.loads(text)
    seed = 0
    return {"seed": seed, "appearance": appearance.random_steel_defaults(seed),
            "lighting": appearance.random_lighting(seed, None, "sky"), "ground": appearance.random_ground(seed),
            "geometry": {"level_of_detail": "auto", "target_gsd_mm": DEFAULT_GSD_MM}}


def ensure_environment(scene, around: bpy.types.Object) -> None:
    """Light and ground for generated bars, made once per scene (a Generate scene has its own)."""
    if scene.get(LOOK) or scene.get("rebar_synth_spec"):
        return
    from .build import make_ground  # cv2 (AprilTag cards): imported on use, not at register time

    chosen = look(scene)
    scene[LOOK] = json.dumps(chosen)
    collection = _collection(scene, ENVIRONMENT)
    lighting.apply(chosen["lighting"], scene, collection, ASSETS_DIR)
    models = bar_models(layouts.make_spec(around.rebar_generator.kind, 0, layout_params(around.rebar_generator)))
    ground = make_ground(chosen["ground"], models, collection)
    if ground is not None:
        ground.location.x += around.location.x
        ground.location.y += around.location.y


def drop_environment() -> None:
    """Remove the generators' light and ground: a Generate scene brings its own, and one of each is read back."""
    collection = bpy.data.collections.get(ENVIRONMENT)
    if collection is not None:
        bpy.data.batch_remove([*collection.objects, *[o.data for o in collection.objects if o.data], collection])


def layout_params(props) -> dict:
    """The layout rule's parameters from the properties, each of the rule's type (the hook angle is a
    choice of three in the panel, an integer to the rule)."""
    params = layouts.PARAMS[props.kind]
    return {name: params[name].kind(getattr(props, name)) for name in PARAMS_OF[props.kind]}


def rebuild(obj) -> str:
    """Rebuild the generator's untouched bars from its parameters; returns (and shows) its status line."""
    from .build import bar_object_name, make_bar  # cv2 (AprilTag cards): imported on use, not at register time

    props = obj.rebar_generator
    try:
        _claim_uid(obj)
        spec = layouts.make_spec(props.kind, props.seed, layout_params(props))
    except UserError as exc:
        props.status = f"Error: {exc} (the bars on screen are the last good ones)"
        return props.status
    if len(spec["bars"]) > IDS_PER_GENERATOR:
        props.status = (f"Error: {len(spec['bars'])} bars; allowed: up to {IDS_PER_GENERATOR} per generator "
                        "(its bar ids): a wider spacing, or two generators (the bars on screen are the last good ones)")
        return props.status
    existing = bars_of(obj)
    for duplicate in (o for o in existing if bar_state.is_duplicate(o)):
        del duplicate["rebar_generator_uid"]  # the user's own bar now: no rebuild touches it
    originals = {o["rebar_slot"]: o for o in existing if not bar_state.is_duplicate(o)}
    skipped = set(json.loads(props.skipped_slots or "[]"))
    skipped |= {slot for slot in range(props.built_count) if slot not in originals}  # deleted by the user
    edited = {slot for slot, o in originals.items() if bar_state.is_edited(o)}
    doomed = [o for slot, o in originals.items() if slot not in edited]
    bpy.data.batch_remove([*doomed, *[o.data for o in doomed]])
    scene_look = look(obj.users_scene[0] if obj.users_scene else bpy.context.scene)
    collection = obj.users_collection[0]
    built = 0
    for slot, (bar, model) in enumerate(zip(spec["bars"], bar_models(spec))):
        if slot in skipped or slot in edited:
            continue
        bar_id = props.uid * IDS_PER_GENERATOR + slot + 1
        model = replace(model, id=bar_id)
        new, _ = make_bar(model, bar["appearance"], scene_look["appearance"], scene_look["geometry"])
        new.name = new.data.name = bar_object_name(bar_id)
        new["rebar_generator_uid"], new["rebar_slot"] = props.uid, slot
        new.parent = obj
        collection.objects.link(new)
        bar_state.mark_built(new)
        built += 1
    props.built_count = len(spec["bars"])
    props.skipped_slots = json.dumps(sorted(skipped))
    props.status = _status(built, len(edited), len(skipped & set(range(len(spec["bars"])))))
    return props.status


def _status(built: int, edited: int, deleted: int) -> str:
    kept = [f"{edited} edited" if edited else "", f"{deleted} deleted" if deleted else ""]
    kept = " and ".join(k for k in kept if k)
    return f"{built} bars rebuilt" + (f"; kept as you left them: {kept} (Reset Edits rebuilds them)" if kept else "")


def reset_edits(obj) -> str:
    """Drop the generator's hand edits (edited bars go, deleted ones come back) and rebuild every slot."""
    mine = [o for o in bars_of(obj) if not bar_state.is_duplicate(o)]
    bpy.data.batch_remove([*mine, *[o.data for o in mine]])
    obj.rebar_generator.skipped_slots = "[]"
    obj.rebar_generator.built_count = 0
    return rebuild(obj)


def edits_of(obj) -> tuple[int, int]:
    """(edited bars, deleted slots) the generator keeps."""
    props = obj.rebar_generator
    bars = [o for o in bars_of(obj) if not bar_state.is_duplicate(o)]
    slots = {o["rebar_slot"] for o in bars}
    deleted = set(json.loads(props.skipped_slots or "[]")) | {s for s in range(props.built_count) if s not in slots}
    return sum(bar_state.is_edited(o) for o in bars), len(deleted)
