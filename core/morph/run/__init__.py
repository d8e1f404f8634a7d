"""One run of morph: the optimisation engine, its run folder, resuming, and editing a finished run.

The entry point is :func:`run` — the function ``morph run`` calls — on a config that
:func:`resolve_config` builds from the layers every command uses::

    from morph.run import resolve_config, run

    config = resolve_config(values={"run.prompt": "an old sea captain", "run.output": "runs/captain"})
    folder = run(config)            # the run folder, complete (run.json written last)

* :mod:`.config` — the run's own sections and :class:`CoreConfig`, every core section composed;
  :mod:`.resolve` — :func:`resolve_config` (the layers, the one typed entry: ``values=``) and
  :func:`section_config` (a section as its typed dataclass), on :mod:`morph.config`'s mechanism;
* :mod:`.engine` — :func:`run`: claim the folder, build the session, step, checkpoint, write;
* :mod:`.session`, :mod:`.step`, :mod:`.objective` (:mod:`.sds_objective`, :mod:`.reconstruction`) —
  the plugins of one run, one optimisation step, what a step optimises;
* :mod:`.folder` — the run folder's format: :func:`output_folder`, :func:`load_run`,
  :func:`is_complete`, :func:`verify_hashes`; :mod:`.writer` writes it, :mod:`.checkpoint` and
  :mod:`.resume` continue it;
* :mod:`.editing` — ``morph edit``, ``morph swap-texture``, ``morph render`` on a finished run;
  :mod:`.texture_parts` — which tiles ``morph swap-texture --part`` takes, matched by part name;
  :mod:`.vrm` — ``morph vrm``.
"""

from __future__ import annotations

from ..lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "run": "morph.run.engine", "StepObserver": "morph.run.engine",
    **{name: "morph.run.resolve" for name in ("resolve_config", "section_config", "check_values")},
    "CoreConfig": "morph.run.config",
    **{name: "morph.run.folder" for name in (
        "output_folder", "load_run", "RunRecord", "is_complete", "verify_hashes", "rebuild_prior")},
    **{name: "morph.run.editing" for name in ("edit_run", "swap_texture", "render_run", "EditResult")},
    "resume_config": "morph.run.resume", "export_run_vrm": "morph.run.vrm",
    "RunSession": "morph.run.session", "build_session": "morph.run.session",
    "Objective": "morph.run.objective"})
