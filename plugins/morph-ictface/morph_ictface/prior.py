"""``ICTFacePrior``: the ICT FaceKit face (ICT Face Model Light, MIT) as a morph geometric prior.

    vertices(c) = neutral + Σ_k c_k (identity_k − neutral),   c in [−6, 6]^100 (±6σ)

Expressions stay at 0 during synthesis; ICT's 57 expression shapes ride along as
``topology.expression_names`` / ``topology.expression_deltas`` [E, N, 3] (metres, world frame) so
that exports carry them as morph targets: by default under ARKit's names (51 of ARKit's 52 —
ICT has no ``tongueOut`` — then ICT's 4 extra shapes, E = 55; see ``expressions``), or under
ICT's own (E = 57) with ``expression_names: ict``. The first load converts the OBJ files (seconds) into a
cached prior file; later loads read that file (milliseconds). See ``layout`` for the frame.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from morph.prior import LinearModel, LinearPrior

from .cache import load_or_convert
from .expressions import ExpressionNames, arkit_named, check_naming, naming_info
from .fetch import fetch_facekit
from .layout import DEFAULT_SUBMESHES, resolve_submeshes
from .source import NUM_IDENTITIES, locate_facekit
from .topology import select_submeshes

__all__ = ["ICTFacePrior"]


class ICTFacePrior(LinearPrior):
    """ICT Face Model Light: 100 σ-scaled identity modes on the published quad topology."""

    name: ClassVar[str] = "ictface"
    description: ClassVar[str] = ("ICT FaceKit face (ICT Face Model Light, MIT): 100 identity "
                                  "modes, expression targets under ARKit's names, UDIM UVs")
    prompt_template: ClassVar[str] = "portrait of {prompt}, shaved head"
    #: ``morph eval``'s default prompt set (prompt, seed): faces, for the template "portrait of …"
    eval_prompts: ClassVar[str] = str(Path(__file__).with_name("eval_prompts.csv"))
    cache_path: Path | None = None  # the cached full-mesh prior file this instance was read from

    @dataclass
    class Config:
        """``path``: the FaceXModel folder ("" -> $MORPH_ICT_FACEKIT, then the fetch cache).

        ``submeshes``: what is rendered and exported — published submesh names (see
        ``morph_ictface.layout.SUBMESHES``) or ``[all]`` for the full 26,719-vertex model with
        eyes, teeth, lashes. The default closes the face (face, head/neck, eyeballs, mouth socket,
        gums and tongue, teeth: 23,823 vertices); ``[face, head_neck]`` is the open all-quad
        prefix of 11,248 vertices, 11,144 quads.
        ``num_identities``: identity files to read; fewer than 100 only for reduced models.
        ``rebuild``: convert the OBJ files again even when a cached prior exists.
        ``expression_names``: ``arkit`` exports the expressions under ARKit's 52 names, what
        face-capture apps (Live Link Face, ARKit) send (``eyeBlinkLeft``; ICT's split halves of
        ``browInnerUp``/``cheekPuff`` summed; ``tongueOut`` missing; ICT-only shapes keep their
        names after them); ``ict`` keeps ICT FaceKit's names (``eyeBlink_L``).
        """

        path: str = ""  # the FaceXModel folder; "" = $MORPH_ICT_FACEKIT, then the fetch cache
        submeshes: list[str] = field(default_factory=lambda: list(DEFAULT_SUBMESHES))  # submeshes rendered and exported (names of morph_ictface.layout.SUBMESHES, or [all])
        num_identities: int = NUM_IDENTITIES  # identity files to read (fewer than 100 only for reduced models)
        rebuild: bool = False  # convert the OBJ files again even when a cached prior exists
        expression_names: ExpressionNames = ExpressionNames.arkit  # arkit (ARKit's 52 names, as face-capture apps send) or ict (ICT FaceKit's own)

    def load_model(self, config) -> tuple[LinearModel, str]:
        names = resolve_submeshes(config.submeshes)
        naming = check_naming(config.expression_names)
        folder = locate_facekit(config.path)
        full, self.cache_path = load_or_convert(folder, int(config.num_identities), bool(config.rebuild))
        model = select_submeshes(full, names)
        ict_names = model.topology.expression_names
        if naming == "arkit":
            model = dataclasses.replace(model, topology=arkit_named(model.topology), metadata=dict(model.metadata))
        model.metadata.update(submeshes=list(names), source_path=str(folder), **naming_info(naming, ict_names))
        key = f"{full.metadata['source_sha256']}|{','.join(names)}|{config.num_identities}|{naming}"
        return model, hashlib.sha256(key.encode()).hexdigest()[:16]

    @classmethod
    def fetch(cls, url: str | None = None, dest: Path | None = None, sha256: str | None = None,
              force: bool = False) -> Path:
        """Download the public ICT-FaceKit archive and unpack ``FaceXModel/``; returns that folder.

        By fetching you accept the ICT-FaceKit MIT licence. ``url`` defaults to the GitHub archive
        of commit da5f95a (https://github.com/ICT-VGL/ICT-FaceKit); ``dest`` to
        ``<morph cache>/ict-facekit``, where the prior finds it without any configuration.
        ``sha256`` (or ``#sha256=<hex>`` on the URL) is checked before anything is unpacked.
        An existing complete folder is kept unless ``force``.
        """
        return fetch_facekit(url, dest, sha256=sha256, force=force)
