"""A jump's output files are replaced as a set: a run stopped while writing them leaves the earlier set whole."""
from __future__ import annotations

import pytest

from takeoff.pipeline import process


def _fake_writer(fail_after: int | None, produce=(".csv", "_id.sto", ".mcap")):
    def write(result, model, stem, ik, images, progress):
        for k, suffix in enumerate(produce):
            if fail_after is not None and k == fail_after:
                raise KeyboardInterrupt
            stem.with_name(stem.name + suffix).write_text(f"new {suffix}")
    return write


def test_an_interrupted_write_leaves_the_earlier_files_whole(tmp_path, monkeypatch):
    jumps = tmp_path / "jumps"
    jumps.mkdir()
    for suffix in (".csv", "_id.sto", ".mcap", "_so_activations.sto"):
        (jumps / f"A01_J1{suffix}").write_text(f"old {suffix}")
    monkeypatch.setattr(process, "_write_jump_files", _fake_writer(fail_after=2))
    with pytest.raises(KeyboardInterrupt):
        process.write_jump_outputs(None, None, jumps / "A01_J1", None, False)
    assert {p.name: p.read_text() for p in jumps.iterdir()} == {
        "A01_J1.csv": "old .csv", "A01_J1_id.sto": "old _id.sto", "A01_J1.mcap": "old .mcap",
        "A01_J1_so_activations.sto": "old _so_activations.sto"}            # nothing half new, no staging left
    monkeypatch.setattr(process, "_write_jump_files", _fake_writer(fail_after=None))
    process.write_jump_outputs(None, None, jumps / "A01_J1", None, False)
    # the set is replaced; the activations this run did not write (a model without muscles) are gone
    assert {p.name: p.read_text() for p in jumps.iterdir()} == {
        "A01_J1.csv": "new .csv", "A01_J1_id.sto": "new _id.sto", "A01_J1.mcap": "new .mcap"}


def test_a_rewritten_set_leaves_unchanged_files_alone(tmp_path, monkeypatch):
    """Files a re-run writes again byte for byte keep their modification time; changed ones are replaced."""
    import os

    jumps = tmp_path / "jumps"
    jumps.mkdir()
    monkeypatch.setattr(process, "_write_jump_files", _fake_writer(fail_after=None))
    process.write_jump_outputs(None, None, jumps / "A01_J1", None, False)
    for p in jumps.iterdir():
        os.utime(p, (1_000_000_000, 1_000_000_000))
    (jumps / "A01_J1.mcap").write_text("changed by hand")
    os.utime(jumps / "A01_J1.mcap", (1_000_000_000, 1_000_000_000))
    process.write_jump_outputs(None, None, jumps / "A01_J1", None, False)
    mtimes = {p.name: p.stat().st_mtime for p in jumps.iterdir()}
    assert mtimes["A01_J1.csv"] == mtimes["A01_J1_id.sto"] == 1_000_000_000
    assert mtimes["A01_J1.mcap"] != 1_000_000_000 and (jumps / "A01_J1.mcap").read_text() == "new .mcap"
    assert sorted(mtimes) == ["A01_J1.csv", "A01_J1.mcap", "A01_J1_id.sto"]      # no staging folder left


def test_the_output_folder_must_be_the_sessions_own(tmp_path):
    from types import SimpleNamespace

    from takeoff.errors import InputError
    from takeoff.pipeline.run import MARKER, claim_output_folder

    folder = tmp_path / "session"
    (folder / "keypoints").mkdir(parents=True)
    (folder / "session.toml").write_text("")
    session = SimpleNamespace(folder=folder, file=folder / "session.toml")
    for bad in (folder, folder / "keypoints", folder / "keypoints" / "A01_J1"):
        with pytest.raises(InputError, match="the session folder or one of its input folders"):
            claim_output_folder(bad, session)
    mine = tmp_path / "results"
    claim_output_folder(mine, session)                      # new: created and marked
    assert (mine / MARKER).read_text().strip() == "../session/session.toml"     # relative: it moves with them
    claim_output_folder(folder / "takeoff-results", session)   # the default, inside the session: fine
    user = tmp_path / "my_files"
    user.mkdir()
    (user / "A01_J1.csv").write_text("hand-digitised")
    with pytest.raises(InputError, match="holds files takeoff did not write") as err:
        claim_output_folder(user, session)
    assert err.value.path == user.resolve() and (user / "A01_J1.csv").read_text() == "hand-digitised"
    other_folder = tmp_path / "other"
    other_folder.mkdir()
    (other_folder / "session.toml").write_text("")
    other = SimpleNamespace(folder=other_folder, file=other_folder / "session.toml")
    with pytest.raises(InputError, match="holds the results of another session"):
        claim_output_folder(mine, other)
    import shutil                                           # the session and its results copied together: fine

    shutil.copytree(folder, tmp_path / "copy" / "session")
    shutil.copytree(mine, tmp_path / "copy" / "results")
    copied = SimpleNamespace(folder=tmp_path / "copy" / "session", file=tmp_path / "copy" / "session" / "session.toml")
    claim_output_folder(tmp_path / "copy" / "results", copied)

    old = tmp_path / "old_results"                          # an earlier version's folder: adopted
    old.mkdir()
    (old / "run.log").write_text("takeoff run of session 'x' (/x), 2026-01-01\n")
    claim_output_folder(old, session)
    assert (old / MARKER).is_file()
