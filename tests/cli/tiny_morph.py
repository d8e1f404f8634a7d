"""``python -m tests.cli.tiny_morph ARGS``: morph's console script with the weight-free test plugins
registered (geometry ``tiny``, diffusion ``fake``), so that a test can run ``morph`` as a real process
(signals, exit codes, stderr) on runs that take a fraction of a second per step."""

from morph.registry import register_plugin
from morph.testing.fakes import FakeDiffusionPrior
from morph.testing.tiny_prior import TinyPrior

register_plugin("geometry", TinyPrior)
register_plugin("diffusion", FakeDiffusionPrior)

if __name__ == "__main__":
    from morph_cli.app import main

    main()
