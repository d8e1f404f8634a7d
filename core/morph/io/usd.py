"""USD files (``.usd``, ``.usda``, ``.usdc``) through Pixar's ``pxr``: importing it with an install hint,
its error text made readable, and any tool's meshes read for ``morph score``.

:func:`import_pxr` and :func:`pxr_error_reason` serve every USD reader and writer of morph (the
exporter :mod:`morph.export.usd` and its check :mod:`morph.export.usd_check` too). Writing a USD file
is asset assembly (UDIM material subsets, UsdSkel skin, blend shapes, animation) and stays in
:mod:`morph.export.usd`.

trimesh does not read USD, so :func:`read_usd_parts` is the USD branch of
:func:`morph.io.mesh_file.load_mesh_file`, with the same result (:class:`~morph.io.mesh_file.LoadedMesh`):

* every visible ``Mesh`` prim, with its world transform, polygons fan-triangulated (winding
  flipped for ``orientation = "leftHanded"``), points at the default time (a skinned mesh at its
  rest shape);
* one UDIM tile per (mesh, material-bind subset) — the faces outside every subset form one more —
  holding the ``UsdUVTexture`` that feeds the bound ``UsdPreviewSurface``'s ``diffuseColor``
  (``<UDIM>`` paths resolved per triangle; a ``UsdTransform2d`` on its st applied), else that
  input's colour, else ``primvars:displayColor``, else grey;
* axes and units from the stage metadata (``upAxis``, ``metersPerUnit``), not from ``up``:
  USD declares them. Points come out in metres, z-up.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InvalidMeshError, MissingDependencyError

__all__ = ["read_usd_parts", "UsdPart", "USD_SUFFIXES", "INSTALL_HINT", "import_pxr", "pxr_error_reason"]

USD_SUFFIXES = (".usdc", ".usda", ".usd")
INSTALL_HINT = "install Pixar's USD Python bindings with `pip install usd-core`"


def pxr_error_reason(exc: BaseException) -> str:
    """The readable part of a pxr error (``Tf.ErrorException``), whose text is a list of C++ call sites
    (``Error in 'pxrInternal…::UsdStage::Open' at line 1287 in file /opt/USD/…/stage.cpp : 'MSG'``):
    the first message that says what is wrong with the file (a parse error with its line), not the
    generic "Failed to open layer" that follows it."""
    import re

    # a message may hold quotes and line breaks: it runs to the quote before the next "Error in" or the end
    messages = [" ".join(m.split()) for m in re.findall(r" : '(.*?)'\s*(?=\n\s*Error in |\Z)", str(exc),
                                                       flags=re.DOTALL) if m.strip()]
    specific = [m for m in messages if not m.startswith("Failed to open layer")]
    text = str(exc).strip()
    reason = (specific or messages or [text.splitlines()[0] if text else type(exc).__name__])[0]
    return reason[:200]


def import_pxr():
    """The ``pxr`` package, or ``MorphError`` with the install hint."""
    try:
        import pxr  # noqa: F401
        from pxr import Usd  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(f"USD export/import needs the `pxr` package ({exc}); {INSTALL_HINT}") from exc
    return pxr


class UsdPart:
    """One sub-mesh: verts [n, 3] metres z-up, faces [f, 3], corner_uvs [f, 3, 2] or None, albedo."""

    def __init__(self, verts, faces, corner_uvs, texture, color, source):
        self.verts, self.faces, self.corner_uvs = verts, faces, corner_uvs
        self.texture, self.color, self.source = texture, color, source  # texture: path (may hold <UDIM>)


def _connected(shader_input):
    """(source shader, output name) feeding ``shader_input``, or (None, None)."""
    from pxr import UsdShade

    if not shader_input or not shader_input.HasConnectedSource():
        return None, None
    source, output, _ = shader_input.GetConnectedSource()
    return UsdShade.Shader(source.GetPrim()), output


def _albedo(material, folder: Path):
    """(texture path or None, uv transform (scale, translation) or None, colour [3] or None)."""
    from pxr import UsdShade

    if not material:
        return None, None, None
    surface = material.ComputeSurfaceSource()[0]
    if not surface:
        return None, None, None
    diffuse = UsdShade.Shader(surface.GetPrim()).GetInput("diffuseColor")
    texture, _ = _connected(diffuse)
    if texture and texture.GetIdAttr().Get() == "UsdUVTexture":
        asset = texture.GetInput("file").Get()
        if asset is not None and asset.path:
            path = asset.resolvedPath or str(folder / asset.path)
            placement, _ = _connected(texture.GetInput("st"))
            transform = None
            if placement and placement.GetIdAttr().Get() == "UsdTransform2d":
                scale, shift = placement.GetInput("scale"), placement.GetInput("translation")
                transform = (np.array(scale.Get() if scale and scale.Get() is not None else (1, 1), dtype=np.float64),
                             np.array(shift.Get() if shift and shift.Get() is not None else (0, 0), dtype=np.float64))
            return path, transform, None
    value = diffuse.Get() if diffuse else None
    return None, None, (None if value is None else np.array(value, dtype=np.float64)[:3])


def _corner_uvs(mesh, corners: int) -> np.ndarray | None:
    """[C, 2] st per polygon corner, or None (no st, or constant/uniform)."""
    from pxr import UsdGeom

    primvar = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    if not primvar or not primvar.HasValue():
        return None
    values = np.array(primvar.ComputeFlattened(), dtype=np.float64).reshape(-1, 2)
    interpolation = primvar.GetInterpolation()
    if interpolation == UsdGeom.Tokens.faceVarying and len(values) == corners:
        return values
    if interpolation in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying):
        return values[np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)]
    return None


def _display_color(mesh):
    colors = mesh.GetDisplayColorPrimvar()
    value = colors.Get() if colors else None
    return None if not value else np.array(value[0], dtype=np.float64)


def _mesh_parts(mesh, world: np.ndarray, to_metres: float, z_up: bool, folder: Path) -> list[UsdPart]:
    from pxr import UsdGeom, UsdShade

    points = mesh.GetPointsAttr().Get()
    counts = np.array(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
    indices = np.array(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
    if points is None or len(counts) == 0:
        return []
    verts = np.array(points, dtype=np.float64)
    verts = (np.concatenate([verts, np.ones((len(verts), 1))], axis=1) @ world)[:, :3] * to_metres
    if not z_up:  # y-up, front +z -> morph z-up, front −y
        verts = np.stack([verts[:, 0], -verts[:, 2], verts[:, 1]], axis=1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    polygon, first, second = [], [], []
    for k in range(1, int(counts.max()) - 1):  # fan: corners (0, k, k+1) of every polygon with > k+1 corners
        having = np.nonzero(counts > k + 1)[0]
        polygon.append(having), first.append(starts[having] + k), second.append(starts[having] + k + 1)
    polygon, first, second = (np.concatenate(a) for a in (polygon, first, second))
    corners = np.stack([starts[polygon], first, second], axis=1)  # [F, 3] corner indices
    if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
        corners = corners[:, [0, 2, 1]]
    uvs = _corner_uvs(mesh, len(indices))
    binding = UsdShade.MaterialBindingAPI(mesh.GetPrim())
    groups, covered = [], np.zeros(len(counts), dtype=bool)
    for subset in binding.GetMaterialBindSubsets():
        faces = np.array(subset.GetIndicesAttr().Get() or [], dtype=np.int64)
        faces = faces[(faces >= 0) & (faces < len(counts))]
        covered[faces] = True
        groups.append((faces, UsdShade.MaterialBindingAPI(subset.GetPrim()).ComputeBoundMaterial()[0]))
    if not covered.all():
        groups.append((np.nonzero(~covered)[0], binding.ComputeBoundMaterial()[0]))
    parts = []
    for faces, material in groups:
        chosen = corners[np.isin(polygon, faces)]
        if len(chosen) == 0:
            continue
        texture, transform, color = _albedo(material, folder)
        corner_uvs = None if uvs is None else uvs[chosen]
        if corner_uvs is not None and transform is not None:
            corner_uvs = corner_uvs * transform[0] + transform[1]
        source = "texture" if texture and corner_uvs is not None else "material colour" if color is not None else "grey"
        if source == "grey" and _display_color(mesh) is not None:
            color, source = _display_color(mesh), "display colour"
        parts.append(UsdPart(verts, indices[chosen], corner_uvs, texture if source == "texture" else None,
                             color, source))
    return parts


def read_usd_parts(path: str | Path) -> list[UsdPart]:
    """Every visible mesh of a USD file as :class:`UsdPart`; ``InvalidMeshError`` when unusable."""
    import_pxr()
    from pxr import Usd, UsdGeom

    path = Path(path)
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:  # noqa: BLE001 - pxr raises Tf.ErrorException, whose text is its C++ call stack
        stage, reason = None, f" ({pxr_error_reason(exc)})"
    else:
        reason = ""
    if stage is None:
        raise InvalidMeshError(f"cannot read {path} as USD{reason}: the file is damaged or not USD "
                               f"({path.stat().st_size} bytes); export it again, or score an OBJ/GLB export of it")
    z_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    to_metres = float(UsdGeom.GetStageMetersPerUnit(stage))
    folder = Path(os.path.dirname(stage.GetRootLayer().realPath or str(path)))
    cache = UsdGeom.XformCache()
    parts = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        if mesh.ComputeVisibility() == UsdGeom.Tokens.invisible or mesh.ComputePurpose() in ("guide", "proxy"):
            continue
        world = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        parts += _mesh_parts(mesh, world, to_metres, z_up, folder)
    return parts
