"""Do baked textures hold at a distance? Count seam samples that read background at a mip level.

The check a renderer would make, done two ways on one tile's triangles and texture:

* :func:`background_reads` (torch): build the mip chain of the texture's coverage mask (1 =
  island or gutter texel, 0 = background) by 2 × 2 box filtering, as ``glGenerateMipmap`` does,
  and sample it bilinearly (clamp to edge, the GLB's sampler) at level ``level`` at points just
  inside every triangle along every island edge — the UV seams (edges whose two sides have
  different UVs) and the mesh's open borders. A sample whose mask value is below 1 blends some
  background into the colour there.
* :func:`gl_background_reads` (OpenGL through moderngl, EGL headless): the same mask as a
  texture whose mips the driver generates, the triangles drawn in UV space, ``textureLod(mask,
  uv, level)`` at every covered pixel; counts the pixels reading below 1 and those whose albedo
  sample (``textureLod(albedo, uv, level)``) equals the background colour.

Frames: ``texcoords`` [n, 2] are glTF's (s to the right, t down: image row = t · H, as a GLB
stores them); ``triangles`` [f, 3] index them. The coverage mask of a PNG is recovered from its
colours (:func:`background_mask`): the bake fills everything past the gutter with one flat colour.
That needs a texture with some variation: where the islands themselves are that one colour (an
untrained field bakes to nearly flat grey) island and background cannot be told apart by colour —
nor seen apart on screen — and the check says so instead of counting.

Run it on a run folder's GLB: ``python -m morph.export.seams runs/NAME/mesh.glb [--level 4]``.
"""

from __future__ import annotations

import argparse
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from ..errors import InvalidMeshError
from ..types import MeshTopology

__all__ = ["TileSeams", "SeamReport", "tiles_of_topology", "tiles_of_glb", "background_mask", "mip_chain",
           "seam_points", "background_reads", "gl_context", "gl_background_reads", "main"]


@dataclass(frozen=True)
class TileSeams:
    """One UDIM tile: texcoords [n, 2] (glTF frame), triangles [f, 3], image [H, W, 3] uint8, mask [H, W] bool."""

    tile: int
    texcoords: np.ndarray
    triangles: np.ndarray
    image: np.ndarray
    mask: np.ndarray


@dataclass(frozen=True)
class SeamReport:
    """``background``: samples (or pixels) reading background at ``level``, of ``samples``."""

    tile: int
    level: int
    background: int
    samples: int
    background_colour: int = 0  # GL only: pixels whose albedo sample equals the background colour

    @property
    def share(self) -> float:
        return self.background / max(self.samples, 1)

    def line(self, what: str) -> str:
        extra = f", {self.background_colour} of the background colour" if what.startswith("GL") else ""
        return (f"tile {self.tile}, mip level {self.level} ({what}): {self.background} of {self.samples} "
                f"read background ({100 * self.share:.2f}%){extra}")


def tiles_of_topology(topology: MeshTopology, textures: dict[int, np.ndarray],
                      masks: dict[int, np.ndarray] | None = None) -> list[TileSeams]:
    """Per tile of a baked topology (``bake_textures_with_masks``); masks default to :func:`background_mask`."""
    uvs = topology.uvs.detach().cpu().double().numpy()
    triangle_uvs = topology.triangle_uvs.cpu().numpy()
    centre = uvs[triangle_uvs].mean(axis=1)
    tile_of = 1001 + np.floor(centre[:, 0]).astype(int) + 10 * np.floor(centre[:, 1]).astype(int)
    tiles = []
    for tile, image in sorted(textures.items()):
        u0, v0 = (tile - 1001) % 10, (tile - 1001) // 10
        texcoords = np.stack([uvs[:, 0] - u0, 1.0 - (uvs[:, 1] - v0)], axis=1)
        mask = masks[tile] if masks is not None else background_mask(image)
        tiles.append(TileSeams(tile, texcoords, triangle_uvs[tile_of == tile], np.asarray(image), np.asarray(mask)))
    return tiles


def tiles_of_glb(path: str | Path) -> list[TileSeams]:
    """Per textured primitive of a GLB (morph writes one per UDIM tile), masks from the PNG colours."""
    from PIL import Image

    from ..io.gltf import read_glb

    tiles = []
    for number, primitive in enumerate(read_glb(path).primitives):
        if primitive.base_color_png is None:
            continue
        image = np.asarray(Image.open(io.BytesIO(primitive.base_color_png)).convert("RGB"))
        digits = "".join(ch for ch in primitive.material if ch.isdigit())
        tile = int(digits[-4:]) if len(digits) >= 4 else 1001 + number
        tiles.append(TileSeams(tile, np.asarray(primitive.uvs, np.float64), np.asarray(primitive.triangles),
                               image, background_mask(image)))
    return tiles


def background_mask(image: np.ndarray) -> np.ndarray:
    """[H, W] bool, True where a baked [H, W, 3] uint8 image is island or gutter, False on its flat background.

    The background is the image's most frequent colour where it forms areas of 3 × 3 texels or more
    (a morphological opening), so an island texel that happens to have that colour does not count.
    """
    flat = image.reshape(-1, image.shape[-1]).astype(np.int64)
    keys = (flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]
    values, counts = np.unique(keys, return_counts=True)
    same = torch.from_numpy((keys == values[np.argmax(counts)]).reshape(image.shape[:2]))[None, None].float()
    eroded = -torch.nn.functional.max_pool2d(-same, 3, stride=1, padding=1)  # a 3 × 3 min filter
    opened = torch.nn.functional.max_pool2d(eroded, 3, stride=1, padding=1)[0, 0] > 0
    return ~opened.numpy()


def mip_chain(image: torch.Tensor, levels: int) -> list[torch.Tensor]:
    """[C, H, W] float -> levels 0..``levels``, each a 2 × 2 box average of the one before (odd sizes round down)."""
    chain = [image]
    for _ in range(levels):
        if min(chain[-1].shape[-2:]) < 2:
            break
        chain.append(torch.nn.functional.avg_pool2d(chain[-1][None], 2)[0])
    return chain


def seam_points(texcoords: np.ndarray, triangles: np.ndarray, per_edge: int = 8) -> np.ndarray:
    """[P, 2] points (glTF frame) just inside every triangle along every edge used by one triangle only.

    Edges are keyed by texcoord index, so a seam — one 3D edge with other UVs on its other side —
    is two such edges, one per island. Per edge: its two ends and ``per_edge`` points between,
    each moved 0.1 % of the way toward the triangle's centroid so it lies inside that triangle.
    """
    if len(triangles) == 0:
        return np.zeros((0, 2))
    corners = np.stack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]], axis=1)  # [f, 3, 2]
    ordered = np.sort(corners, axis=2).reshape(-1, 2)
    _, inverse, counts = np.unique(ordered, axis=0, return_inverse=True, return_counts=True)
    border = counts[inverse.reshape(-1)] == 1
    edges = corners.reshape(-1, 2)[border]
    centroid = np.repeat(texcoords[triangles].mean(axis=1), 3, axis=0)[border]
    t = np.concatenate([[0.0, 1.0], (np.arange(per_edge) + 0.5) / per_edge])
    start, end = texcoords[edges[:, 0]], texcoords[edges[:, 1]]
    points = start[:, None] + t[None, :, None] * (end - start)[:, None]
    points = points + 1e-3 * (centroid[:, None] - points)
    return points.reshape(-1, 2)


def _sample(level_image: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Bilinear, clamp to edge: [C, h, w] at [P, 2] glTF texcoords -> [P, C]."""
    grid = (2 * points - 1)[None, None].to(level_image.dtype)  # s -> x, t -> y (row 0 at t = 0)
    sampled = torch.nn.functional.grid_sample(level_image[None], grid, mode="bilinear", padding_mode="border",
                                              align_corners=False)
    return sampled[0, :, 0].T


def background_reads(tiles: Sequence[TileSeams], level: int = 4) -> list[SeamReport]:
    """Per tile: seam samples whose bilinear mask value at mip ``level`` is below 1."""
    reports = []
    for tile in tiles:
        points = torch.from_numpy(seam_points(tile.texcoords, tile.triangles))
        chain = mip_chain(torch.from_numpy(tile.mask.astype(np.float64))[None], level)
        if len(chain) <= level:
            raise InvalidMeshError(f"tile {tile.tile}'s texture ({tile.mask.shape[1]} × {tile.mask.shape[0]}) "
                                   f"has no mip level {level}; check a lower --level")
        values = _sample(chain[level], points)[:, 0] if len(points) else torch.zeros(0, dtype=torch.float64)
        reports.append(SeamReport(tile.tile, level, int((values < 1 - 1e-9).sum()), len(points)))
    return reports


_GL_VERTEX = """
#version 330
in vec2 texcoord;
out vec2 uv;
void main() { uv = texcoord; gl_Position = vec4(2.0 * texcoord - 1.0, 0.0, 1.0); }
"""
_GL_FRAGMENT = """
#version 330
uniform sampler2D albedo;
uniform sampler2D coverage;
uniform float level;
in vec2 uv;
out vec4 colour;
void main() { colour = vec4(textureLod(albedo, uv, level).rgb, textureLod(coverage, uv, level).r); }
"""


def gl_context():
    """A standalone moderngl context through EGL (headless), made after loading triton if it is installed.

    Mesa's llvmpipe and triton each carry an LLVM: loading triton once an llvmpipe context exists
    crashes the process (see ``morph_renderers.gl_raster``), and torch loads triton lazily.
    """
    from importlib.util import find_spec

    import moderngl

    if find_spec("triton") is not None:
        import triton  # noqa: F401
    return moderngl.create_standalone_context(require=330, backend="egl")


def gl_background_reads(tiles: Sequence[TileSeams], level: int = 4, ctx=None) -> list[SeamReport]:
    """Per tile: pixels of the triangles drawn in UV space whose ``textureLod(…, level)`` reads background.

    Mips are the driver's (``glGenerateMipmap``); filters LINEAR_MIPMAP_LINEAR / LINEAR, clamp to
    edge, as the GLB's sampler. ``ctx``: a moderngl context (default: :func:`gl_context`).
    """
    import moderngl

    if ctx is None:
        ctx = gl_context()
    program = ctx.program(vertex_shader=_GL_VERTEX, fragment_shader=_GL_FRAGMENT)
    reports = []
    for tile in tiles:
        height, width = tile.mask.shape
        textures = []
        for unit, (data, components) in enumerate([(np.ascontiguousarray(tile.image[..., :3]), 3),
                                                   ((tile.mask * 255).astype(np.uint8), 1)]):
            texture = ctx.texture((width, height), components, data.tobytes(), alignment=1)
            texture.build_mipmaps()
            texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            texture.repeat_x = texture.repeat_y = False
            texture.use(unit)
            textures.append(texture)
        program["albedo"], program["coverage"], program["level"] = 0, 1, float(level)
        target = ctx.texture((width, height), 4, dtype="f4")
        frame = ctx.framebuffer(color_attachments=[target])
        vbo = ctx.buffer(np.asarray(tile.texcoords, np.float32).tobytes())
        ibo = ctx.buffer(np.asarray(tile.triangles, np.int32).tobytes())
        vao = ctx.vertex_array(program, [(vbo, "2f", "texcoord")], index_buffer=ibo, index_element_size=4)
        frame.use()
        frame.clear(0.0, 0.0, 0.0, -1.0)  # alpha −1: no triangle drawn here
        vao.render(moderngl.TRIANGLES)
        pixels = np.frombuffer(frame.read(components=4, dtype="f4"), np.float32).reshape(height, width, 4)
        covered = pixels[..., 3] >= 0
        background = background_colour(tile) / 255.0
        same_colour = covered & (np.abs(pixels[..., :3] - background).max(axis=-1) < 0.5 / 255)
        reports.append(SeamReport(tile.tile, level, int((covered & (pixels[..., 3] < 1 - 0.5 / 255)).sum()),
                                  int(covered.sum()), int(same_colour.sum())))
        for resource in (vao, ibo, vbo, frame, target, *textures):
            resource.release()
    program.release()
    return reports


def background_colour(tile: TileSeams) -> np.ndarray:
    """[3] the tile's background colour (uint8 values), or −1000s (matches nothing) if it has none."""
    outside = ~tile.mask
    return tile.image[outside][0, :3].astype(np.float64) if outside.any() else np.full(3, -1000.0)


def _distinct_colours(image: np.ndarray) -> int:
    flat = image.reshape(-1, image.shape[-1])[:, :3].astype(np.int64)
    return len(np.unique((flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]))


def main(argv: Sequence[str] | None = None) -> int:
    """Print, per tile of a GLB, the seam samples (and with OpenGL the pixels) reading background."""
    parser = argparse.ArgumentParser(prog="python -m morph.export.seams", description=main.__doc__)
    parser.add_argument("glb", type=Path, help="a GLB morph wrote, e.g. runs/NAME/mesh.glb")
    parser.add_argument("--level", type=int, default=4, help="mip level to sample (default 4)")
    parser.add_argument("--no-gl", action="store_true", help="skip the OpenGL render (torch check only)")
    args = parser.parse_args(argv)
    tiles = tiles_of_glb(args.glb)
    flat = [tile.tile for tile in tiles if _distinct_colours(tile.image) < 16]
    if flat:
        print(f"tiles {flat} are (nearly) one colour: the background cannot be told from the islands by "
              f"colour (nor seen apart); not counted")
        tiles = [tile for tile in tiles if tile.tile not in flat]
    total = 0
    for report in background_reads(tiles, args.level):
        print(report.line("seam samples, box-filtered mips"))
        total += report.background
    if not args.no_gl and tiles:
        try:
            gl_reports = gl_background_reads(tiles, args.level)
        except Exception as error:  # glcontext raises bare Exceptions where EGL or GL is missing
            print(f"OpenGL render skipped: {error}")
        else:
            for report in gl_reports:
                print(report.line("GL textureLod, pixels of the triangles"))
                total += report.background
    return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(main())
