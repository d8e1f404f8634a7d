"""``morph bench dressing``: bare vs dressed tiny prior in one run, and the bytes its layers add."""

from __future__ import annotations

import json

import torch

from morph.bench import available_suites, run_suites
from morph.bench.dressing import tensor_bytes
from morph.types import MeshTopology


def test_the_dressing_suite_times_bare_and_dressed_side_by_side_and_counts_the_layers_bytes():
    assert "dressing" in available_suites()
    document = run_suites(["dressing"], "cpu", {"quick": True, "body": "false", "repeats": "1", "resolution": "32"})
    json.dumps(document)  # one JSON document, as every suite
    report = document["dressing"]
    assert "error" not in report, report.get("error")
    assert report["resolution"] == 32 and report["views"] == 4 and report["repeats"] == 1
    assert report["body"] == {"skipped": "--option body=false"}
    tiny = report["tiny"]
    assert tiny["wear"] == ["apron", "cap"]
    assert (tiny["body_vertices"], tiny["layer_vertices"]) == (9, 9)
    # the cap hides the roof's 4 triangles; the apron adds 2 and the cap 6 (4 sides, a quad brim)
    assert (tiny["bare_triangles"], tiny["dressed_triangles"]) == (14, 18)
    for stage in ("vertices_fwd_bwd", "render_fwd_bwd"):
        timing = tiny[stage]
        assert timing["bare_ms"] > 0 and timing["dressed_ms"] > 0
        assert timing["ratio"] == round(timing["dressed_ms"] / timing["bare_ms"], 3)
    memory = tiny["memory"]
    # each LayerFit, float32 after dressing: indices int64 [M, 3], weights [M, 3], world offsets [M, 3, 3] per vertex,
    # then first/second int64 [3], gain [3, 3] and fixed_scale [3]; apron M = 4, cap M = 5
    per_vertex, per_layer = 3 * 8 + 3 * 4 + 9 * 4, 3 * 8 + 3 * 8 + 9 * 4 + 3 * 4
    assert memory["layer_fit_bytes"] == (4 + 5) * per_vertex + 2 * per_layer
    assert memory["topology_added_bytes"] == memory["topology_bytes"] - memory["bare_topology_bytes"] > 0
    assert memory["clearance_bytes"] > 0  # the apron, 1 cm in front of the wall, has skin to keep off
    assert memory["tuck_bytes"] > 0  # the skin tuck's tables (the run's default geometry.tuck_skin)
    assert memory["added_bytes"] == (memory["layer_fit_bytes"] + memory["clearance_bytes"] + memory["tuck_bytes"]
                                     + memory["topology_added_bytes"])


def test_tensor_bytes_counts_a_topologys_tensors_and_its_groups():
    from morph.testing.tiny_prior import TinyPrior

    topology: MeshTopology = TinyPrior().topology
    triangles = topology.triangles.numel() * topology.triangles.element_size()
    assert tensor_bytes(topology) > triangles + tensor_bytes(topology.uvs)
    assert tensor_bytes({"a": torch.zeros(3, dtype=torch.float64), "b": [torch.zeros(2, dtype=torch.int8), "x"]}) == 26
