"""The panel's settings: one PropertyGroup on the Scene."""


import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .model import layouts, rebar_tables
from .model.spec import DEFAULT_GSD_MM, GROUND_TYPES, LOD_LEVELS

_LOD_HELP = {
    "auto": "Ribs and profile detail from the target ground sampling distance",
    "plain": "Nominal cylinders only: the cheapest",
    "coarse": "Ribs with few segments",
    "full": "Ribs with fine segments: the most vertices",
}
_DESIGNATIONS = [(d, d, f"{rebar_tables.BAR_SIZES[d].standard}, {rebar_tables.BAR_SIZES[d].diameter_mm} mm")
                 for d in rebar_tables.DESIGNATIONS]


class RebarSynthSettings(bpy.types.PropertyGroup):
    source: EnumProperty(name="Source", items=[
        ("LAYOUT", "Layout Rule", "Generate a spec from a layout rule and a seed"),
        ("SPEC", "Spec File", "Build the scene of an existing spec.json")], default="LAYOUT")
    spec_path: StringProperty(name="Spec", subtype="FILE_PATH", description="A spec.json to build")
    layout: EnumProperty(name="Layout", items=[(k, k.title(), f"{k.title()} reinforcement") for k in layouts.LAYOUTS])
    seed: IntProperty(name="Seed", min=0, default=0, description="Seed of every random choice")
    params_from_seed: BoolProperty(name="Parameters From Seed", default=True,
                                   description="Draw the layout's parameters from the seed; off: use the values below")
    bars_x: IntProperty(name="Bars Along X", min=2, max=60, default=10)
    bars_y: IntProperty(name="Bars Along Y", min=2, max=60, default=10)
    spacing_x_m: FloatProperty(name="Spacing X", min=0.03, max=1.0, default=0.15, unit="LENGTH")
    spacing_y_m: FloatProperty(name="Spacing Y", min=0.03, max=1.0, default=0.15, unit="LENGTH")
    chairs: BoolProperty(name="Chairs", default=True)
    bow_m: FloatProperty(name="Bending Degree", min=0.0, max=0.1, default=0.005, unit="LENGTH",
                         description="Largest in-plane bow (sagitta) of a bar")
    width_m: FloatProperty(name="Width", min=0.15, max=3.0, default=0.4, unit="LENGTH")
    height_m: FloatProperty(name="Height", min=0.3, max=20.0, default=1.5, unit="LENGTH")
    length_m: FloatProperty(name="Length", min=0.3, max=20.0, default=2.0, unit="LENGTH")
    bars_per_side: IntProperty(name="Bars Per Side", min=2, max=12, default=3)
    tie_spacing_m: FloatProperty(name="Tie Spacing", min=0.05, max=1.0, default=0.15, unit="LENGTH")
    lap_splices: BoolProperty(name="Lap Splices", default=True)
    main_designation: EnumProperty(name="Main Bars", items=_DESIGNATIONS, default="D25")
    level_of_detail: EnumProperty(name="Level of Detail", items=[(k, k.title(), _LOD_HELP[k]) for k in LOD_LEVELS])
    target_gsd_mm: FloatProperty(name="Target GSD (mm/px)", min=0.01, max=100.0, default=DEFAULT_GSD_MM,
                                 description="Millimeters per pixel at the nearest camera")
    ground: EnumProperty(name="Ground", items=[("SEED", "From Seed", "")] +
                         [(g, g.title(), "") for g in GROUND_TYPES], default="SEED")
    lighting: EnumProperty(name="Lighting", items=[("SEED", "From Seed", ""), ("HDRI", "HDRI Folder", ""),
                                                   ("SKY", "Sky and Sun", "")], default="SEED")
    hdri_dir: StringProperty(name="HDRI Folder", subtype="DIR_PATH")
    status: StringProperty(name="Status", default="")

    # Capture
    sampler: EnumProperty(name="Sampler", items=[
        ("orbit", "Orbit", "Rings around the target at set elevations"),
        ("hemisphere", "Hemisphere", "A shell between two distances, evenly spread, with jitter"),
        ("walk", "Walk", "A person with a phone walking around the structure, frames 5-10 cm apart")])
    views: IntProperty(name="Views", min=1, max=2000, default=48)
    distance_near_m: FloatProperty(name="Nearest", min=0.05, max=50.0, default=0.6, unit="LENGTH")
    distance_far_m: FloatProperty(name="Farthest", min=0.05, max=50.0, default=0.8, unit="LENGTH")
    resolution_x: IntProperty(name="Width", min=16, max=8192, default=640, subtype="PIXEL")
    resolution_y: IntProperty(name="Height", min=16, max=8192, default=480, subtype="PIXEL")
    preset: EnumProperty(name="Render Preset", default="auto", items=[
        ("auto", "Auto", "Draft, or Standard where the level of detail models ribs"),
        ("draft", "Draft", "8 samples, fast denoiser"), ("standard", "Standard", "16 samples, denoised"),
        ("final", "Final", "64 samples, denoised, 8 bounces")])
    render_dir: StringProperty(name="Render Folder", subtype="DIR_PATH", default="//renders/")
    capture_status: StringProperty(name="Capture Status", default="")

    # Dataset
    mode: EnumProperty(name="Mode", default="sfm-mvs", items=[
        ("sfm-mvs", "SfM + MVS", "Photogrammetry on the renders: COLMAP SfM, dense stereo, fusion"),
        ("depth", "Depth", "What the cameras see, with an MVS-like error model"),
        ("mesh", "Mesh", "Uniform samples of the true surfaces (no render)")])
    pose_source: EnumProperty(name="Pose Source", items=[
        ("gt-align", "Camera Centres", "Align the SfM model to the true camera centres"),
        ("apriltag", "AprilTag", "Scale and place the model by an AprilTag beside the bars"),
        ("known", "Exact Poses", "Skip pose estimation: triangulate with the exact poses")])
    count: IntProperty(name="Samples", min=1, max=100000, default=10)
    workers: IntProperty(name="Workers", min=1, max=64, default=1, description="Parallel Blender processes")
    dataset_dir: StringProperty(name="Output Folder", subtype="DIR_PATH", default="//dataset/")
    dataset_status: StringProperty(name="Dataset Status", default="")
    dataset_running: BoolProperty(name="Dataset Running", default=False)

    # Inspect
    design_path: StringProperty(name="Design", subtype="FILE_PATH",
                                description="As-designed spec (.json, a sample's design.json) or IFC (.ifc)")
    scan_path: StringProperty(name="Scan", subtype="DIR_PATH", description="A sample folder with points.ply")
    report_dir: StringProperty(name="Report Folder", subtype="DIR_PATH", default="//inspection/")
    spacing_tolerance_mm: FloatProperty(name="Spacing Tolerance (mm)", min=0.0, max=1000.0, default=15.0,
                                        description="Bar spacing tolerance: the larger of this and the ratio")
    spacing_tolerance_ratio: FloatProperty(name="Spacing Tolerance Ratio", min=0.0, max=1.0, default=0.10)
    tie_tolerance_share: FloatProperty(name="Tie Tolerance (share of member)", min=0.0, max=1.0, default=1 / 12,
                                       description="Tie and stirrup spacing tolerance (ACI 117: 1/12)")
    inspect_status: StringProperty(name="Inspection Status", default="")
    inspect_running: BoolProperty(name="Inspection Running", default=False)


def register():
    bpy.utils.register_class(RebarSynthSettings)
    bpy.types.Scene.rebar_synth = PointerProperty(type=RebarSynthSettings)


def unregister():
    del bpy.types.Scene.rebar_synth
    bpy.utils.unregister_class(RebarSynthSettings)
