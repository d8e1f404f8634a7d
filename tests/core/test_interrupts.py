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
