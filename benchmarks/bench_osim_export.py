"""OpenSim export vs Pinocchio: the shipped default model scaled to 1.85 m / 70 kg is written as .osim
(takeoff.model.export_osim), loaded in OpenSim 4.x, and compared at the default pose and random poses within
the ranges: every body origin (m) and rotation (rad) in ground, whole-body CoM, mass, and OpenSim's
InverseDynamicsSolver (random q, qd, qdd, no external loads) against takeoff's inverse dynamics, and OpenSim's
forward dynamics (gravity and velocity terms, couplers and all) fed to takeoff's inverse dynamics, which should
then need no force. Needs opensim.

    python benchmarks/bench_osim_export.py [--poses 20] [--seed 0]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from takeoff.model import export_osim, load_model, scale_model
    from takeoff.model.osim_export import LINK_MASS_KG, check_against_opensim, coupled_coordinates, link_bodies

    model = scale_model(load_model(), height_m=1.85, mass_kg=70)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scaled.osim"
        times = []
        for _ in range(5):
            start = time.perf_counter()
            export_osim(model, path)
            times.append(time.perf_counter() - start)
        start = time.perf_counter()
        err = check_against_opensim(model, path, n_poses=args.poses, seed=args.seed)
        check_s = time.perf_counter() - start
        size_kb = path.stat().st_size / 1024
    print(f"model {model.name}: {len(model.body_names)} bodies (+ {len(link_bodies(model))} link bodies of "
          f"{LINK_MASS_KG:g} kg), "
          f"{model.n_coordinates} coordinates + {len(coupled_coordinates(model))} coupled, {model.mass:.3f} kg")
    print(f"export: {min(times) * 1e3:.1f} ms (best of 5), {size_kb:.0f} KiB")
    print(f"vs OpenSim at {err['n_poses']} poses (default + {args.poses} random, seed {args.seed}), "
          f"check {check_s:.1f} s:")
    print(f"  max body position error {err['body_position_m']:.2e} m, rotation {err['body_rotation_rad']:.2e} rad")
    print(f"  mass error {err['mass_kg']:.1e} kg, whole-body CoM max error {err['com_m']:.2e} m")
    print(f"  inverse dynamics max |OpenSim - takeoff|: {err['id_moment_nm']:.2e} N·m (rotations), "
          f"{err['id_force_n']:.2e} N (translations), relative {err['id_rel']:.1e}")
    print(f"  forward dynamics (gravity + velocity terms, couplers and all): OpenSim's qdd in takeoff's ID needs "
          f"{err['fd_abs']:.2e} N·m | N, relative {err['fd_rel']:.1e}")
    if "muscles" in err:
        print(f"  {err['muscles']} muscles on FunctionBasedPaths: max length error {err['muscle_length_m']:.2e} m, "
              f"moment arm {err['muscle_moment_arm_m']:.2e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
