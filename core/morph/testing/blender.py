"""Blender as a test client: the bpy fragment that reads evaluated vertices, and one way to run a script.

    from morph.testing.blender import EVALUATED_POINTS, run_blender_script

    script = "import bpy, json, sys\\n" + EVALUATED_POINTS + "print('RESULT ' + json.dumps(...))"
    seen = run_blender_script(blender, tmp_path / "inspect.py", script, {"path": str(glb)})

:data:`EVALUATED_POINTS` defines ``points(objects)`` inside a bpy script: object name -> the world
positions (Blender's z-up frame, metres) of its *evaluated* mesh, i.e. after shape keys and the
armature modifier at the current frame, which is what a user sees in the viewport. The
tests that check a GLB's skinning in Blender (export parts, animation, the dressed body) read
vertices this way; keeping the fragment here keeps them reading it alike (``to_mesh_clear`` after
every ``to_mesh``, world matrix applied).

:func:`run_blender_script` runs ``blender -b --factory-startup --python SCRIPT -- ARGUMENTS`` (the
``blender`` fixture of :mod:`morph.testing.pytest_plugin` gives the executable) and returns the JSON
the script printed on its ``RESULT`` line; a script that printed none fails the test with Blender's
output tails.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

__all__ = ["EVALUATED_POINTS", "run_blender_script"]

#: bpy source defining ``points(objects) -> {name: [(x, y, z), ...]}``, world frame, evaluated mesh
EVALUATED_POINTS = r'''
def points(objects):
    graph = bpy.context.evaluated_depsgraph_get()
    result = {}
    for o in objects:
        evaluated = o.evaluated_get(graph)
        data = evaluated.to_mesh()
        result[o.name] = [tuple(evaluated.matrix_world @ v.co) for v in data.vertices]
        evaluated.to_mesh_clear()
    return result
'''

#: the line prefix a script prints its JSON answer after
RESULT = "RESULT "


def run_blender_script(blender: str, script_path: Path, script: str, arguments, timeout: float = 300) -> dict:
    """Write ``script`` to ``script_path``, run it in background Blender with ``arguments`` (JSON-encoded
    after ``--``), and return the JSON of its ``RESULT`` line (AssertionError with the output tails)."""
    script_path.write_text(script)
    result = subprocess.run([blender, "-b", "--factory-startup", "--python", str(script_path), "--",
                             json.dumps(arguments)], capture_output=True, text=True, timeout=timeout)
    line = next((x for x in result.stdout.splitlines() if x.startswith(RESULT)), None)
    assert line is not None, result.stdout[-3000:] + result.stderr[-3000:]
    return json.loads(line[len(RESULT):])
