"""File formats, each format's reading and writing side by side (as pytorch3d's and kornia's ``io``).

* :mod:`.obj` — Wavefront OBJ + MTL: :func:`read_obj` (polygons, per-corner UVs, groups, materials as
  written), :func:`read_obj_vertices`, and the inverse :func:`write_obj_mesh` / :func:`write_mtl`;
* :mod:`.gltf` — glTF 2.0: :func:`load_gltf` / :func:`parse_gltf` (any file, buffers checked),
  :func:`read_glb` (a GLB morph wrote, as numpy arrays in morph's frame), :func:`accessor_array`;
* :mod:`.usd` — USD: :func:`import_pxr` (with the install hint), :func:`pxr_error_reason`, and
  :func:`read_usd_parts` (any tool's meshes with their albedo);
* :mod:`.mesh_file` — :func:`load_mesh_file`: any supported mesh file (OBJ, GLB/glTF, PLY, STL, OFF
  through trimesh; USD through :mod:`.usd`) by its suffix, as a morph topology and UDIM textures;
* :mod:`.motion` — :func:`read_motion_file`: a motion file (BVH, glTF, Live Link Face CSV, MPFB2 JSON)
  sniffed and read once, its parsed content handed to the readers of :mod:`morph.animation`.

Assembling an asset into a file (a run's OBJ with one material per UDIM tile, the skinned and animated
GLB, VRM, USD with UsdSkel, FBX through Blender) is :mod:`morph.export`'s work. This package is low in
the layering: it imports only morph's foundation modules (errors, types, frames, atomic, input_paths).
"""

from __future__ import annotations

from ..lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    **{name: "morph.io.obj" for name in ("ObjMesh", "read_obj", "read_obj_vertices", "write_obj_mesh", "write_mtl")},
    **{name: "morph.io.gltf" for name in ("load_gltf", "parse_gltf", "read_glb", "GlbContents", "GlbPrimitive",
                                           "accessor_array", "moves_nodes", "GLTF_SUFFIXES")},
    **{name: "morph.io.usd" for name in ("import_pxr", "pxr_error_reason", "read_usd_parts", "UsdPart",
                                          "USD_SUFFIXES")},
    **{name: "morph.io.mesh_file" for name in ("load_mesh_file", "LoadedMesh", "check_up", "UP_AXES")},
    **{name: "morph.io.motion" for name in ("read_motion_file", "as_motion_file", "MotionFile", "MOTION_FORMATS",
                                             "SKELETAL_FORMATS")},
})
