"""One exception hierarchy for every user-facing failure.

Every message says what was wrong (with the value) and what to do. The CLI prints
``MorphError`` messages without a traceback (``--debug`` shows it); anything else is a bug.
"""

from __future__ import annotations

__all__ = [
    "MorphError",
    "ConfigError",
    "PluginError",
    "PluginNotFoundError",
    "DuplicatePluginError",
    "PluginImportError",
    "PriorFileError",
    "TopologyMismatchError",
    "InvalidMeshError",
    "WeightsNotFoundError",
    "CheckpointError",
    "RendererUnavailableError",
    "OutputExistsError",
    "KernelRegistrationError",
    "RunError",
    "InputFileError",
    "DiskFullError",
    "FolderInUseError",
    "OutputPathError",
    "ControlCharacterError",
    "EmptyValueError",
    "EvaluationError",
    "RunFolderError",
    "ExportError",
    "UsageError",
    "MissingDependencyError",
    "ExternalToolError",
    "ServiceError",
    "PromptTableError",
    "BindingFileError",
]


class MorphError(Exception):
    """Base class of every error morph raises on purpose."""


class ConfigError(MorphError, ValueError):
    """A configuration key or value is invalid (unknown key, wrong type, bad file)."""


class PluginError(MorphError):
    """Something is wrong with a plugin: not installed, duplicated, broken or non-conforming."""


class PluginNotFoundError(PluginError, LookupError):
    """No installed plugin has the requested name."""


class DuplicatePluginError(PluginError):
    """Two distributions register the same plugin name in one group."""


class PluginImportError(PluginError, ImportError):
    """The selected plugin's module failed to import."""


class PriorFileError(MorphError):
    """A prior file is missing, truncated, foreign or of an unsupported version."""


class TopologyMismatchError(MorphError, ValueError):
    """Meshes that should share one topology do not (vertex or face counts differ)."""


class InvalidMeshError(MorphError, ValueError):
    """A mesh has non-finite vertices, no faces, or is otherwise unusable."""


class WeightsNotFoundError(MorphError, FileNotFoundError):
    """Model weights are not available locally and cannot be downloaded."""


class CheckpointError(MorphError):
    """A checkpoint is of the wrong kind, or has missing or unexpected keys."""


class RendererUnavailableError(MorphError, RuntimeError):
    """A renderer's system dependency (EGL, CUDA, …) is missing."""


class OutputExistsError(MorphError, FileExistsError):
    """An output folder exists and neither overwrite nor resume was asked for."""


class KernelRegistrationError(MorphError, ValueError):
    """A compiled kernel is registered without what the registry needs (its equivalence test case)."""


class RunError(MorphError, RuntimeError):
    """A run cannot continue (e.g. every step produced a non-finite gradient)."""


class InputFileError(MorphError, ValueError):
    """A file given as input (a motion clip, a prompt table, a mesh to score) cannot be used as it is."""


class DiskFullError(MorphError):
    """A write failed because the disk (or the user's quota) is full.

    Attributes:
        path: the file or folder being written.
        needed: bytes the write needs (an estimate; at least what was written before it failed).
        free: bytes free on that disk once the failed write was cleaned up.
    """

    def __init__(self, path, needed: int, free: int, fix: str = "", estimated: bool = True) -> None:
        self.path, self.needed, self.free = path, int(needed), int(free)
        amount = f"about {_amount(needed)}" if estimated else f"more than {_amount(needed)}"
        fix = fix or "free some space there, or choose a folder on another disk"
        super().__init__(f"the disk is full: writing {path} needs {amount} and {_amount(free)} are free; {fix}")
        self.estimated = estimated

    def with_fix(self, fix: str) -> "DiskFullError":
        """The same fault with another fix (e.g. the command that continues an interrupted run)."""
        return DiskFullError(self.path, self.needed, self.free, fix, self.estimated)


def _amount(size: int) -> str:
    """Bytes in the unit a person reads them in: "4 kB", "0.6 MB", "12.3 GB"."""
    if size < 100_000:
        return f"{size / 1e3:.0f} kB"
    if size < 10**9:
        return f"{size / 1e6:.1f} MB"
    return f"{size / 1e9:.1f} GB"


class EvaluationError(MorphError):
    """An evaluation (``morph eval``) cannot be made as asked: a baseline lacks a mesh for a prompt, a run failed."""


class FolderInUseError(OutputExistsError):
    """Another morph process holds the output folder's lock (``morph.owned_folder.claim_folder``)."""


class OutputPathError(MorphError, OSError):
    """An output path cannot be written at all: a file on the way, a read-only folder, ``/proc``."""


class ControlCharacterError(ConfigError):
    """A text value (prompt, template, path) holds a control character (ESC, BEL, U+0001, …)."""


class EmptyValueError(ConfigError):
    """A text value that must say something (a name, a path, an option's value) is empty."""


class RunFolderError(MorphError):
    """A run, animation or batch folder is missing, incomplete, damaged, or lacks a file the command
    needs (its completion marker, coefficients, field state, baked textures, index rows)."""


class ExportError(MorphError):
    """An export cannot be written as asked: a shape key named like an expression, a UDIM tile
    without its texture, an up axis or file suffix the format does not have."""


class UsageError(MorphError):
    """A command or call got arguments it cannot take: options that cannot be combined, a missing
    or out-of-range value, a name (slider, row, menu entry) that is not there, data of the wrong
    shape or range; the message says what to pass."""


class MissingDependencyError(MorphError):
    """An optional dependency is not installed (``ray``, ``pxr``, ``viser``, Node.js, the Khronos
    glTF validator); the message names how to install it."""


class ExternalToolError(MorphError):
    """An external tool morph runs (the Khronos glTF validator) failed on a file or took too long."""


class ServiceError(MorphError):
    """A service morph connects to or starts cannot be used: a Ray cluster that cannot be reached or
    is too small, a viewer port that is taken or cannot be listened on."""


class PromptTableError(InputFileError, ConfigError):
    """A prompt table (``morph batch`` / ``morph eval`` prompts, ``morph score --prompts`` or
    ``--compare``) cannot be read: missing, not UTF-8 text, bad CSV or JSON, a needed column missing,
    no rows (:mod:`morph.prompt_table`). Both an input-file and a configuration error, as the
    commands reading these tables raised either before."""


class BindingFileError(InvalidMeshError):
    """A malformed ``.mhclo``/``.proxy`` binding file (:mod:`morph.layers.binding`): names the file and line."""
