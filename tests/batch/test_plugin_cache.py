"""A worker's plugin cache: one build per distinct section config, reused across rows."""

from __future__ import annotations

from omegaconf import OmegaConf

from morph.batch.plugin_cache import PluginCache


def _config(*dotlist: str):
    """The plugin sections of a row's config (the example prior and the torch renderer)."""
    return OmegaConf.merge(OmegaConf.create({"geometry": {"name": "example", "rings": 4, "segments": 6},
                                             "renderer": {"name": "torch"}, "run": {}}),
                           OmegaConf.from_dotlist(list(dotlist)))


def test_the_same_section_config_gives_the_same_instance_across_rows():
    cache = PluginCache()
    first = cache(_config("run.prompt='a knight'", "run.seed=1"), "geometry")
    again = cache(_config("run.prompt='a horse'", "run.seed=2"), "geometry")  # other rows, same geometry
    assert again is first and cache.built == 1
    assert first.topology.num_vertices == 20  # built from the section's own settings


def test_a_row_with_other_section_settings_gets_a_new_instance_that_replaces_the_old():
    cache = PluginCache()
    small = cache(_config(), "geometry")
    large = cache(_config("geometry.rings=6"), "geometry")
    assert large is not small and large.topology.num_vertices > small.topology.num_vertices
    assert cache(_config("geometry.rings=6"), "geometry") is large
    assert cache(_config(), "geometry") is not small  # only one instance per section is kept
    assert cache.built == 3
    renderer = cache(_config(), "renderer")
    assert "renderer" in cache and cache.built == 4 and cache(_config(), "renderer") is renderer
