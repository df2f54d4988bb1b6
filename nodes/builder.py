"""A small builder that keeps node trees readable in code: one line per node.

Inputs are given by name or index; a socket or node links, anything else sets
the default value.  Only non-default values are written.
"""

from __future__ import annotations

import bpy


class Tree:
    def __init__(self, tree: bpy.types.NodeTree):
        self.tree = tree

    def node(self, bl_idname: str, inputs: dict | None = None, **props) -> bpy.types.Node:
        node = self.tree.nodes.new(bl_idname)
        for name, value in props.items():
            setattr(node, name, value)
        for key, value in (inputs or {}).items():
            self.connect(value, node.inputs[key])
        return node

    def connect(self, value, socket: bpy.types.NodeSocket) -> None:
        if isinstance(value, bpy.types.Node):
            value = value.outputs[0]
        if isinstance(value, bpy.types.NodeSocket):
            self.tree.links.new(value, socket)
        else:
            socket.default_value = value

    def math(self, operation: str, a, b=None, c=None) -> bpy.types.NodeSocket:
        inputs = {0: a} | ({1: b} if b is not None else {}) | ({2: c} if c is not None else {})
        idname = "ShaderNodeMath"
        return self.node(idname, inputs, operation=operation).outputs[0]

    def mix(self, factor, a, b, data_type: str = "RGBA", blend_type: str = "MIX") -> bpy.types.NodeSocket:
        """Shader Mix node; its sockets share names across types, so pick them by identifier."""
        node = self.tree.nodes.new("ShaderNodeMix")
        node.data_type = data_type
        if data_type == "RGBA":
            node.blend_type = blend_type
        suffix = {"RGBA": "Color", "FLOAT": "Float", "VECTOR": "Vector"}[data_type]
        by_id = {s.identifier: s for s in node.inputs}
        self.connect(factor, by_id["Factor_Float"])
        self.connect(a, by_id[f"A_{suffix}"])
        self.connect(b, by_id[f"B_{suffix}"])
        return next(s for s in node.outputs if s.identifier == f"Result_{suffix}")

    def vmath(self, operation: str, a, b=None, *, scale=None) -> bpy.types.NodeSocket:
        node = self.node("ShaderNodeVectorMath", {0: a} | ({1: b} if b is not None else {}), operation=operation)
        if scale is not None:
            self.connect(scale, node.inputs["Scale"])
        return node.outputs["Value" if operation in ("DOT_PRODUCT", "LENGTH", "DISTANCE") else "Vector"]


def set_menu(node: bpy.types.Node, socket_name: str, value_5x: str, prop_4x: str, value_4x: str) -> None:
    """Blender 4.3+ turned some node enums into menu inputs; 4.2 keeps them as properties."""
    if socket_name in node.inputs and node.inputs[socket_name].bl_idname == "NodeSocketMenu":
        node.inputs[socket_name].default_value = value_5x
    else:
        setattr(node, prop_4x, value_4x)


def group_io(group: bpy.types.NodeTree, inputs: list[tuple], outputs: list[tuple]) -> None:
    """Declare a group's sockets: (name, socket type, default, min, max) tuples."""
    for spec in inputs:
        name, socket_type, *rest = spec
        socket = group.interface.new_socket(name, in_out="INPUT", socket_type=socket_type)
        if rest:
            socket.default_value = rest[0]
        if len(rest) >= 3:
            socket.min_value, socket.max_value = rest[1], rest[2]
    for name, socket_type in outputs:
        group.interface.new_socket(name, in_out="OUTPUT", socket_type=socket_type)


def get_or_create(name: str, tree_type: str, build) -> bpy.types.NodeTree:
    """The versioned group ``name``, built once; bump the version in the name when ``build`` changes."""
    group = bpy.data.node_groups.get(name)
    if group is None:
        group = bpy.data.node_groups.new(name, tree_type)
        build(group)
    return group
