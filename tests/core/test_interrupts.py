"""Ctrl-C after a command's end: the interpreter's shutdown never prints a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap


def test_a_ctrl_c_during_shutdown_ends_the_process_with_130_and_prints_nothing_but_the_output():
    # the process prints, arms quiet_until_exit, then gets SIGINT while "shutting down"
    # (a weakref finalizer that sleeps stands for torch's operator libraries being released)
    script = textwrap.dedent("""
        import os, signal, sys, time, weakref
        from morph.interrupts import quiet_until_exit

        class Library: pass
        keep = Library()
        weakref.finalize(keep, lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(5)))
        print("the command's last line")
        quiet_until_exit()
        sys.exit(0)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.returncode == 130, done.stderr
    assert done.stdout == "the command's last line\n"
    assert "Traceback" not in done.stderr and "KeyboardInterrupt" not in done.stderr, done.stderr


def test_without_it_the_same_shutdown_prints_a_keyboard_interrupt():
    # the defect the function mends, shown on the same script without it
    script = textwrap.dedent("""
        import os, signal, sys, time, weakref

        class Library: pass
        keep = Library()
        weakref.finalize(keep, lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(5)))
        sys.exit(0)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert "KeyboardInterrupt" in done.stderr


def test_a_second_ctrl_c_while_a_stopped_stage_unwinds_still_says_what_was_kept():
    # the first Ctrl-C stops the stage at its safe point; the second comes after the stop point is left,
    # while its Interrupted travels up to the CLI's main (a finally block that takes a while, under load)
    script = textwrap.dedent("""
        import os, signal, time
        from morph.interrupts import Interrupted, handling, stop_point

        with handling():
            try:
                with stop_point(kept=lambda: "the generic line") as scope:
                    os.kill(os.getpid(), signal.SIGINT)  # the first press: only recorded
                    scope.check("rows 1-2 are kept; run the same command again to go on")
            finally:
                os.kill(os.getpid(), signal.SIGINT)  # the second press, on the way out
                time.sleep(5)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert done.returncode == 130, done.stderr
    assert "rows 1-2 are kept; run the same command again to go on" in done.stderr
    assert "Traceback" not in done.stderr, done.stderr
