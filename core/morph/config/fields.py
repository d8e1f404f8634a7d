"""One place per config key: its type, default, range, example and description, on the dataclass field.

A config dataclass declares a bounded field with :func:`setting`; its description stays the
comment on (or above) the line, which :mod:`morph.config.describe` reads::

    @dataclass
    class OptimConfig:
        iterations: int = setting(7000, low=1, example="-n 500")  # optimisation steps

:func:`morph.config.checks.check_ranges` walks the dataclasses of a resolved config (the core
sections and the selected plugins' ``Config``) and refuses a value outside its range;
``--describe`` shows the range and, for an enumerated field (an :class:`enum.StrEnum`), its
choices. Plugins declare ranges the same way (``from morph.config import setting``).
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["setting", "ValueRange", "value_range", "choices", "StrEnum", "MAX_IMAGE_SIDE"]


class _StrEnum(str, enum.Enum):
    """Python 3.11's :class:`enum.StrEnum` for Python 3.10 (morph supports 3.10): members are
    ``str``, and ``str()`` and ``format()`` give the value (``f"{ObjectiveName.sds}"`` is ``sds``)."""

    __str__ = str.__str__
    __format__ = str.__format__


#: the base of every enumerated setting (``class RigName(StrEnum): anny = "anny"``); name each
#: member after its value, since omegaconf reads and writes an Enum field by member name
StrEnum = getattr(enum, "StrEnum", _StrEnum)

#: largest side, in pixels, of one rendered view (turntable, preview, optimisation resolution)
MAX_IMAGE_SIDE = 2048

_KEY = "morph.range"


@dataclass(frozen=True)
class ValueRange:
    """``low`` <= value (<= ``high`` unless None); ``example``: how a user sets it, "" for ``KEY=DEFAULT``."""

    low: float
    high: float | None = None
    example: str = ""

    def words(self) -> str:
        """``at least 1`` / ``from 8 to 2048``."""
        return f"at least {self.low:g}" if self.high is None else f"from {self.low:g} to {self.high:g}"

    def contains(self, value: float) -> bool:
        return value >= self.low and (self.high is None or value <= self.high)


def setting(default: Any = dataclasses.MISSING, *, default_factory: Callable[[], Any] | Any = dataclasses.MISSING,
            low: float | None = None, high: float | None = None, example: str = "") -> Any:
    """A dataclass field with its range: ``dataclasses.field(default=…, metadata=…)``.

    ``low``/``high``: the smallest and largest value a run can use (``high=None``: no upper
    bound); ``example``: how a user sets the key in an error message (default ``KEY=DEFAULT``).
    """
    metadata = {} if low is None else {_KEY: ValueRange(low, high, example)}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


def value_range(field: dataclasses.Field) -> ValueRange | None:
    """The range :func:`setting` declared on ``field``, or None."""
    return field.metadata.get(_KEY)


def choices(annotation: Any) -> list[str] | None:
    """The values of an enumerated field's type (a ``StrEnum``), or None for any other type."""
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return [str(member.value) for member in annotation]
    return None
