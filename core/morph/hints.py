"""The close-match hint of an "unknown name" message: ``" (did you mean 'cap'?)"``.

One wording for every lookup by name that lists its candidates (asset catalogues, the assets
``geometry.wear`` names), so the messages read alike. difflib's similarity with its default cutoff
(0.6) decides what is close; :func:`morph.registry.closest_match` is the stricter one-answer rule
for plugin names, where a wrong suggestion ("sd21" for "sd15") would mislead.
"""

from __future__ import annotations

import difflib
from typing import Iterable

__all__ = ["did_you_mean"]


def did_you_mean(name: str, candidates: Iterable[str], n: int = 3) -> str:
    """``" (did you mean 'a' or 'b'?)"`` naming the up to ``n`` candidates closest to ``name``, or ``""``."""
    close = [repr(match) for match in difflib.get_close_matches(name, list(candidates), n=n)]
    if not close:
        return ""
    listed = close[0] if len(close) == 1 else f"{', '.join(close[:-1])} or {close[-1]}"
    return f" (did you mean {listed}?)"
