"""Why the skis' rotational inertia is left out: the torque it would need, from the pipeline's foot motion and from
the synthetic truth's, per demo jump.

Each ski is taken as a uniform rod (``--ski-mass-kg`` per ski, ``--ski-length-m``) fixed to its foot along the
heel->toe line. Turning it with the foot needs, about its centre, tau = I alpha + omega x I omega (N·m, table
frame; I = m L^2/12 across the rod, none along it). The benchmark prints, on the table and in the flight, the RMS
of |tau| from the truth's foot motion (q, qd, qdd of the scaled model), from the pipeline's (the jump's low-passed
coordinates, re-differentiated by quintic splines through them, the push and the flight apart, since they step a
little at release), and of their difference. A difference as large as the torque itself means the keypoints cannot carry that inertia.

    python benchmarks/bench_ski_inertia.py [--demo DIR] [--ski-mass-kg 2.5] [--ski-length-m 2.45]
        (DIR: a ``takeoff demo --out DIR`` folder; default: run the demo)
"""
from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def ski_torques(model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, mass: float, length: float) -> np.ndarray:
    """(n, 2, 3) N·m: per frame and foot (right, left), the torque about the ski's centre that turns a rod of
    ``mass`` kg and ``length`` m fixed along the foot's heel->toe line as the foot turns."""
    import pinocchio as pin

    pm, data = model.pin_model, model.create_data()
    pin.framesForwardKinematics(pm, data, model.default_q)
    feet = []
    for side in ("right", "left"):
        heel_body, heel = model.contacts[side]["heel"]
        toe_body, toe = model.contacts[side]["toe"]
        frame = model.body_frame_id(heel_body)
        toe_local = data.oMf[frame].actInv(data.oMf[model.body_frame_id(toe_body)].act(toe))   # toes held: the boot
        axis = (toe_local - heel) / np.linalg.norm(toe_local - heel)
        feet.append((frame, mass * length ** 2 / 12 * (np.eye(3) - np.outer(axis, axis))))
    out = np.full((len(q), 2, 3), np.nan)
    for k in range(len(q)):
        if not (np.isfinite(q[k]).all() and np.isfinite(qd[k]).all() and np.isfinite(qdd[k]).all()):
            continue
        pin.forwardKinematics(pm, data, q[k], qd[k], qdd[k])
        pin.updateFramePlacements(pm, data)
        for i, (frame, inertia) in enumerate(feet):
            rot = data.oMf[frame].rotation
            world = rot @ inertia @ rot.T
            w = pin.getFrameVelocity(pm, data, frame, pin.LOCAL_WORLD_ALIGNED).angular
            a = pin.getFrameAcceleration(pm, data, frame, pin.LOCAL_WORLD_ALIGNED).angular
            out[k, i] = world @ a + np.cross(w, world @ w)
    return out


def compare(demo: Path, ski_mass: float, ski_length: float) -> None:
    import pandas as pd

    from takeoff.kinematics.filtering import derivatives
    from takeoff.model import load_model
    from takeoff.model.scaling import scale_model
    from takeoff.outputs import load_result

    summary = pd.read_csv(demo / "results" / "session_summary.csv")
    print(f"a ski of {ski_mass:g} kg and {ski_length:g} m fixed to each foot: {ski_mass * ski_length ** 2 / 12:.2f} "
          "kg·m² in pitch and yaw about its centre")
    print("RMS |torque| to turn the skis with the feet (N·m, both feet): truth / pipeline / |pipeline - truth|")
    print("jump      on the table            in the flight")
    for _, row in summary.iterrows():
        key = f"{row['athlete']}_{row['jump']}"
        truth = np.load(demo / "session" / "truth" / f"{key}.npz")
        res = load_result(demo / "results" / "jumps" / f"{key}.result.npz")
        a = res.athlete
        true_model = scale_model(load_model(), a.height_m, a.mass_kg)
        want = ski_torques(true_model, truth["q"], truth["qd"], truth["qdd"], ski_mass, ski_length)
        model = load_model(demo / "results" / "jumps" / f"{key}_model.json")
        rel = res.release_index
        q, qd, qdd = derivatives(res.coordinates.values, res.time, None, breaks=(rel + 1,))
        got = ski_torques(model, q, qd, qdd, ski_mass, ski_length)
        # the same frames: the result's are the reference camera's frames round(time x fps), the truth's index
        idx = np.round(res.time * res.fps).astype(int)
        ok = (idx >= 0) & (idx < len(truth["time"]))
        want, got, frames = want[idx[ok]], got[ok], np.flatnonzero(ok)
        cells = []
        for part in (frames <= rel, frames > rel):

            def rms(x):
                return float(np.sqrt(np.nanmean(np.sum(x[part] ** 2, axis=2))))

            cells.append(f"{rms(want):5.1f} / {rms(got):5.1f} / {rms(got - want):5.1f}")
        print(f"{key:8s}  {cells[0]:22s}  {cells[1]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, help="a takeoff demo --out folder (default: run the demo)")
    ap.add_argument("--ski-mass-kg", type=float, default=2.5, help="one ski with its binding (default 2.5)")
    ap.add_argument("--ski-length-m", type=float, default=2.45, help="one ski's length (default 2.45)")
    args = ap.parse_args(argv)
    if args.demo:
        compare(args.demo, args.ski_mass_kg, args.ski_length_m)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["takeoff", "demo", "--out", f"{tmp}/demo"], check=True, capture_output=True)
        compare(Path(tmp) / "demo", args.ski_mass_kg, args.ski_length_m)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
