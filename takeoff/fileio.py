"""Atomic writes: outputs appear whole or not at all, and inputs are never overwritten."""
from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    Use for writers that want a file name (e.g. ``np.savez``, ``fig.savefig``). On an exception the
    temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files: give the result the permissions a plain open() would (0666 & ~umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, (stat.S_IRUSR | stat.S_IWUSR | stat.S_IRGRP | stat.S_IWGRP | stat.S_IROTH | stat.S_IWOTH)
                 & ~umask)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def refuse_to_overwrite_input(out: str | Path, inputs: list[str | Path]) -> None:
    """Raise ``InputError`` if ``out`` is the same file as one of ``inputs``."""
    from takeoff.errors import InputError

    out = Path(out).resolve()
    for p in inputs:
        if Path(p).resolve() == out:
            raise InputError("refusing to overwrite an input file; choose another --out", out)


def read_text(path: str | Path, what: str, error=None, encoding: str = "utf-8") -> str:
    """The text of ``path``; ``error`` (an exception class taking (message, path), default InputError) naming
    the file otherwise: "<what> not found" or "unreadable <what> (<reason>)"."""
    from takeoff.errors import InputError

    error = error or InputError
    path = Path(path)
    try:
        return path.read_text(encoding=encoding)
    except FileNotFoundError:
        raise error(f"{what} not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"unreadable {what} ({exc})", path) from None


def read_csv_rows(path: str | Path, columns: tuple[str, ...], what: str = "CSV"):
    """Rows of a CSV whose header must be exactly ``columns`` (case and spaces ignored): a list of
    ``(line_number, fields)`` with blank lines skipped and every row checked to have ``len(columns)`` fields.
    InputError naming the file (and the line) otherwise; ``what`` names the kind of file in the messages."""
    import csv
    import io

    from takeoff.errors import InputError

    path = Path(path)
    text = read_text(path, what, encoding="utf-8-sig")
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(h.strip().lower() for h in header) != tuple(columns):
        found = ",".join(header) if header else "an empty file"
        raise InputError(f"expected columns {','.join(columns)}, found {found}", path)
    rows = []
    for line_no, row in enumerate(reader, 2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(columns):
            raise InputError(f"line {line_no}: expected {len(columns)} fields, found {len(row)}", path)
        rows.append((line_no, row))
    return rows
