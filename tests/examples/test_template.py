"""The example prior is a template: a copy, renamed as its README says, installed on its own, passes its own tests.

The copy lives outside this repository and is run from its own folder, so none of ``tests/``
(no conftest, no fixture, no helper) takes part: what a third party gets is what it runs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.source_tree import ROOT

TEMPLATE = ROOT / "examples" / "morph-example-prior"


def copy_template(dest: Path, package: str, plugin: str) -> Path:
    """The README's steps: copy the folder, rename the package, the distribution and the plugin name."""
    shutil.copytree(TEMPLATE, dest, ignore=shutil.ignore_patterns("*.egg-info", "__pycache__", "build"))
    (dest / "morph_example_prior").rename(dest / package)
    distribution = package.replace("_", "-")
    for path in [dest / "pyproject.toml", dest / "README.md", *dest.rglob("*.py")]:
        text = path.read_text(encoding="utf-8")
        text = text.replace("morph_example_prior", package).replace("morph-example-prior", distribution)
        text = re.sub(r'^example = "', f'{plugin} = "', text, flags=re.M)  # the entry point's name
        text = text.replace('name = "example"', f'name = "{plugin}"').replace('"name": "example"', f'"name": "{plugin}"')
        text = text.replace("geometry:example", f"geometry:{plugin}")
        path.write_text(text, encoding="utf-8")
    return dest


@pytest.mark.slow
def test_a_renamed_copy_installed_on_its_own_passes_its_own_conformance_tests(tmp_path):
    copy = copy_template(tmp_path / "morph-capsule", "morph_capsule", "capsule")
    assert not list(copy.rglob("*example*")), "the copy still names the example"
    site = tmp_path / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                              "--target", str(site), str(copy)], capture_output=True, text=True)
    assert install.returncode == 0, install.stdout + install.stderr
    assert list(site.glob("morph_capsule-*.dist-info"))  # installed as its own distribution, entry point and all
    env = {key: value for key, value in os.environ.items() if key not in ("MORPH_PLUGINS", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])
    result = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider"], cwd=copy, env=env,
                            capture_output=True, text=True, timeout=1200)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    assert f"rootdir: {copy}" in output  # its own pyproject's pytest settings, not this repository's
    passed = int(re.search(r"(\d+) passed", output).group(1))
    assert passed >= 10, output[-2000:]  # the whole suite and the check-plugin test ran
    assert str(ROOT / "tests") not in output
