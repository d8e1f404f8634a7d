"""Linear 3D morphable models: the box activation, the prior file, ``LinearPrior``."""

from .box import box_activation, box_inverse, z_init
from .file import FORMAT_VERSION, LinearModel, file_sha256, load_prior, save_prior
from .linear import LinearPrior

__all__ = ["box_activation", "box_inverse", "z_init", "FORMAT_VERSION", "LinearModel", "file_sha256",
           "load_prior", "save_prior", "LinearPrior"]
