"""The example third-party prior passes the conformance suite, in-process and via the CLI."""

from __future__ import annotations

import subprocess
import sys

from morph.testing import GeometricPriorTests
from morph_example_prior import CapsulePrior


class TestCapsulePrior(GeometricPriorTests):
    plugin = CapsulePrior


def test_check_plugin_command_runs_the_suite():
    result = subprocess.run([sys.executable, "-m", "morph_cli", "check-plugin", "geometry:example"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert " passed" in result.stdout
