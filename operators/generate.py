"""Generate: build the scene of a layout rule or a spec file, replacing the previous one."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..common.errors import UserError
from ..model import appearance, layouts, spec as spec_mod
from .stage import StageOperator

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"

# Which Generate settings are parameters of which layout rule.
LAYOUT_SETTINGS = {
    "slab": ("bars_x", "bars_y", "spacing_x_m", "spacing_y_m", "chairs", "bow_m"),
    "column": ("width_m", "height_m", "bars_per_side", "tie_spacing_m", "lap_splices", "main_designation"),
    "wall": ("length_m", "height_m"),
    "beam": ("length_m", "width_m", "main_designation"),
}


def settings_to_spec(settings) -> dict:
    """The validated spec the Generate settings describe."""
    if settings.source == "SPEC":
        if not settings.spec_path:
            raise UserError("choose a spec.json file", field="spec")
        document = spec_mod.load(bpy.path.abspath(settings.spec_path))
        if isinstance(document.get("geometry", {}), dict):
            document.setdefault("geometry", {}).update(level_of_detail=settings.level_of_detail,
                                                       target_gsd_mm=settings.target_gsd_mm)
        return spec_mod.check(document)
    overrides = {}
    if not settings.params_from_seed:
        overrides = {name: getattr(settings, name) for name in LAYOUT_SETTINGS[settings.layout]}
    hdris = None
    if settings.lighting == "HDRI":
        hdris = appearance.hdri_files(Path(bpy.path.abspath(settings.hdri_dir)), field="HDRI Folder")
    return layouts.make_spec(
        settings.layout, settings.seed, overrides, level_of_detail=settings.level_of_detail,
        target_gsd_mm=settings.target_gsd_mm, hdri_files=hdris,
        ground_type=None if settings.ground == "SEED" else settings.ground,
        lighting_type={"SEED": None, "HDRI": "hdri", "SKY": "sky"}[settings.lighting], steel_finish=settings.steel)


def edited_generated_bars() -> list:
    """The bars of the last Generate that were edited by hand: what regenerating would replace."""
    from ..scene import bar_state, build

    collection = bpy.data.collections.get(build.BARS_COLLECTION)
    return [o for o in (collection.objects if collection else ()) if bar_state.is_bar(o) and bar_state.is_edited(o)]


def edits_generate_replaces(scene) -> list[str]:
    """What regenerating would lose of the user's: bars of the generated scene edited by hand, lighting
    and ground changed on screen; empty where it loses nothing."""
    from ..scene import read_back  # scipy (collisions): imported on use, not at register time

    edited = edited_generated_bars()
    return ([f"{len(edited)} edited bars"] if edited else []) + read_back.environment_edits(scene)


class REBAR_OT_generate_scene(StageOperator, stage="generate"):
    """Build the rebar scene from the layout rule or spec file, replacing the previous one"""

    bl_idname = "rebar_synth.generate_scene"
    bl_label = "Generate Rebar Scene"

    def invoke(self, context, event):
        """The button asks before it replaces what was edited by hand (generators' bars are not replaced)."""
        edits = edits_generate_replaces(context.scene)
        if not edits:
            return self.execute(context)
        return context.window_manager.invoke_confirm(
            self, event, title="Replace Your Edits", confirm_text="Replace",
            message=f"Regenerating replaces what you changed by hand: {', '.join(edits)}; replace them?")

    def run(self, context, settings) -> str:
        from ..scene import build, generators  # scipy and cv2: imported on use, not at register time

        document = settings_to_spec(settings)
        generators.drop_environment()
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            result = build.build(document, assets_dir=ASSETS_DIR, scene=context.scene,
                                 progress=lambda f: window_manager.progress_update(int(100 * f)))
        finally:
            window_manager.progress_end()
        levels = sorted({d.level for d in result.details.values()})
        return (f"{len(result.bar_objects)} bars, {document['layout']['rule']} seed {document['seed']}, "
                f"detail {'/'.join(levels)}")
