"""Atomic writes: outputs appear whole or not at all, and inputs are never overwritten."""
from __future__ import annotations

import contextlib
import filecmp
import os
import stat
import tempfile
from pathlib import Path
from typing import Iterator


def _existing_ancestor(path: Path) -> Path:
    """The nearest of ``path`` and its parents that exists (file or folder)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _reason(exc: OSError, path: Path) -> str:
    """Why writing ``path`` failed, in words (for an ``OutputError``)."""
    if isinstance(exc, PermissionError):
        return "permission denied"
    if isinstance(exc, (NotADirectoryError, FileExistsError)):
        blocker = _existing_ancestor(path.parent)
        if blocker.exists() and not blocker.is_dir():
            return f"{blocker} is a file, not a folder"
    return (exc.strerror or str(exc)).lower()


def output_error(exc: OSError, path: str | Path):
    """An ``OutputError`` naming ``path`` for the OSError that stopped its writing."""
    from takeoff.errors import OutputError

    path = Path(path)
    if isinstance(exc, IsADirectoryError):
        return OutputError("is a folder, expected a file path", path)
    return OutputError(f"cannot write: {_reason(exc, path)}", path)


def same_bytes(a: Path, b: Path) -> bool:
    """Whether file ``b`` exists and holds exactly ``a``'s bytes (False on any error reading it)."""
    try:
        return b.is_file() and a.stat().st_size == b.stat().st_size and filecmp.cmp(a, b, shallow=False)
    except OSError:
        return False


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``, unless ``path`` already
    holds exactly those bytes (a re-run's unchanged output keeps its file and modification time, so tools that
    sync or watch the results see only what changed).

    Use for writers that want a file name (e.g. ``np.savez``, ``fig.savefig``). On an exception the
    temporary file is removed and ``path`` is left as it was. OSErrors of the folder, the temporary file or the
    rename become an ``OutputError`` naming ``path``.
    """
    path = Path(path)
    if path.is_dir():
        raise output_error(IsADirectoryError(), path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    except OSError as exc:
        raise output_error(exc, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        try:
            yield tmp_path
        except OSError as exc:     # the writer failed on the temporary file (e.g. disk full): name the output
            if exc.filename is None or Path(exc.filename) != tmp_path:
                raise
            raise output_error(exc, path) from None
        if same_bytes(tmp_path, path):
            return
        # mkstemp creates 0600 files: give the result the permissions a plain open() would (0666 & ~umask)
        umask = os.umask(0)
        os.umask(umask)
        try:
            os.chmod(tmp_path, (stat.S_IRUSR | stat.S_IWUSR | stat.S_IRGRP | stat.S_IWGRP | stat.S_IROTH
                                | stat.S_IWOTH) & ~umask)
            os.replace(tmp_path, path)
        except OSError as exc:
            raise output_error(exc, path) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _check_writable(folder: Path, path: Path) -> None:
    """OutputError naming ``path`` unless ``folder`` (the folder ``path`` goes in) exists or can be made, and
    takes a file: tried with a real temporary file, since mode bits say nothing when running as root."""
    from takeoff.errors import OutputError

    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise OutputError(f"cannot write: {base} is a file, not a folder", path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".takeoff-write-test.", dir=base)
    except OSError as exc:
        raise output_error(exc, path) from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path: str | Path) -> None:
    """Fail early (OutputError naming ``path``) if a file cannot be written at ``path``: it is a folder, or its
    folder cannot be created or written."""
    path = Path(path)
    if path.is_dir():
        raise output_error(IsADirectoryError(), path)
    _check_writable(path.parent, path)


def check_output_folder(path: str | Path) -> None:
    """Fail early (OutputError naming ``path``) if ``path`` is a file, or cannot be created or written."""
    from takeoff.errors import OutputError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError("is a file, expected a folder", path)
    _check_writable(path, path)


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


def refuse_to_overwrite_input(out: str | Path, inputs: list[str | Path | None], folder: bool = False) -> None:
    """Raise ``InputError`` if writing ``out`` could replace one of ``inputs`` (files or folders; None skipped).

    A file ``out`` is refused when it is an input, or an existing file inside an input folder (at any depth). A
    folder ``out`` (``folder=True``) is refused when it is an input, or is (inside) an input folder and holds
    files, which its outputs could replace.
    """
    from takeoff.errors import InputError

    given, out = Path(out), Path(out).resolve()
    for p in inputs:
        if p is None:
            continue
        folder_in = Path(p)
        p = folder_in.resolve()
        if p == out and not (folder and p.is_dir()):
            raise InputError("refusing to overwrite an input file; choose another --out", given)
        if not p.is_dir() or not out.is_relative_to(p):
            continue
        if folder and out.is_dir() and any(f.is_file() for f in out.iterdir()):
            where = "is the input folder" if out == p else f"is inside the input folder {folder_in}"
            raise InputError(f"refusing to write into this folder: it {where}, whose files the outputs could "
                             "replace; choose another folder", given)
        if not folder and out.is_file():
            raise InputError(f"refusing to overwrite a file of the input folder {folder_in}; choose another path",
                             given)


def refuse_same_outputs(outputs: dict[str, str | Path | None]) -> None:
    """Raise ``InputError`` if two outputs (option -> path; None skipped) are the same path."""
    from takeoff.errors import InputError

    seen: dict[Path, str] = {}
    for option, p in outputs.items():
        if p is None:
            continue
        key = Path(p).resolve()
        if key in seen:
            raise InputError(f"given to both {seen[key]} and {option}: one would overwrite the other; "
                             "choose different paths", p)
        seen[key] = option


def check_outputs(files: dict[str, str | Path | None] | None = None,
                  folders: dict[str, str | Path | None] | None = None,
                  inputs: list[str | Path | None] = ()) -> None:
    """Every check of a command's outputs, before its work: no two outputs on one path, no input overwritten,
    each output writable (``files`` and ``folders``: option -> path, None skipped)."""
    files, folders = files or {}, folders or {}
    refuse_same_outputs({**files, **folders})
    for group, is_folder in ((files, False), (folders, True)):
        for p in group.values():
            if p is not None:
                refuse_to_overwrite_input(p, list(inputs), folder=is_folder)
                (check_output_folder if is_folder else check_output_file)(p)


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
