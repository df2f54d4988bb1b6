"""Geometry nodes of one bar: fillet the centreline into true arcs, sweep the profile, add ribs.

The object's mesh holds the spec's centreline vertices with two point
attributes: ``fillet_radius`` (centreline bend radius, m) and
``fillet_count`` (segments per bend, from the level of detail).
"""

from __future__ import annotations

import math

from .builder import Tree, get_or_create, group_io, set_menu

BAR_GROUP = "RebarSynth Bar v1"  # bump the version when the tree changes
RIB_TYPE_INDEX = {"plain": 0, "transverse": 1, "bamboo": 2, "helical": 3}
# Transverse ribs stop short of the two longitudinal ribs, like a crescent rib.
TRANSVERSE_SWEEP = math.radians(150.0)

INPUTS = [
    ("Geometry", "NodeSocketGeometry"),
    ("Diameter", "NodeSocketFloat", 0.016, 0.001, 0.2),
    ("Profile Resolution", "NodeSocketInt", 16, 3, 256),
    ("Ribs", "NodeSocketBool", True),
    ("Rib Type", "NodeSocketInt", 1, 0, 3),
    ("Rib Height", "NodeSocketFloat", 0.0007, 0.0, 0.05),
    ("Rib Spacing", "NodeSocketFloat", 0.011, 0.0005, 1.0),
    ("Rib Angle", "NodeSocketFloat", 60.0, 30.0, 90.0),
    ("Rib Ring Resolution", "NodeSocketInt", 16, 3, 256),
    ("Rib Tube Resolution", "NodeSocketInt", 4, 3, 64),
    ("Material", "NodeSocketMaterial"),
]


def bar_group():
    return get_or_create(BAR_GROUP, "GeometryNodeTree", _build)


def _build(group) -> None:
    group_io(group, INPUTS, [("Geometry", "NodeSocketGeometry")])
    t = Tree(group)
    gi = t.node("NodeGroupInput")
    go = t.node("NodeGroupOutput")
    radius = t.math("MULTIPLY", gi.outputs["Diameter"], 0.5)
    height = gi.outputs["Rib Height"]

    curve = t.node("GeometryNodeMeshToCurve", {"Mesh": gi.outputs["Geometry"]})
    fillet_radius = t.node("GeometryNodeInputNamedAttribute", {"Name": "fillet_radius"}, data_type="FLOAT")
    fillet_count = t.node("GeometryNodeInputNamedAttribute", {"Name": "fillet_count"}, data_type="INT")
    fillet = t.node("GeometryNodeFilletCurve", {"Curve": curve})
    set_menu(fillet, "Mode", "Poly", "mode", "POLY")  # before linking: 4.2 hides Count in Bezier mode
    t.connect(fillet_radius.outputs["Attribute"], fillet.inputs["Radius"])
    t.connect(fillet_count.outputs["Attribute"], fillet.inputs["Count"])
    if "Limit Radius" in fillet.inputs:
        fillet.inputs["Limit Radius"].default_value = False

    profile = t.node("GeometryNodeCurvePrimitiveCircle", {"Resolution": gi.outputs["Profile Resolution"],
                                                          "Radius": radius})
    body = t.node("GeometryNodeCurveToMesh", {"Curve": fillet, "Profile Curve": profile, "Fill Caps": True})

    tube = t.node("GeometryNodeCurvePrimitiveCircle", {"Resolution": gi.outputs["Rib Tube Resolution"],
                                                       "Radius": height})
    rings = _ring_ribs(t, gi, fillet, radius, tube)
    transverse = _transverse_ribs(t, gi, fillet, radius, tube)
    helical = _helical_rib(t, gi, fillet, radius, tube)
    empty = t.node("GeometryNodeJoinGeometry")
    by_type = t.node("GeometryNodeIndexSwitch", {"Index": gi.outputs["Rib Type"]}, data_type="GEOMETRY")
    while len(by_type.index_switch_items) < 4:
        by_type.index_switch_items.new()
    for index, geometry in enumerate((empty, transverse, rings, helical)):
        t.connect(geometry, by_type.inputs[index + 1])
    use_ribs = t.node("GeometryNodeSwitch", {"Switch": gi.outputs["Ribs"], "True": by_type}, input_type="GEOMETRY")

    joined = t.node("GeometryNodeJoinGeometry")
    t.connect(body, joined.inputs[0])
    t.connect(use_ribs, joined.inputs[0])
    material = t.node("GeometryNodeSetMaterial", {"Geometry": joined, "Material": gi.outputs["Material"]})
    smooth = t.node("GeometryNodeSetShadeSmooth", {0: material})  # "Geometry" before 4.3, "Mesh" since
    t.connect(smooth, go.inputs["Geometry"])


def _points_along(t, gi, curve, margin):
    """Rib positions every rib spacing, kept ``margin`` from the ends so no rib overhangs a cap."""
    length = t.node("GeometryNodeCurveLength", {"Curve": curve}).outputs["Length"]
    trim = t.node("GeometryNodeTrimCurve", {"Curve": curve}, mode="LENGTH")
    t.connect(margin, trim.inputs[4])  # Start (length); the factor sockets share its name
    t.connect(t.math("SUBTRACT", length, margin), trim.inputs[5])
    return t.node("GeometryNodeCurveToPoints", {"Curve": trim, "Length": gi.outputs["Rib Spacing"]}, mode="LENGTH")


def _ring_ribs(t, gi, curve, radius, tube):
    """Bamboo: a full ring every rib spacing, normal to the axis (Curve to Points aligns local Z to the tangent)."""
    ring = t.node("GeometryNodeCurvePrimitiveCircle", {"Resolution": gi.outputs["Rib Ring Resolution"],
                                                       "Radius": radius})
    ring_mesh = t.node("GeometryNodeCurveToMesh", {"Curve": ring, "Profile Curve": tube})
    points = _points_along(t, gi, curve, t.math("MULTIPLY", gi.outputs["Rib Height"], 2.0))
    instances = t.node("GeometryNodeInstanceOnPoints", {"Points": points.outputs["Points"], "Instance": ring_mesh,
                                                        "Rotation": points.outputs["Rotation"]})
    return t.node("GeometryNodeRealizeInstances", {"Geometry": instances})


def _transverse_ribs(t, gi, curve, radius, tube):
    """Two half ribs per spacing, tilted in opposite senses (ASTM A615: they reverse on the two sides), plus two longitudinal ribs."""
    tilt = t.math("RADIANS", t.math("SUBTRACT", 90.0, gi.outputs["Rib Angle"]))
    halves = []
    for side, sign in ((0.0, 1.0), (math.pi, -1.0)):
        arc = t.node("GeometryNodeCurveArc", {"Resolution": gi.outputs["Rib Ring Resolution"], "Radius": radius,
                                              "Start Angle": side + (math.pi - TRANSVERSE_SWEEP) / 2,
                                              "Sweep Angle": TRANSVERSE_SWEEP}, mode="RADIUS")
        mesh = t.node("GeometryNodeCurveToMesh", {"Curve": arc.outputs["Curve"], "Profile Curve": tube})
        # The arc is centred on local +Y (or -Y); tilting about local Y leans it along the axis.
        rotation = t.node("ShaderNodeCombineXYZ", {"Y": t.math("MULTIPLY", tilt, sign)})
        euler = t.node("FunctionNodeEulerToRotation", {"Euler": rotation})
        halves.append(t.node("GeometryNodeTransform", {"Geometry": mesh, "Rotation": euler}))
    rib_pair = t.node("GeometryNodeJoinGeometry")
    for half in halves:
        t.connect(half, rib_pair.inputs[0])
    # A rib tilted by tau leans r*sin(tau) along the axis.
    margin = t.math("ADD", t.math("MULTIPLY", radius, t.math("SINE", tilt)),
                    t.math("MULTIPLY", gi.outputs["Rib Height"], 2.0))
    points = _points_along(t, gi, curve, margin)
    instances = t.node("GeometryNodeInstanceOnPoints", {"Points": points.outputs["Points"], "Instance": rib_pair,
                                                        "Rotation": points.outputs["Rotation"]})
    realized = t.node("GeometryNodeRealizeInstances", {"Geometry": instances})
    joined = t.node("GeometryNodeJoinGeometry")
    t.connect(realized, joined.inputs[0])
    normal = t.node("GeometryNodeInputNormal")
    for sign in (1.0, -1.0):
        # Curve to Points maps local X to the curve normal: the arcs above leave gaps at +-X.
        offset = t.vmath("SCALE", normal.outputs["Normal"], scale=t.math("MULTIPLY", radius, sign))
        shifted = t.node("GeometryNodeSetPosition", {"Geometry": curve, "Offset": offset})
        t.connect(t.node("GeometryNodeCurveToMesh", {"Curve": shifted, "Profile Curve": tube}), joined.inputs[0])
    return joined


def _helical_rib(t, gi, curve, radius, tube):
    """A thread: the centreline offset by the radius, turning once per rib spacing (the pitch)."""
    step = t.math("DIVIDE", gi.outputs["Rib Spacing"], gi.outputs["Rib Ring Resolution"])
    dense = t.node("GeometryNodeResampleCurve", {"Curve": curve})
    set_menu(dense, "Mode", "Length", "mode", "LENGTH")
    t.connect(step, dense.inputs["Length"])
    along = t.node("GeometryNodeSplineParameter").outputs["Length"]
    phase = t.math("MULTIPLY", t.math("DIVIDE", along, gi.outputs["Rib Spacing"]), 2 * math.pi)
    normal = t.node("GeometryNodeInputNormal").outputs["Normal"]
    tangent = t.node("GeometryNodeInputTangent").outputs["Tangent"]
    binormal = t.vmath("CROSS_PRODUCT", tangent, normal)
    around = t.vmath("ADD", t.vmath("SCALE", normal, scale=t.math("COSINE", phase)),
                     t.vmath("SCALE", binormal, scale=t.math("SINE", phase)))
    offset = t.vmath("SCALE", around, scale=radius)
    thread = t.node("GeometryNodeSetPosition", {"Geometry": dense, "Offset": offset})
    return t.node("GeometryNodeCurveToMesh", {"Curve": thread, "Profile Curve": tube})
