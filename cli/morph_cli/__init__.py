"""The ``morph`` command line (Typer). Commands are thin: parse, call one core function, print."""

from morph.threads import prepare_environment

# Before any command imports torch or numba: their OpenMP runtimes read the wait policy once, at
# load, and spinning idle threads make a run collapse beside a busy process (see morph.threads).
prepare_environment()
