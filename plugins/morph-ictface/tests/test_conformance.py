"""morph's GeometricPriorTests on ictface, for the default selection and the full mesh.

The suite builds the prior from ``config_overrides`` alone, as ``morph check-plugin
geometry:ictface`` would; the model folder reaches it through ``$MORPH_ICT_FACEKIT`` (set for the
class from the ``facekit_dir`` fixture), which also checks that the variable is honoured.
"""

from __future__ import annotations

import pytest

from morph.testing import GeometricPriorTests
from morph_ictface import ICTFacePrior

pytestmark = pytest.mark.slow  # the session's first prior converts 153 OBJ files (~6 s)


class _WithFaceKit(GeometricPriorTests):
    plugin = ICTFacePrior

    @pytest.fixture(scope="class", autouse=True)
    @classmethod
    def _facekit_environment(cls, facekit_dir, session_cache_dir):
        with pytest.MonkeyPatch.context() as patch:
            patch.setenv("MORPH_ICT_FACEKIT", str(facekit_dir))
            patch.setenv("MORPH_CACHE_DIR", str(session_cache_dir))
            yield


class TestDefaultSubmeshes(_WithFaceKit):
    config_overrides = {}


class TestFullMesh(_WithFaceKit):
    config_overrides = {"submeshes": ["all"]}
