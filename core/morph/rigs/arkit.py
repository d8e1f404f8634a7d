"""ARKit's 52 face blend shapes, and how ICT FaceKit names the same shapes.

Face-capture apps (Apple ARKit, Live Link Face, most VTuber tools) send one weight in [0, 1] per
ARKit blend shape, by ARKit's exact camelCase name (``eyeBlinkLeft``, ``jawOpen``). "Left" and
"Right" are the *subject's* left and right (``eyeBlinkLeft`` closes the subject's left eye, the
one on the right of a camera facing them). In morph's world frame (z-up, the face toward −y) the
subject's left is +x.

ICT FaceKit ("ICT Face Model Light") ships the same shapes under a ``_L``/``_R`` suffix
(``eyeBlink_L``); measured on the published model, every ``_L`` shape moves vertices on +x
(e.g. ``eyeBlink_L``: displacement-weighted mean x = +3.27 cm, ``eyeBlink_R``: −3.27 cm;
``jawLeft`` moves the jaw toward +x), so ICT's ``_L`` is ARKit's ``Left``. ICT splits two
shapes that ARKit has once (``browInnerUp``, ``cheekPuff`` into halves ``_L``/``_R``: ARKit's
shape is their sum), has four shapes ARKit lacks (:data:`ICT_ONLY`, not listed in its
``vertex_indices.json``), and lacks ``tongueOut``.

:data:`ICT_FACEKIT` is that correspondence written out once, for every one of the 52 names, so
that the face prior exports ARKit names and a capture file drives an asset in either naming.
"""

from __future__ import annotations

from typing import Iterable, Sequence

__all__ = ["ARKIT_BLENDSHAPES", "ICT_FACEKIT", "ICT_ONLY", "ICT_ORDER", "arkit_key", "arkit_sources", "arkit_coverage"]

#: The 52 shapes in the order of Apple's ``ARFaceAnchor.BlendShapeLocation`` documentation
#: (left eye, right eye, mouth and jaw, brows, cheeks and nose, tongue).
ARKIT_BLENDSHAPES: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft",
    "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight",
    "jawForward", "jawLeft", "jawRight", "jawOpen",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight",
    "mouthUpperUpLeft", "mouthUpperUpRight",
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "noseSneerLeft", "noseSneerRight",
    "tongueOut",
)

#: ARKit name -> the ICT FaceKit shapes whose *sum* is that shape; ``()``: ICT has no such shape.
ICT_FACEKIT: dict[str, tuple[str, ...]] = {
    "eyeBlinkLeft": ("eyeBlink_L",), "eyeLookDownLeft": ("eyeLookDown_L",),
    "eyeLookInLeft": ("eyeLookIn_L",), "eyeLookOutLeft": ("eyeLookOut_L",),
    "eyeLookUpLeft": ("eyeLookUp_L",), "eyeSquintLeft": ("eyeSquint_L",),
    "eyeWideLeft": ("eyeWide_L",),
    "eyeBlinkRight": ("eyeBlink_R",), "eyeLookDownRight": ("eyeLookDown_R",),
    "eyeLookInRight": ("eyeLookIn_R",), "eyeLookOutRight": ("eyeLookOut_R",),
    "eyeLookUpRight": ("eyeLookUp_R",), "eyeSquintRight": ("eyeSquint_R",),
    "eyeWideRight": ("eyeWide_R",),
    "jawForward": ("jawForward",), "jawLeft": ("jawLeft",), "jawRight": ("jawRight",),
    "jawOpen": ("jawOpen",),
    "mouthClose": ("mouthClose",), "mouthFunnel": ("mouthFunnel",), "mouthPucker": ("mouthPucker",),
    "mouthLeft": ("mouthLeft",), "mouthRight": ("mouthRight",),
    "mouthSmileLeft": ("mouthSmile_L",), "mouthSmileRight": ("mouthSmile_R",),
    "mouthFrownLeft": ("mouthFrown_L",), "mouthFrownRight": ("mouthFrown_R",),
    "mouthDimpleLeft": ("mouthDimple_L",), "mouthDimpleRight": ("mouthDimple_R",),
    "mouthStretchLeft": ("mouthStretch_L",), "mouthStretchRight": ("mouthStretch_R",),
    "mouthRollLower": ("mouthRollLower",), "mouthRollUpper": ("mouthRollUpper",),
    "mouthShrugLower": ("mouthShrugLower",), "mouthShrugUpper": ("mouthShrugUpper",),
    "mouthPressLeft": ("mouthPress_L",), "mouthPressRight": ("mouthPress_R",),
    "mouthLowerDownLeft": ("mouthLowerDown_L",), "mouthLowerDownRight": ("mouthLowerDown_R",),
    "mouthUpperUpLeft": ("mouthUpperUp_L",), "mouthUpperUpRight": ("mouthUpperUp_R",),
    "browDownLeft": ("browDown_L",), "browDownRight": ("browDown_R",),
    "browInnerUp": ("browInnerUp_L", "browInnerUp_R"),  # ICT splits it: ARKit's shape is the sum
    "browOuterUpLeft": ("browOuterUp_L",), "browOuterUpRight": ("browOuterUp_R",),
    "cheekPuff": ("cheekPuff_L", "cheekPuff_R"),  # likewise
    "cheekSquintLeft": ("cheekSquint_L",), "cheekSquintRight": ("cheekSquint_R",),
    "noseSneerLeft": ("noseSneer_L",), "noseSneerRight": ("noseSneer_R",),
    "tongueOut": (),  # ICT FaceKit has no tongue-out shape
}

#: ICT FaceKit shapes with no ARKit counterpart (published beside the others, not listed in
#: ``vertex_indices.json``); exported under their ICT names after the ARKit ones.
ICT_ONLY: tuple[str, ...] = ("cheekRaiser_L", "cheekRaiser_R", "PupilDilate_L", "PupilDilate_R")

#: Every ICT FaceKit shape in the order of its ``vertex_indices.json`` (the 53 listed ones),
#: then :data:`ICT_ONLY`.
ICT_ORDER: tuple[str, ...] = (
    "browDown_L", "browDown_R", "browInnerUp_L", "browInnerUp_R", "browOuterUp_L", "browOuterUp_R",
    "cheekPuff_L", "cheekPuff_R", "cheekSquint_L", "cheekSquint_R", "eyeBlink_L", "eyeBlink_R",
    "eyeLookDown_L", "eyeLookDown_R", "eyeLookIn_L", "eyeLookIn_R", "eyeLookOut_L", "eyeLookOut_R",
    "eyeLookUp_L", "eyeLookUp_R", "eyeSquint_L", "eyeSquint_R", "eyeWide_L", "eyeWide_R",
    "jawForward", "jawLeft", "jawOpen", "jawRight", "mouthClose", "mouthDimple_L", "mouthDimple_R",
    "mouthFrown_L", "mouthFrown_R", "mouthFunnel", "mouthLeft", "mouthLowerDown_L",
    "mouthLowerDown_R", "mouthPress_L", "mouthPress_R", "mouthPucker", "mouthRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthSmile_L",
    "mouthSmile_R", "mouthStretch_L", "mouthStretch_R", "mouthUpperUp_L", "mouthUpperUp_R",
    "noseSneer_L", "noseSneer_R",
) + ICT_ONLY


def arkit_key(name: str) -> str:
    """``EyeBlinkLeft`` -> ``eyeBlinkLeft``: the spelling lookups use (Live Link's CSV capitalises names)."""
    return name[:1].lower() + name[1:]


def arkit_sources(arkit_name: str, target_names: Sequence[str]) -> tuple[str, ...]:
    """The target's expressions that make up ARKit shape ``arkit_name``; ``()`` if it has none.

    A target named in ARKit's way (case of the first letter aside) drives the shape directly;
    one named in ICT FaceKit's way drives the ICT shapes of :data:`ICT_FACEKIT` (every one of
    them must be there: a split shape is driven by giving both halves the ARKit weight, whose
    sum is the ARKit shape).
    """
    by_key = {arkit_key(name): name for name in target_names}
    direct = by_key.get(arkit_key(arkit_name))
    if direct is not None:
        return (direct,)
    ict = ICT_FACEKIT.get(arkit_key(arkit_name), ())
    if ict and all(arkit_key(name) in by_key for name in ict):
        return tuple(by_key[arkit_key(name)] for name in ict)
    return ()


def arkit_coverage(target_names: Iterable[str]) -> tuple[list[str], list[str]]:
    """(ARKit shapes the target can show, ARKit shapes it lacks), both in ARKit order."""
    names = list(target_names)
    mapped = [name for name in ARKIT_BLENDSHAPES if arkit_sources(name, names)]
    return mapped, [name for name in ARKIT_BLENDSHAPES if name not in mapped]
