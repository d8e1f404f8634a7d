"""morph-ictface: the ICT FaceKit face prior (``ictface``) for morph.

The model (ICT Face Model Light, MIT, USC Institute for Creative Technologies) is read from the
``FaceXModel/`` folder of https://github.com/ICT-VGL/ICT-FaceKit; it is never bundled.
"""

from .fetch import DEFAULT_URL, fetch_facekit
from .layout import DEFAULT_SUBMESHES, SUBMESHES, ict_to_world, world_to_ict
from .prior import ICTFacePrior

__all__ = ["ICTFacePrior", "fetch_facekit", "DEFAULT_URL", "SUBMESHES", "DEFAULT_SUBMESHES",
           "ict_to_world", "world_to_ict"]
