"""A layer's own mesh (the ``obj_file`` its binding names): quads, per-corner UVs, vertex order as written.

The binding's vertex lines are in this file's vertex order, so the mesh is read with morph's OBJ
reader (:mod:`morph.io.obj`, which keeps quads and UV indices) and checked against the binding's count.
"""

from __future__ import annotations

from ..errors import BindingFileError
from ..io.obj import ObjMesh, read_obj
from .binding import Binding
from .fit import BindingFrame

__all__ = ["read_layer_mesh", "layer_world_vertices"]


def read_layer_mesh(binding: Binding) -> ObjMesh:
    """The layer mesh of ``binding`` in the file's axes and units; its vertex count is the binding's."""
    if binding.obj_file is None:
        raise BindingFileError(f"{binding.path} names no obj_file; add 'obj_file NAME.obj' (the layer's mesh)")
    if not binding.obj_file.is_file():
        raise BindingFileError(f"{binding.path} names obj_file {binding.obj_file.name}, which is not beside it "
                               f"({binding.obj_file} is missing); fetch the asset's folder whole")
    mesh = read_obj(binding.obj_file)
    if mesh.num_vertices != binding.num_vertices:
        raise BindingFileError(f"{binding.obj_file} has {mesh.num_vertices} vertices but {binding.path} binds "
                               f"{binding.num_vertices}; the two files must come from the same asset version")
    return mesh


def layer_world_vertices(mesh: ObjMesh, frame: BindingFrame):
    """[M, 3] float64: the mesh's vertices (as authored) in morph's world, through the binding's frame."""
    return frame.points_to_world(mesh.vertices)
