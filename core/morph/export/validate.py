"""Run the Khronos glTF validator (npm package ``gltf-validator``) on a GLB or glTF file.

The validator is the reference implementation of the glTF 2.0 rules (accessor bounds, skin
weights summing to 1, buffer alignment, …); no Python port exists, so it runs under Node.js.

Where it is looked for, first hit wins:

1. ``$MORPH_GLTF_VALIDATOR``: a folder containing ``node_modules/gltf-validator`` (or the
   package folder itself);
2. ``node_modules/gltf-validator`` or ``.tools/node_modules/gltf-validator`` in the current
   directory or any parent, then likewise upward from this source file (a repository checkout).

Install it with ``npm install gltf-validator`` (in the repository: ``npm install --no-save
gltf-validator``). Node is ``$MORPH_NODE`` or ``node`` on PATH.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from ..errors import ExternalToolError, InputFileError, MissingDependencyError, MorphError
from ..input_paths import path_problem

__all__ = ["validate_gltf", "find_validator", "find_node", "error_messages", "validator_unavailable_reason",
           "INSTALL_HINT"]

INSTALL_HINT = ("install it with `npm install gltf-validator` (in a morph checkout: "
                "`npm install --no-save gltf-validator`), or point $MORPH_GLTF_VALIDATOR at a folder "
                "containing node_modules/gltf-validator")

_SCRIPT = r"""
const fs = require("fs");
const path = require("path");
const validator = require(process.argv[1]);
const file = process.argv[2];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
  uri: path.basename(file),
  maxIssues: 0,
  externalResourceFunction: (uri) => new Promise((resolve, reject) => {
    fs.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)),
                (err, data) => err ? reject(err.toString()) : resolve(new Uint8Array(data)));
  }),
}).then((report) => { process.stdout.write(JSON.stringify(report)); },
        (error) => { process.stderr.write(String(error)); process.exit(2); });
"""


def _package_in(folder: Path) -> Path | None:
    for candidate in (folder / "node_modules" / "gltf-validator", folder / ".tools" / "node_modules" / "gltf-validator"):
        if (candidate / "package.json").is_file():
            return candidate
    return None


def find_validator() -> Path:
    """Folder of the installed ``gltf-validator`` package; ``MorphError`` with the install hint if none."""
    configured = os.environ.get("MORPH_GLTF_VALIDATOR", "").strip()
    if configured:
        folder = Path(configured).expanduser()
        if (folder / "package.json").is_file() and folder.name == "gltf-validator":
            return folder
        found = _package_in(folder)
        if found is None:
            raise MissingDependencyError(f"$MORPH_GLTF_VALIDATOR={configured} holds no node_modules/gltf-validator; "
                             + INSTALL_HINT)
        return found
    for start in (Path.cwd().resolve(), Path(__file__).resolve().parent):
        for folder in (start, *start.parents):
            found = _package_in(folder)
            if found is not None:
                return found
    raise MissingDependencyError("the Khronos glTF validator (npm package gltf-validator) was not found; " + INSTALL_HINT)


def find_node() -> str:
    """Path of the Node.js executable; ``MorphError`` if none."""
    node = os.environ.get("MORPH_NODE", "").strip() or shutil.which("node")
    if not node:
        raise MissingDependencyError("Node.js (`node`) is not on PATH; the glTF validator runs under it: install Node.js "
                         "(e.g. `apt-get install nodejs`) or set $MORPH_NODE")
    return node


def validator_unavailable_reason(required: bool | None = None) -> str | None:
    """None when the validator can run; otherwise why not, for a test skip.

    Without Node.js the reason is returned (the validator cannot run at all). With Node but no
    ``gltf-validator`` package: when ``required`` (default: ``$MORPH_REQUIRE_GLTF_VALIDATOR=1``,
    which CI sets) the ``MorphError`` with the install hint is raised, so CI fails instead of
    skipping; otherwise the reason is returned.
    """
    if required is None:
        required = os.environ.get("MORPH_REQUIRE_GLTF_VALIDATOR", "") == "1"
    try:
        find_node()
    except MorphError as exc:
        return str(exc)
    try:
        find_validator()
    except MorphError as exc:
        if required:
            raise
        return f"{exc} (set MORPH_REQUIRE_GLTF_VALIDATOR=1 to make this an error)"
    return None


def validate_gltf(path: str | Path, timeout: float = 120.0) -> dict:
    """The validator's report for ``path`` (its JSON as a dict).

    ``report["issues"]["numErrors"]`` is the number that must be 0; ``error_messages(report)``
    lists the errors readably.
    """
    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise InputFileError(f"glTF file {path} {problem}; pass a .glb, .gltf or .vrm file")
    package = find_validator()
    try:
        result = subprocess.run([find_node(), "-e", _SCRIPT, str(package.resolve()), str(path.resolve())],
                                capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired as exc:
        raise ExternalToolError(f"the glTF validator took more than {timeout:.0f} s on {path}") from exc
    if result.returncode != 0:
        raise ExternalToolError(f"the glTF validator could not read {path}: {result.stderr.strip() or result.stdout.strip()}")
    return json.loads(result.stdout)


def error_messages(report: dict, severity: int = 0) -> list[str]:
    """``"CODE at POINTER: message"`` for each issue of at most ``severity`` (0 errors, 1 warnings)."""
    messages = report.get("issues", {}).get("messages", [])
    return [f"{m.get('code')} at {m.get('pointer', '?')}: {m.get('message')}"
            for m in messages if m.get("severity", 3) <= severity]
