"""What the fault tests share: run ``morph`` as the console script does, and fingerprint a folder.

They live in :mod:`morph_cli.testing`, where the plugins' own tests (which use no file of ``tests/``)
find them too; the suite's tests import them from here or from there alike.
"""

from __future__ import annotations

from morph_cli.testing import folder_hash, morph, one_line

__all__ = ["morph", "folder_hash", "one_line"]
