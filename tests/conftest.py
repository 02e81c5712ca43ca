"""Shared fixtures: the real data in ../shared (tests skip cleanly when it is absent)."""
from __future__ import annotations

import hashlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

# Tests that import opensim into the test process live in tests/opensim_inprocess/: opensim's bundled libcasadi
# breaks the casadi package for the rest of a process, so that folder runs in its own pytest process
# (tests/test_opensim_inprocess.py starts it).
if os.environ.get("TAKEOFF_OPENSIM_INPROCESS") != "1":
    collect_ignore = ["opensim_inprocess"]


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """Path to ../shared; skips the test when it is not there."""
    if not (SHARED / "data").is_dir():
        pytest.skip("../shared/data is absent (real-data tests need it)")
    return SHARED


@pytest.fixture(scope="session")
def pose2sim_demo(shared_dir) -> Path:
    return shared_dir / "data" / "pose2sim_demo"


@pytest.fixture(scope="session")
def dropjump(shared_dir) -> Path:
    return shared_dir / "data" / "dropjump_subject4"


def opensim_available() -> bool:
    return importlib.util.find_spec("opensim") is not None


requires_opensim = pytest.mark.skipif(not opensim_available(), reason="optional package opensim not installed")


def cached_model_path(osim: Path, cache_dir: Path, muscles: str = "none") -> Path:
    """Import ``osim`` once (needs opensim; run in a subprocess, since opensim cannot share a process with
    casadi) and cache the takeoff model file in pytest's cache, keyed by the .osim content, the model-file
    format version and the muscle selection. ``muscles``: "none" (skeleton only) or "all"."""
    from takeoff.model.model import VERSION
    from takeoff.model.osim_import import IMPORTER_VERSION

    key = hashlib.sha1(osim.read_bytes() + f"v{VERSION}:i{IMPORTER_VERSION}:{muscles}".encode()).hexdigest()[:16]
    out = cache_dir / f"{osim.stem}-{muscles}-{key}.json"
    if not out.exists():
        arg = "None" if muscles == "none" else repr(muscles)
        code = ("import sys; from takeoff.model import import_osim, save_model; "
                f"save_model(import_osim(sys.argv[1], muscles={arg}, check_poses=0), sys.argv[2])")
        tmp = out.with_suffix(".tmp.json")
        run = subprocess.run([sys.executable, "-c", code, str(osim), str(tmp)], capture_output=True, text=True,
                             timeout=3600)
        if run.returncode != 0:
            raise RuntimeError(f"importing {osim.name} failed:\n{run.stderr[-2000:]}")
        tmp.replace(out)
    return out


@pytest.fixture(scope="session")
def dropjump_model(dropjump, request):
    """The drop-jump subject's model (skeleton and lab markers), imported from its .osim once per cache."""
    # find_spec, not importorskip: importing opensim here would break casadi for the rest of the test process
    if not opensim_available():
        pytest.skip("optional package opensim not installed (model import)")
    from takeoff.model import load_model

    cache = Path(request.config.cache.mkdir("takeoff_models"))
    return load_model(cached_model_path(dropjump / "optimized_scale_and_markers.osim", cache))
