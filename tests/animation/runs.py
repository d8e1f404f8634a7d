"""Run folders of the small body build for the animation tests (written as a run writes them, no optimisation)."""

from __future__ import annotations

from morph.testing.tiny_prior import tiny_textures

__all__ = ["write_body_run"]


def write_body_run(folder, prior, settings: dict, coefficients, shape_keys: int = 2, rest_pose: str = "A"):
    """A complete run folder of ``prior`` (the body built with ``settings``; its config rebuilds the same prior),
    exported in ``rest_pose`` (``export.rest_pose``)."""
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import write_run_outputs

    config = OmegaConf.create({"geometry": {"name": "body", **settings}, "run": {"export_shape_keys": shape_keys},
                               "export": {"rest_pose": rest_pose}})
    return write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, *prior.bounds),
                             tiny_textures(prior.topology, size=64), None, config, None, prior_name="body")
