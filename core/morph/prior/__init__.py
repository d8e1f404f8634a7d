"""Linear 3D morphable models: the box activation, the prior file, the builder, ``LinearPrior``."""

from .box import box_activation, box_inverse, z_init
from .build import BASES, build_linear_model, build_prior, project_shapes, reconstruction_error
from .file import FORMAT_VERSION, LinearModel, file_sha256, load_prior, prior_digest, save_prior
from .info import describe_model, describe_prior, prior_info
from .linear import LinearPrior
from ..io.obj import ObjMesh, read_obj, read_obj_vertices
from .polygons import topology_from_polygons, triangulate_polygons
from .progress import ProgressCallback, no_progress, rich_progress
from .shapes import ShapeSet
from .sources import fetch_prior, load_shape_source, shapes_from_obj_folder, shapes_from_sampler

__all__ = ["box_activation", "box_inverse", "z_init", "FORMAT_VERSION", "LinearModel", "file_sha256",
           "load_prior", "save_prior", "prior_digest", "LinearPrior", "BASES", "ShapeSet", "build_linear_model",
           "build_prior", "project_shapes", "reconstruction_error", "describe_model", "describe_prior",
           "prior_info", "ObjMesh", "read_obj", "read_obj_vertices", "topology_from_polygons",
           "triangulate_polygons", "ProgressCallback", "no_progress", "rich_progress", "fetch_prior",
           "load_shape_source", "shapes_from_obj_folder", "shapes_from_sampler"]
