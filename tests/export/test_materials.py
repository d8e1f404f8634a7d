"""Material channels of a run folder: the ORM texture (occlusion, roughness, metalness) in GLB, USD and MTL.

Built on the tiny prior (no region data: morph's default, MPFB2's skin roughness) and on a
tiny prior that declares regions (``MaterialPrior``), so both paths of
:func:`morph.protocols.material_regions_of` reach the files.
"""

from __future__ import annotations

import numpy as np
import pygltflib
import pytest
import torch
from PIL import Image

from morph.errors import ExportError, InvalidMeshError, TopologyMismatchError
from morph.export import read_png, write_glb
from morph.testing.validators import assert_valid_gltf
from morph.export.usd_check import validate_usd
from morph.protocols import MaterialPrior, material_regions_of
from morph.run.folder import load_run
from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior, tiny_textures, write_tiny_run
from morph.types import DEFAULT_ROUGHNESS, MaterialRegions


class RegionTinyPrior(TinyPrior):
    """The tiny house with a glossy metal roof: region ``roof`` (its four triangles), the rest ``walls``."""

    def material_regions(self) -> MaterialRegions:
        sizes = self.topology.polygon_sizes
        return MaterialRegions(names=("walls", "roof"), roughness=(0.6, 0.2), metalness=(0.0, 1.0),
                               polygon_region=(sizes == 3).long(), source="test")


@pytest.fixture(autouse=True)
def tiny():
    with registered_tiny_prior() as cls:
        yield cls


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return write_tiny_run(tmp_path_factory.mktemp("run") / "run")


def test_every_tile_gets_an_orm_texture_and_its_channels_for_the_mtl(folder):
    prior = TinyPrior()
    for tile in prior.topology.udim_tiles:
        orm = read_png(folder / "textures" / f"orm.{tile}.png")
        albedo = read_png(folder / "textures" / f"albedo.{tile}.png")
        assert orm.shape == albedo.shape  # resolution follows run.texture_resolution, as the albedo
        # the house is convex: nothing of it hides the sky from any point of it
        assert orm[..., 0].min() >= 250
        assert np.all(orm[..., 1] == round(DEFAULT_ROUGHNESS * 255)) and np.all(orm[..., 2] == 0)
        with Image.open(folder / "textures" / f"roughness.{tile}.png") as grey:
            assert grey.mode == "L" and np.array_equal(np.asarray(grey), orm[..., 1])
        with Image.open(folder / "textures" / f"metalness.{tile}.png") as grey:
            assert grey.mode == "L" and np.array_equal(np.asarray(grey), orm[..., 2])
    assert set(load_run(folder).orm) == set(prior.topology.udim_tiles)


def test_the_glb_reads_one_linear_orm_image_for_occlusion_and_metallic_roughness(folder):
    gltf = pygltflib.GLTF2.load_binary(str(folder / "mesh.glb"))
    assert len(gltf.materials) == 2
    for material in gltf.materials:
        pbr = material.pbrMetallicRoughness
        assert material.occlusionTexture.index == pbr.metallicRoughnessTexture.index  # one image, glTF allows it
        assert (pbr.metallicFactor, pbr.roughnessFactor) == (1.0, 1.0)  # the texture's values are the material's
        texture = gltf.textures[pbr.metallicRoughnessTexture.index]
        assert gltf.images[texture.source].name == f"orm.{material.name[5:]}"
        assert pbr.baseColorTexture.index != pbr.metallicRoughnessTexture.index


def test_the_khronos_validator_reports_no_error_with_the_orm_texture(folder):
    report = assert_valid_gltf(folder / "mesh.glb", skip=True)


def test_usd_connects_occlusion_roughness_metallic_to_a_raw_orm_reader_and_validates(folder):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdShade

    path = folder / "mesh.usdc"
    assert validate_usd(path) == []
    stage = Usd.Stage.Open(str(path))
    surfaces = [UsdShade.Shader(p) for p in stage.Traverse() if p.GetName() == "surface"]
    assert len(surfaces) == 2
    for surface in surfaces:
        for name, channel in (("occlusion", "r"), ("roughness", "g"), ("metallic", "b")):
            source, output, _ = surface.GetInput(name).GetConnectedSource()
            reader = UsdShade.Shader(source.GetPrim())
            assert output == channel and reader.GetIdAttr().Get() == "UsdUVTexture"
            assert reader.GetInput("sourceColorSpace").Get() == "raw"  # linear data, not sRGB
            file = reader.GetInput("file").Get().path
            assert file.startswith("./textures/orm.") and (folder / file).is_file()
        albedo = UsdShade.Shader(surface.GetInput("diffuseColor").GetConnectedSource()[0].GetPrim())
        assert albedo.GetInput("sourceColorSpace").Get() == "sRGB"


def test_the_mtl_names_roughness_and_metalness_maps(folder):
    text = (folder / "mesh.mtl").read_text()
    for tile in TinyPrior().topology.udim_tiles:
        block = text.split(f"newmtl udim_{tile}")[1].split("newmtl")[0]
        assert f"map_Pr textures/roughness.{tile}.png" in block and f"map_Pm textures/metalness.{tile}.png" in block
        assert (folder / "textures" / f"roughness.{tile}.png").is_file()


def test_a_prior_with_regions_gets_their_values_per_polygon(tmp_path):
    prior = RegionTinyPrior()
    assert isinstance(prior, MaterialPrior) and not isinstance(TinyPrior(), MaterialPrior)
    folder = write_tiny_run(tmp_path / "run", prior=prior)
    walls, roof = read_png(folder / "textures" / "orm.1001.png"), read_png(folder / "textures" / "orm.1002.png")
    # tile 1001 holds walls and floor, 1002 the roof (the tiny prior's layout)
    assert np.all(walls[..., 1] == round(0.6 * 255)) and np.all(walls[..., 2] == 0)
    assert np.all(roof[..., 1] == round(0.2 * 255)) and np.all(roof[..., 2] == 255)


def test_a_prior_without_the_capability_gets_the_documented_default():
    regions = material_regions_of(TinyPrior())
    assert regions.names == ("skin",) and regions.roughness == (DEFAULT_ROUGHNESS,) and regions.metalness == (0.0,)
    assert regions.polygon_region.shape == (TinyPrior().topology.polygon_sizes.numel(),)


def test_regions_of_the_wrong_length_or_range_are_refused():
    class Wrong(TinyPrior):
        def material_regions(self):
            return MaterialRegions.uniform(3)

    with pytest.raises(TopologyMismatchError, match="3 polygon regions; the topology has 9 polygons"):
        material_regions_of(Wrong())
    with pytest.raises(InvalidMeshError, match="roughness must lie in"):
        MaterialRegions(("a",), (1.5,), (0.0,), torch.zeros(2, dtype=torch.int64))


def test_write_glb_names_a_tile_without_orm_texture(tmp_path):
    prior = TinyPrior()
    textures = tiny_textures(prior.topology)
    with pytest.raises(ExportError, match=r"no ORM texture for UDIM tiles \[1002\]"):
        write_glb(tmp_path / "m.glb", prior.vertices(torch.zeros(1, 4))[0], prior.topology, textures,
                  orm={1001: textures[1001]})
