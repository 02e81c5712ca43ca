"""Errors the user can act on: each names the file (or item) and what was expected."""
from __future__ import annotations

from pathlib import Path


class TakeoffError(Exception):
    """Base class for every error caused by the user's input.

    ``path`` is the file or folder concerned (or None); ``str(err)`` starts with it, so the CLI can print one
    clear line: ``cam02.csv: expected columns frame,keypoint,x,y,confidence, found frame,x,y``.
    """

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        self.message = message
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


class InputError(TakeoffError):
    """A file or value given by the user is missing, unreadable or malformed."""


class ModelError(TakeoffError):
    """The musculoskeletal model lacks something a stage needs (e.g. muscles, a marker, a coordinate)."""


class CalibrationError(TakeoffError):
    """Camera calibration is impossible or inconsistent (too few / coplanar points, unknown camera)."""


class OutputError(TakeoffError):
    """An output cannot be written where the user asked (permission, a folder given for a file, ...)."""
