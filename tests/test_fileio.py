"""Atomic writes: whole files or none, ordinary permissions, inputs protected."""
import os

import pytest

from takeoff.errors import InputError
from takeoff.fileio import atomic_path, atomic_write_text, refuse_to_overwrite_input


def test_atomic_write_replaces_whole_file_with_normal_mode(tmp_path):
    p = atomic_write_text(tmp_path / "a.txt", "new")
    assert p.read_text() == "new"
    umask = os.umask(0)
    os.umask(umask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~umask)


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "b.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert [f.name for f in tmp_path.iterdir()] == ["b.txt"]


def test_refuses_to_overwrite_input(tmp_path):
    f = tmp_path / "in.trc"
    f.write_text("x")
    with pytest.raises(InputError, match="overwrite"):
        refuse_to_overwrite_input(f, [f])


def test_an_unchanged_output_keeps_its_file(tmp_path):
    """A re-run's identical output leaves the file (and its modification time) alone; a changed one replaces it."""
    p = tmp_path / "out.csv"
    atomic_write_text(p, "a,b\n1,2\n")
    os.utime(p, (1_000_000_000, 1_000_000_000))
    before = p.stat()
    atomic_write_text(p, "a,b\n1,2\n")
    after = p.stat()
    assert (after.st_ino, after.st_mtime) == (before.st_ino, before.st_mtime)
    atomic_write_text(p, "a,b\n1,3\n")
    assert p.read_text() == "a,b\n1,3\n" and p.stat().st_mtime != before.st_mtime
    assert [f.name for f in tmp_path.iterdir()] == ["out.csv"]          # no temporary file left behind
