"""Start-up time of the CLI: ``morph --help`` and ``morph list-plugins`` in fresh processes."""

from __future__ import annotations

import subprocess
import sys
import time

TARGET_HELP_S = 0.5


def _time_command(args: list[str], repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "morph_cli", *args], check=True, capture_output=True)
        samples.append(time.perf_counter() - start)
    return min(samples)


def run(quick: bool = False) -> dict:
    repeats = 3 if quick else 7
    help_s = _time_command(["--help"], repeats)
    import_s = _time_command(["list-plugins", "--json"], repeats)
    return {"help_s": round(help_s, 3), "list_plugins_s": round(import_s, 3),
            "target_help_s": TARGET_HELP_S, "help_within_target": help_s < TARGET_HELP_S}
