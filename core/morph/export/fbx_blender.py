"""Runs inside Blender (never imported by morph): a GLB in, an FBX for Unity and Unreal out.

Invoked by :mod:`morph.export.fbx` as ``blender --background --factory-startup --python THIS --
JSON`` (or ``python THIS -- JSON`` with the ``bpy`` wheel), JSON holding ``glb`` (input),
``fbx`` (output path), ``fps`` (the clip's frames per second, or null for a still asset) and
``take`` (the animation's take name).

Steps, and why:

1. Import the GLB with Blender's glTF importer (it turns glTF's y-up metres back into Blender's
   z-up metres; images arrive packed in the .blend, so they can be embedded). The scene's fps is
   set to the clip's first, so each glTF key lands on a whole frame.
2. Convert the scene to centimetres: every object, mesh (shape keys included), armature and
   location F-curve is scaled by 100 and the scene's unit scale set to 0.01. The FBX then says
   ``UnitScaleFactor = 1`` (cm) with no scale on any node: Unreal reads FBX numbers as
   centimetres (its own unit), and Unity's "Convert Units" (on by default) turns centimetres into
   its metres, so both import the asset at its true size and a skeleton whose root has scale 1.
3. Export with Blender's FBX exporter: y-up, -z forward (the FBX/Maya axis system both engines
   convert from; Unity's front is +z, where the asset's face ends up), no leaf bones (engines
   do not want the extra ``_end`` bones), every bone kept (the GLB's skeleton, bone for bone),
   face smoothing written (Unity and Unreal warn without smoothing groups), textures embedded,
   and for an animation one baked take over the clip's frames, named after the clip. The
   armature's node is named ``Armature``, the name Unreal leaves out of the skeleton.
"""

import json
import sys

CENTIMETRES_PER_METRE = 100.0
#: the FBX node of the armature (parent of the root bone): Unreal (4.24 and later) leaves a node of this name
#: out of the skeleton it builds, so the rig's own root bone stays the root; Unity keeps it as a plain transform
ARMATURE_NAME = "Armature"


def _arguments() -> dict:
    return json.loads(sys.argv[sys.argv.index("--") + 1])


def _to_centimetres(bpy, factor: float) -> None:
    """Scale the whole scene by ``factor``: data, object locations and location animation."""
    from mathutils import Matrix

    scale = Matrix.Scale(factor, 4)
    for obj in bpy.data.objects:
        if obj.type == "MESH":
            obj.data.transform(scale, shape_keys=True)
        elif obj.type == "ARMATURE":
            obj.data.transform(scale)
            _rebuild_pose(bpy, obj)
        obj.location = obj.location * factor
        inverse = obj.matrix_parent_inverse.copy()
        inverse.translation = inverse.translation * factor
        obj.matrix_parent_inverse = inverse
    for action in bpy.data.actions:  # pose-bone and object locations are lengths; rotations and shape keys are not
        for curve in action.fcurves:
            if curve.data_path.endswith("location"):
                for key in curve.keyframe_points:
                    key.co[1] *= factor
                    key.handle_left[1] *= factor
                    key.handle_right[1] *= factor
                curve.update()
    bpy.context.scene.unit_settings.system = "METRIC"
    bpy.context.scene.unit_settings.scale_length = 1.0 / factor


def _rebuild_pose(bpy, armature) -> None:
    """Make the pose use the scaled rest bones: ``Armature.transform`` leaves the pose's cached rest matrices
    stale (the baked animation would then drop the skeleton by the hips' height); an edit-mode round trip
    rebuilds them."""
    bpy.context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.object.mode_set(mode="OBJECT")


def _name_images(bpy) -> None:
    """Give each packed image its own file name: the exporter embeds one image per distinct name."""
    for image in bpy.data.images:
        if image.packed_file is not None:
            stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in image.name)
            image.filepath = stem if stem.lower().endswith((".png", ".jpg", ".jpeg")) else stem + ".png"


def main() -> None:
    import bpy

    args = _arguments()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    fps = args.get("fps")
    if fps:
        scene.render.fps = max(1, round(fps))
        scene.render.fps_base = scene.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=args["glb"])
    animated = bool(fps) and len(bpy.data.actions) > 0
    if animated:
        starts, ends = zip(*(a.frame_range for a in bpy.data.actions))
        scene.frame_start, scene.frame_end = int(round(min(starts))), int(round(max(ends)))
        scene.name = args.get("take") or "take"  # the exporter names the scene's take after the scene
    _to_centimetres(bpy, CENTIMETRES_PER_METRE)
    _name_images(bpy)
    for obj in bpy.data.objects:
        if obj.type == "ARMATURE":
            obj.name = ARMATURE_NAME
    bpy.ops.export_scene.fbx(
        filepath=args["fbx"], check_existing=False, use_selection=False,
        object_types={"ARMATURE", "MESH"},
        apply_unit_scale=True, apply_scale_options="FBX_SCALE_ALL", global_scale=1.0,
        axis_forward="-Z", axis_up="Y", use_space_transform=True, bake_space_transform=False,
        mesh_smooth_type="FACE", use_mesh_modifiers=False, use_tspace=False, use_triangles=False,
        add_leaf_bones=False, primary_bone_axis="Y", secondary_bone_axis="X",
        use_armature_deform_only=False, armature_nodetype="NULL",
        bake_anim=animated, bake_anim_use_all_bones=True, bake_anim_use_nla_strips=False,
        bake_anim_use_all_actions=False, bake_anim_force_startend_keying=True, bake_anim_step=1.0,
        bake_anim_simplify_factor=0.0,
        path_mode="COPY", embed_textures=True, use_metadata=True)
    print("FBX " + json.dumps({"objects": len(bpy.data.objects), "images": len(bpy.data.images),
                               "frames": [scene.frame_start, scene.frame_end] if animated else None}))


if __name__ == "__main__":
    main()
