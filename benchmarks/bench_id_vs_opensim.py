"""Inverse dynamics with the measured GRF on the real drop jump vs OpenSim 4.6's ID of the same trial.

    python benchmarks/bench_id_vs_opensim.py [--model MODEL.json] [--json OUT]

Data: ../shared/data/dropjump_subject4 (DJ1_ik.mot, DJ1_grf.mot with plates 1 = calcn_r, 2 = calcn_l as in
opensim_reference/DJ1_external_loads.xml, optimized_scale_and_markers.osim imported by takeoff). Coordinates
filtered at 12 Hz as OpenSim's ID tool does (takeoff.dynamics.filtering.opensim_coordinate_filter). Prints the
RMS difference in 1.45-2.15 s as N·m and as % of the peak |OpenSim| value, per coordinate, and the run time.
The reference .sto has 403 rows (0-4.02 s: OpenSim writes its padded range); rows are matched by time.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time as _time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "dropjump_subject4"
WINDOW = (1.45, 2.15)
COMPARED = ("hip_flexion_r_moment", "hip_adduction_r_moment", "knee_angle_r_moment", "ankle_angle_r_moment",
            "hip_flexion_l_moment", "hip_adduction_l_moment", "knee_angle_l_moment", "ankle_angle_l_moment")
EXTRA = ("hip_rotation_r_moment", "hip_rotation_l_moment", "subtalar_angle_r_moment", "lumbar_extension_moment",
         "pelvis_tilt_moment", "pelvis_tx_force", "pelvis_ty_force", "pelvis_tz_force")


def dropjump_model(model_json: str | None = None):
    """The imported drop-jump model: ``model_json`` if given, else imported once (subprocess: opensim) and
    cached in ~/.cache/takeoff keyed by the .osim content and the model format version."""
    from takeoff.model import load_model
    from takeoff.model.model import VERSION

    if model_json:
        return load_model(model_json)
    osim = DATA / "optimized_scale_and_markers.osim"
    key = hashlib.sha1(osim.read_bytes() + f"v{VERSION}".encode()).hexdigest()[:16]
    out = Path.home() / ".cache" / "takeoff" / f"{osim.stem}-{key}.json"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        print(f"importing {osim.name} (once; cached in {out}) ...", file=sys.stderr)
        code = ("import sys; from takeoff.model import import_osim, save_model; "
                "save_model(import_osim(sys.argv[1], muscles=None, check_poses=0), sys.argv[2])")
        subprocess.run([sys.executable, "-c", code, str(osim), str(out)], check=True, capture_output=True)
    return load_model(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", help="takeoff model .json of optimized_scale_and_markers.osim (else imported)")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"no data at {DATA}", file=sys.stderr)
        return 2
    from takeoff.dynamics import inverse_dynamics, read_grf_mot
    from takeoff.dynamics.filtering import opensim_coordinate_filter
    from takeoff.dynamics.grf_files import resample_loads
    from takeoff.kinematics.motion import read_motion
    from takeoff.opensim_files import read_storage

    model = dropjump_model(args.model)
    time, q = read_motion(DATA / "DJ1_ik.mot", model)
    q_f, qd, qdd = opensim_coordinate_filter(q, time, 12.0)
    t_grf, loads = read_grf_mot(DATA / "DJ1_grf.mot", "1:calcn_r,2:calcn_l")
    loads = resample_loads(t_grf, loads, time)
    t0 = _time.perf_counter()
    res = inverse_dynamics(model, q_f, qd, qdd, grf=loads)
    elapsed = _time.perf_counter() - t0
    ref = read_storage(DATA / "opensim_reference" / "DJ1_id.sto")
    w = (time >= WINDOW[0] - 1e-9) & (time <= WINDOW[1] + 1e-9)
    rows = np.searchsorted(ref.time, time[w] - 1e-6)
    figs = {"window_s": WINDOW, "frames": int(w.sum()), "id_seconds": elapsed, "columns": {}}
    print(f"ID vs OpenSim 4.6, DJ1, {WINDOW[0]}-{WINDOW[1]} s ({w.sum()} frames), measured GRF, 12 Hz filter")
    print(f"{'column':28s} {'RMS diff':>10s} {'peak |ref|':>11s} {'% of peak':>10s}")
    worst = 0.0
    for name in COMPARED + EXTRA:
        a, b = res.joint_moments[name][w], ref.column(name)[rows]   # OpenSim ID: each joint's own torque
        rms = float(np.sqrt(np.mean((a - b) ** 2)))
        peak = float(np.max(np.abs(b)))
        pct = 100 * rms / peak
        if name in COMPARED:
            worst = max(worst, pct)
        figs["columns"][name] = {"rms": rms, "peak": peak, "pct_of_peak": pct}
        unit = "N" if name.endswith("_force") else "N·m"
        print(f"{name:28s} {rms:8.2f} {unit:3s} {peak:8.1f} {pct:9.2f} %{'  *' if name in COMPARED else ''}")
    figs["worst_compared_pct"] = worst
    print(f"worst of the 8 compared (*) moments: {worst:.2f} % of peak (target <= 5 %)")
    print(f"inverse dynamics of {len(time)} frames: {elapsed * 1000:.0f} ms (2 shared cores, under load)")
    if args.json:
        Path(args.json).write_text(json.dumps(figs, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
