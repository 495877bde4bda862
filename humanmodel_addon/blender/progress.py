"""Progress shown while the pipeline runs: the window manager's bar, status-bar text, the log."""
from __future__ import annotations

import logging

import bpy

log = logging.getLogger(__name__)


class ProgressReporter:
    """Begin/update/end the progress bar and status text; safe in background mode (logs only)."""

    def __init__(self, context, total: float = 1.0):
        self.wm = context.window_manager
        self.workspace = getattr(context, "workspace", None)
        self.area = getattr(context, "area", None)
        self.interactive = not bpy.app.background and context.window is not None
        if self.interactive:
            self.wm.progress_begin(0.0, total)

    def update(self, fraction: float, text: str) -> None:
        log.info("%s (%.0f%%)", text, 100 * fraction)
        if not self.interactive:
            return
        self.wm.progress_update(fraction)
        if self.workspace is not None:
            self.workspace.status_text_set(f"HumanModel: {text}  (Esc to cancel)")
        if self.area is not None:
            self.area.header_text_set(f"HumanModel: {text}")

    def end(self) -> None:
        if not self.interactive:
            return
        self.wm.progress_end()
        if self.workspace is not None:
            self.workspace.status_text_set(None)
        if self.area is not None:
            self.area.header_text_set(None)
