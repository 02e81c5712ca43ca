"""The peak knee extension velocity per demo jump: the truth's, the truth's own knee angle low-passed as the
pipeline low-passes its IK for the inverse dynamics (each jump's ``filter_cutoff_hz``, the push and the flight
apart at release: a 4-6 Hz low-pass reads that peak 16-21 % low), and the pipeline's figure (from the posture of
the smoothed IK, before that low-pass).

    python benchmarks/bench_knee_velocity_filter.py [--demo DIR]   (DIR: a ``takeoff demo --out DIR`` folder;
                                                                      default: run the demo)
"""
from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def compare(demo: Path) -> None:
    import aero_db
    import pandas as pd

    from takeoff.kinematics.filtering import derivatives
    from takeoff.outputs.figures import kinematic_figures

    summary = pd.read_csv(demo / "results" / "session_summary.csv")
    print("jump     cutoff Hz  truth deg/s  truth low-passed  pipeline")
    for _, row in summary.iterrows():
        key = f"{row['athlete']}_{row['jump']}"
        t = np.load(demo / "session" / "truth" / f"{key}.npz")
        rel, time, cut = int(t["release_index"]), t["time"], float(row["filter_cutoff_hz"])
        posture = {a: t["posture_angles"][:, aero_db.ANGLE_NAMES.index(a)] for a in ("knee", "trunk_thigh", "ankle")}
        want = kinematic_figures(time, posture, t["com"][:, 0], rel)["peak_knee_velocity_deg_s"]
        low = {a: np.degrees(derivatives(np.radians(v), time, cut, breaks=(rel + 1,))[0]) for a, v in posture.items()}
        got = kinematic_figures(time, low, t["com"][:, 0], rel)["peak_knee_velocity_deg_s"]
        pipe = float(row["peak_knee_extension_velocity_deg_s"])
        print(f"{key:8s} {cut:9.2f}  {want:11.0f}  {got:9.0f} ({100 * (got / want - 1):+.0f} %)  "
              f"{pipe:6.0f} ({100 * (pipe / want - 1):+.0f} %)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, help="a takeoff demo --out folder (default: run the demo)")
    args = ap.parse_args(argv)
    if args.demo:
        compare(args.demo)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["takeoff", "demo", "--out", f"{tmp}/demo"], check=True, capture_output=True)
        compare(Path(tmp) / "demo")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
