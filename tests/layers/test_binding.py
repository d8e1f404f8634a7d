"""Reading ``.mhclo``/``.proxy`` binding files: every key a published file uses, both vertex-line forms,
hidden-vertex ranges, and one-line errors that name the file and the line."""

from __future__ import annotations

import numpy as np
import pytest

from morph.errors import BindingFileError
from morph.layers import read_binding, read_layer_mesh

HEADER = """# This is a clothes file for MakeHuman
# license CC0
uuid 1234-abcd
basemesh hm08
tag MakeHuman™
tag Casual
name shirt
obj_file shirt.obj
x_scale 0 1 2.0000
z_scale 0 2 4.0000
y_scale 1 3 0.5000
z_depth 42
"""

VERTS = """verts 0
material shirt.mhmat
 0  1  2 0.50000 0.25000 0.25000 0.10000 -0.20000 0.30000
tag Male
3
"""


def _write(tmp_path, text: str, name: str = "shirt.mhclo"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_every_header_key_and_both_vertex_forms(tmp_path):
    binding = read_binding(_write(tmp_path, HEADER + VERTS + "delete_verts\n4 - 7 9\n12 - 13\n"))
    assert (binding.basemesh, binding.name, binding.uuid, binding.z_depth) == ("hm08", "shirt", "1234-abcd", 42)
    assert binding.tags == ("MakeHuman™", "Casual", "Male")  # a tag inside the verts section is still a tag
    assert binding.obj_file == tmp_path / "shirt.obj" and binding.material == tmp_path / "shirt.mhmat"
    assert binding.license == "CC0"
    x, y, z = binding.scales
    assert (x.first, x.second, x.distance) == (0, 1, 2.0) and (y.first, y.second, y.distance) == (1, 3, 0.5)
    assert (z.first, z.second, z.distance) == (0, 2, 4.0)
    assert binding.num_vertices == 2
    np.testing.assert_array_equal(binding.indices, [[0, 1, 2], [3, 3, 3]])
    np.testing.assert_allclose(binding.weights, [[0.5, 0.25, 0.25], [1, 0, 0]])
    np.testing.assert_allclose(binding.offsets, [[0.1, -0.2, 0.3], [0, 0, 0]])
    np.testing.assert_array_equal(binding.delete_vertices, [4, 5, 6, 7, 9, 12, 13])
    assert binding.max_template_index == 13


def test_missing_optional_keys_take_mpfb2_defaults(tmp_path):
    binding = read_binding(_write(tmp_path, "basemesh hm08\nverts 0\n5\n", "bare.proxy"))
    assert binding.scales == (None, None, None) and binding.z_depth == 50 and binding.obj_file is None
    assert binding.delete_vertices.size == 0 and binding.name == ""


@pytest.mark.parametrize("bad_line, says", [
    ("0 1 2 0.5 0.5 0.1 0.2 0.3", "has 8 values"),
    ("0 1 x 0.5 0.25 0.25 0 0 0", "vertex index 'x' is not an integer"),
    ("0 1 2 0.5 nan 0.25 0 0 0", "is not finite"),
    ("0 1 2 0.5 0.25 heavy 0 0 0", "weight 'heavy' is not a number"),
])
def test_a_malformed_vertex_line_is_named_by_file_and_line(tmp_path, bad_line, says):
    path = _write(tmp_path, HEADER + "verts 0\n0 1 2 0.5 0.25 0.25 0 0 0\n" + bad_line + "\n")
    with pytest.raises(BindingFileError) as error:
        read_binding(path)
    message = str(error.value)
    assert f"{path}, line {HEADER.count(chr(10)) + 3}:" in message and says in message, message


@pytest.mark.parametrize("text, says", [
    ("name x\nverts 0\n1\n", "no 'basemesh' line"),
    ("basemesh hm08\nname x\n", "no 'verts 0' section"),
    ("basemesh hm08\nwobble 3\nverts 0\n1\n", "unknown keyword 'wobble'"),
    ("basemesh hm08\nx_scale 1 2\nverts 0\n1\n", "x_scale needs two vertex indices and a distance"),
    ("basemesh hm08\nx_scale 1 2 0\nverts 0\n1\n", "must be positive"),
    ("basemesh hm08\nverts 0\n1\ndelete_verts\n9 - 3\n", "runs backwards"),
    ("basemesh hm08\nverts 0\n1\ndelete_verts\n3 -\n", "has no end"),
])
def test_malformed_headers_and_ranges(tmp_path, text, says):
    with pytest.raises(BindingFileError, match=says):
        read_binding(_write(tmp_path, text))


def test_an_unreadable_file_is_one_error(tmp_path):
    with pytest.raises(BindingFileError, match="cannot read binding file"):
        read_binding(tmp_path / "missing.mhclo")


def test_a_file_read_again_is_the_same_binding_and_a_rewritten_one_is_read_anew(tmp_path):
    """Parsed once per content (the LOD and wear checks list the catalogue on every write): a second read
    returns an equal binding of its own, and the file rewritten at once (same size, the same time stamp
    on a coarse clock) reads as its new text."""
    path = _write(tmp_path, HEADER + VERTS)
    first, again = read_binding(path), read_binding(path)
    assert again is not first and again.indices is not first.indices
    np.testing.assert_array_equal(again.indices, first.indices)
    again.offsets[0, 0] = 99.0  # a caller's edit stays its own
    assert read_binding(path).offsets[0, 0] == pytest.approx(0.1)
    path.write_text((HEADER + VERTS).replace("0.10000 -0.20000", "0.70000 -0.20000"), encoding="utf-8")
    assert read_binding(path).offsets[0, 0] == pytest.approx(0.7)
    path.write_text("basemesh hm08\nverts 0\nx\n", encoding="utf-8")  # and an error is raised each time
    for _ in range(2):
        with pytest.raises(BindingFileError, match="line 3"):
            read_binding(path)


def test_the_layer_mesh_keeps_quads_and_uvs_and_must_match_the_binding(tmp_path):
    binding_path = _write(tmp_path, HEADER + VERTS)
    (tmp_path / "shirt.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n")
    with pytest.raises(BindingFileError, match="has 4 vertices but .* binds 2"):
        read_layer_mesh(read_binding(binding_path))
    two = HEADER + "verts 0\n" + "0\n1\n2\n3\n"
    mesh = read_layer_mesh(read_binding(_write(tmp_path, two)))
    assert mesh.polygon_sizes.tolist() == [4] and mesh.polygon_uvs.tolist() == [0, 1, 2, 3]
    (tmp_path / "shirt.obj").unlink()
    with pytest.raises(BindingFileError, match="which is not beside it"):
        read_layer_mesh(read_binding(_write(tmp_path, two)))
