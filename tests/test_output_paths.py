"""Outputs: clear errors for unwritable paths, checked before the work; inputs (files or folders) never
overwritten; two outputs never on one path; `takeoff log` on a file that is not a result."""
from __future__ import annotations

import tempfile

import pytest

import cli
from takeoff.errors import InputError, OutputError
from takeoff.fileio import (atomic_path, atomic_write_text, check_output_file, check_output_folder,
                            refuse_same_outputs, refuse_to_overwrite_input)

CSV = "frame,keypoint,x,y,confidence\n0,nose,1,2,0.9\n"


@pytest.fixture
def afile(tmp_path):
    """A regular file: paths below it give NotADirectoryError, as a folder it is wrong."""
    f = tmp_path / "afile"
    f.write_text("user data")
    return f


@pytest.fixture
def no_write(monkeypatch):
    """Every temporary file fails as in a read-only folder (chmod does not stop root)."""
    def deny(*args, **kwargs):
        raise PermissionError(13, "Permission denied", kwargs.get("dir"))
    monkeypatch.setattr(tempfile, "mkstemp", deny)


@pytest.fixture
def junk_trc(tmp_path):
    """A markers file ik cannot read: an output error instead of its error shows the outputs came first."""
    f = tmp_path / "junk.trc"
    f.write_text("not a trc\n")
    return f


def _err(capsys) -> str:
    return capsys.readouterr().err


# --- fileio --------------------------------------------------------------------------------------------------------

def test_atomic_path_under_a_file_is_an_output_error(afile):
    with pytest.raises(OutputError, match="afile is a file, not a folder") as e:
        atomic_write_text(afile / "x.mot", "data")
    assert e.value.path == afile / "x.mot"
    assert afile.read_text() == "user data"


def test_atomic_path_on_a_folder_and_denied(tmp_path, no_write):
    (tmp_path / "adir").mkdir()
    with pytest.raises(OutputError, match="adir: is a folder, expected a file path"):
        atomic_write_text(tmp_path / "adir", "data")
    with pytest.raises(OutputError, match="x.txt: cannot write: permission denied"):
        atomic_write_text(tmp_path / "x.txt", "data")


def test_atomic_path_failed_rename_names_the_output(tmp_path, monkeypatch):
    import os

    def fail(src, dst):
        raise OSError(28, "No space left on device", src)
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="out.txt: cannot write: no space left on device"):
        with atomic_path(tmp_path / "out.txt") as tmp:
            tmp.write_text("x")
    assert list(tmp_path.iterdir()) == []        # no temporary file left


def test_check_output_file_and_folder(tmp_path, afile):
    (tmp_path / "adir").mkdir()
    with pytest.raises(OutputError, match="is a folder, expected a file path"):
        check_output_file(tmp_path / "adir")
    with pytest.raises(OutputError, match="afile is a file, not a folder"):
        check_output_file(afile / "sub" / "x.mot")
    with pytest.raises(OutputError, match="afile: is a file, expected a folder"):
        check_output_folder(afile)
    check_output_file(tmp_path / "new" / "deeper" / "x.mot")       # fine, and nothing is created
    check_output_folder(tmp_path / "res")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]


def test_check_output_denied(tmp_path, no_write):
    with pytest.raises(OutputError, match="res: cannot write: permission denied"):
        check_output_folder(tmp_path / "res")


def test_refuse_files_inside_input_folders(tmp_path):
    kp = tmp_path / "kp"
    (kp / "cam01_json").mkdir(parents=True)
    inner = kp / "cam01_json" / "f0.json"
    inner.write_text("{}")
    with pytest.raises(InputError, match="input folder"):
        refuse_to_overwrite_input(inner, [kp])
    refuse_to_overwrite_input(kp / "cam01_json" / "new.json", [kp])   # a new file replaces nothing
    with pytest.raises(InputError, match="is the input folder"):
        refuse_to_overwrite_input(kp / "cam01_json", [kp / "cam01_json"], folder=True)
    with pytest.raises(InputError, match="inside the input folder"):
        refuse_to_overwrite_input(kp / "cam01_json", [kp], folder=True)
    refuse_to_overwrite_input(tmp_path, [kp], folder=True)             # the input lies below: nothing replaced
    refuse_to_overwrite_input(kp / "empty", [kp], folder=True)


def test_refuse_same_outputs(tmp_path):
    refuse_same_outputs({"--out": tmp_path / "a", "--csv": None, "--summary-json": tmp_path / "b"})
    with pytest.raises(InputError, match="both --out and --summary-json"):
        refuse_same_outputs({"--out": tmp_path / "a", "--summary-json": tmp_path / "." / "a"})


# --- commands: checked before the work -----------------------------------------------------------------------------

def test_ik_out_on_a_folder_before_the_work(tmp_path, junk_trc, capsys):
    (tmp_path / "adir").mkdir()
    assert cli.main(["ik", "--model", "default", "--markers", str(junk_trc), "--out", str(tmp_path / "adir")]) == 1
    assert "takeoff ik: error: " in (err := _err(capsys)) and "adir: is a folder, expected a file path" in err


def test_ik_out_under_a_file_and_denied(tmp_path, afile, junk_trc, capsys, monkeypatch):
    assert cli.main(["ik", "--model", "default", "--markers", str(junk_trc), "--out", str(afile / "x.mot")]) == 1
    assert "afile is a file, not a folder" in _err(capsys)
    monkeypatch.setattr(tempfile, "mkstemp", lambda **kw: (_ for _ in ()).throw(PermissionError(13, "denied")))
    assert cli.main(["ik", "--model", "default", "--markers", str(junk_trc), "--out", str(tmp_path / "q.mot")]) == 1
    assert "q.mot: cannot write: permission denied" in _err(capsys)


def test_ik_two_outputs_on_one_path_a3(tmp_path, junk_trc, capsys):
    out = tmp_path / "ik.mot"
    assert cli.main(["ik", "--model", "default", "--markers", str(junk_trc), "--out", str(out),
                     "--summary-json", str(out)]) == 1
    assert "given to both --out and --summary-json" in _err(capsys)
    assert not out.exists()


def test_init_process_so_model_import_on_a_file(tmp_path, afile, capsys):
    assert cli.main(["init", str(afile)]) == 1
    assert "afile: is a file, expected a folder" in _err(capsys)
    assert cli.main(["init", str(afile / "sess")]) == 1
    assert "afile is a file, not a folder" in _err(capsys)
    assert cli.main(["process", str(tmp_path / "no_session"), "--out", str(afile)]) == 1
    assert "afile: is a file, expected a folder" in _err(capsys)
    junk = tmp_path / "m.osim"
    junk.write_text("<junk/>")
    (tmp_path / "adir").mkdir()
    assert cli.main(["model", "import", str(junk), "--out", str(tmp_path / "adir")]) == 1
    assert "adir: is a folder, expected a file path" in _err(capsys)
    assert cli.main(["so", "--model", str(junk), "--motion", str(junk), "--id", str(junk), "--out", str(afile)]) != 0
    assert "afile: is a file, expected a folder" in _err(capsys)
    assert afile.read_text() == "user data"


def test_main_turns_an_oserror_into_one_line(monkeypatch, capsys):
    def fail(args):
        raise PermissionError(13, "Permission denied", "/x/out.mcap")
    monkeypatch.setattr("takeoff.outputs.cli.run_log", fail)
    assert cli.main(["log", "r.npz", "--out", "o.mcap"]) == 1
    assert _err(capsys).strip() == "takeoff log: error: /x/out.mcap: permission denied"


# --- inputs never overwritten --------------------------------------------------------------------------------------

def _keypoint_folder(tmp_path):
    kp = tmp_path / "kp"
    kp.mkdir()
    for cam in ("cam1", "cam2"):
        (kp / f"{cam}.csv").write_text(CSV)
    return kp


def test_triangulate_output_inside_a_keypoints_folder_a1(tmp_path, capsys):
    kp = tmp_path / "kp"
    (kp / "cam01_json").mkdir(parents=True)
    (kp / "cam02_json").mkdir()
    target = kp / "cam01_json" / "cam01_000000000000_keypoints.json"
    target.write_text('{"people": []}')
    cams = tmp_path / "cams.toml"
    cams.write_text("")
    assert cli.main(["triangulate", "--cameras", str(cams), "--keypoints", str(kp), "--out", str(tmp_path / "t.trc"),
                     "--summary-json", str(target)]) == 1
    assert "refusing to overwrite a file of the input folder" in (err := _err(capsys)) and str(target) in err
    assert cli.main(["triangulate", "--cameras", str(cams), "--keypoints", str(kp / "cam01_json"),
                     str(kp / "cam02_json"), "--out", str(target)]) == 1
    assert "refusing to overwrite" in _err(capsys)
    assert target.read_text() == '{"people": []}'


def test_pose_import_out_is_the_keypoints_folder_a2(tmp_path, capsys):
    kp = _keypoint_folder(tmp_path)
    vids = tmp_path / "vids"
    vids.mkdir()
    for cam in ("cam1", "cam2"):
        (vids / f"{cam}.mp4").write_bytes(b"")
    assert cli.main(["pose", str(vids), "--backend", "import", "--keypoints", str(kp), "--out", str(kp)]) == 1
    assert f"{kp}: refusing to write into this folder: it is the input folder" in _err(capsys)
    assert (kp / "cam1.csv").read_text() == CSV and not (kp / "pose_summary.json").exists()


def test_sync_out_is_the_keypoints_folder(tmp_path, capsys):
    kp = _keypoint_folder(tmp_path)
    assert cli.main(["sync", "--keypoints", str(kp), "--method", "fixed", "--out", str(kp)]) == 1
    assert "is the input folder" in _err(capsys)
    assert (kp / "cam1.csv").read_text() == CSV


# --- takeoff log ---------------------------------------------------------------------------------------------------

def test_log_on_files_that_are_not_results(tmp_path, capsys):
    from example_result import example_result

    from takeoff.outputs import save_result

    good = save_result(example_result(n=10), tmp_path / "J1.result.npz")
    bad = {"trunc.result.npz": good.read_bytes()[:300], "J1.csv": b"time,x\n0,1\n", "empty.npz": b""}
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
        assert cli.main(["log", str(tmp_path / name), "--out", str(tmp_path / "o.mcap")]) == 1
        err = _err(capsys)
        assert f"{name}: not a takeoff result file (expected the .result.npz a run writes)" in err
        assert "pickle" not in err and "Traceback" not in err
    assert not (tmp_path / "o.mcap").exists()


@pytest.mark.parametrize("scale", ["-1", "0", "1.5"])
def test_log_image_scale_out_of_range(tmp_path, capsys, scale):
    assert cli.main(["log", str(tmp_path / "r.npz"), "--out", str(tmp_path / "o.mcap"), "--image-scale", scale]) == 1
    assert "--image-scale must be > 0 and <= 1" in _err(capsys)
