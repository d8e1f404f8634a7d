"""``morph view BATCH_DIR``: the rows of a batch (thumbnail, prompt, status, MV-CLIP), each one click from its viewer.

Rows come from ``index.jsonl`` (a row's state is its last record, as ``morph batch`` reads it);
the thumbnail is the front view (albedo) of the row's ``turntable.png``, grey when the row has
none. Opening a row replaces the asset shown with a :class:`~morph.view.run_view.RunView` of its
run folder (read-only while it is incomplete).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..batch.index import INDEX_NAME, BatchIndex
from ..errors import MorphError, RunFolderError, UsageError
from .run_view import RunView

__all__ = ["Gallery", "GalleryRow", "batch_rows", "is_batch_folder"]

_THUMBNAIL = 96
_MISSING = (200, 200, 200)


def is_batch_folder(path: str | Path) -> bool:
    return (Path(path) / INDEX_NAME).is_file()


@dataclass(frozen=True)
class GalleryRow:
    row: int
    prompt: str
    status: str
    folder: Path
    score: dict | None = None

    @property
    def caption(self) -> str:
        score = ""
        if self.score:
            score = " · MV-CLIP " + ", ".join(f"{k} {float(v):.3f}" for k, v in self.score.items())
        return f"**{self.row:04d}** {self.prompt} — {self.status}{score}"


def batch_rows(batch_dir: str | Path) -> list[GalleryRow]:
    """Every row of the batch, in row order, from the last record of each in ``index.jsonl``."""
    batch_dir = Path(batch_dir)
    latest = BatchIndex(batch_dir / INDEX_NAME).latest()
    rows = []
    for row, record in sorted(latest.items()):
        name = str(record.get("name", ""))
        output = Path(str(record.get("output") or name))
        # the index records where the row was written; a batch folder copied elsewhere keeps its names
        folder = output if output.is_dir() else batch_dir / (name or output.name)
        rows.append(GalleryRow(int(row), str(record.get("prompt", "")), str(record.get("status", "")), folder,
                               record.get("score") or None))
    return rows


def thumbnail(folder: Path, size: int = _THUMBNAIL) -> np.ndarray:
    """uint8 [size, size, 3]: the front albedo view of ``folder/turntable.png``, grey without one."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(folder / "turntable.png") as sheet:
            side = sheet.height // 2  # the sheet is 4 views wide and 2 rows (albedo, textureless) high
            front = sheet.convert("RGB").crop((0, 0, side, side)).resize((size, size))
            return np.asarray(front)
    except (OSError, UnidentifiedImageError):
        return np.full((size, size, 3), _MISSING, np.uint8)


class Gallery:
    """The batch's rows in the GUI; ``open(row)`` shows one of them."""

    def __init__(self, server: Any, batch_dir: str | Path, components: int = 10):
        self.server, self.batch_dir, self.components = server, Path(batch_dir), components
        self.rows = batch_rows(self.batch_dir)
        if not self.rows:
            raise RunFolderError(f"{self.batch_dir / INDEX_NAME} lists no rows; run `morph batch PROMPTS -o "
                             f"{self.batch_dir}` first")
        self.view: RunView | None = None
        self.status = None
        gui = server.gui
        with gui.add_folder(f"Batch {self.batch_dir.name} ({len(self.rows)} rows)"):
            self.status = gui.add_markdown("Pick a row to open it.")
            self.thumbnails, self.captions, self.open_buttons = [], [], []
            for entry in self.rows:
                self.thumbnails.append(gui.add_image(thumbnail(entry.folder), label=f"{entry.row:04d}", format="png"))
                self.captions.append(gui.add_markdown(entry.caption))
                button = gui.add_button(f"Open {entry.row:04d}",
                                        disabled=not (entry.folder / "coefficients.json").is_file())
                button.on_click(lambda _, row=entry.row: self._open_clicked(row))
                self.open_buttons.append(button)

    def _open_clicked(self, row: int) -> None:
        try:
            self.open(row)
        except MorphError as exc:  # a damaged row folder: say so in the panel, keep serving
            self.status.content = f"**Cannot open row {row:04d}:** {exc}"

    def open(self, row: int) -> RunView:
        """Show row ``row`` (its index number) in place of the asset shown so far."""
        entry = next((e for e in self.rows if e.row == row), None)
        if entry is None:
            raise UsageError(f"batch {self.batch_dir} has no row {row}; its rows are {[e.row for e in self.rows]}")
        if self.view is not None:
            self.view.close()
            self.view = None
        self.view = RunView(self.server, entry.folder, self.components)
        self.status.content = f"Showing row {entry.row:04d}: {entry.prompt}"
        return self.view
