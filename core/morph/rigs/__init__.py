"""What the parts of a rig are called: the humanoid bones and ARKit's face blend shapes.

Naming tables, nothing else (they import only numpy), so that every layer that speaks of a
rig's parts reads the same names: the exporters (:mod:`morph.export.vrm` writes VRM's humanoid
bones and expression presets), :mod:`morph.animation` (retargeting a clip by humanoid bone, a
face capture by ARKit name), the priors (a body's bone map, a face's expression names) and the
conformance suite. A room of its own, below all of them, rather than inside animation: the
exporters sit below animation and would otherwise import upwards.

* :mod:`.humanoid` — the standard humanoid bones (VRM 1.0 / Unity: ``HUMANOID_BONES``,
  ``REQUIRED_HUMANOID_BONES``, ``HUMANOID_PARENT``), the tables of the rigs morph knows
  (``RIG_HUMANOID``: MakeHuman, the Unreal mannequin, Mixamo, CMU), :func:`~.humanoid.humanoid_for`,
  :func:`~.humanoid.guess_humanoid`, the map check :func:`~.humanoid.humanoid_map_problems` and the
  rest pose read from a skeleton (:func:`~.humanoid.rest_pose_of`, :func:`~.humanoid.arm_angle_deg`);
* :mod:`.arkit` — ARKit's 52 blend shapes (``ARKIT_BLENDSHAPES``), their ICT FaceKit counterparts
  (``ICT_FACEKIT``, ``ICT_ONLY``, ``ICT_ORDER``), :func:`~.arkit.arkit_sources` and
  :func:`~.arkit.arkit_coverage`.
"""

from .arkit import (ARKIT_BLENDSHAPES, ICT_FACEKIT, ICT_ONLY, ICT_ORDER, arkit_coverage, arkit_key,
                    arkit_sources)
from .humanoid import (HUMANOID_BONES, HUMANOID_PARENT, REQUIRED_HUMANOID_BONES, RIG_HUMANOID, arm_angle_deg,
                       guess_humanoid, humanoid_for, humanoid_map_problems, rest_pose_of, unknown_bone_problem)

__all__ = ["HUMANOID_BONES", "REQUIRED_HUMANOID_BONES", "HUMANOID_PARENT", "RIG_HUMANOID", "humanoid_for",
           "guess_humanoid", "humanoid_map_problems", "unknown_bone_problem", "rest_pose_of", "arm_angle_deg",
           "ARKIT_BLENDSHAPES", "ICT_FACEKIT", "ICT_ONLY", "ICT_ORDER", "arkit_key", "arkit_sources",
           "arkit_coverage"]
