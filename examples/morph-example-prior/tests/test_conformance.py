"""The prior passes morph's conformance suite, in-process and through ``morph check-plugin``.

This file travels with the template: a prior made by copying this folder keeps it and needs no
file of morph's own repository to run it (``pip install -e .`` then ``pytest`` here).
"""

from __future__ import annotations

import subprocess
import sys

from morph.testing import GeometricPriorTests
from morph_example_prior import CapsulePrior


class TestCapsulePrior(GeometricPriorTests):
    plugin = CapsulePrior


def test_check_plugin_command_runs_the_suite():
    result = subprocess.run([sys.executable, "-m", "morph_cli", "check-plugin", f"geometry:{CapsulePrior.name}"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert " passed" in result.stdout
