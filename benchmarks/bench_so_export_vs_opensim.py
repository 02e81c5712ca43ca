"""Benchmark: OpenSim 4.6's StaticOptimization on a pipeline jump's own export vs takeoff's static optimisation.

    python benchmarks/bench_so_export_vs_opensim.py [--jumps DIR --jump A01_J1] [--at 0.6 --frames 4]
                                                     [--max-iterations 2000]

Without --jumps it runs a one-jump synthetic session (demo athlete A01, 2 cameras) first. OpenSim (in a
SUBPROCESS: opensim and casadi cannot share a process) runs AnalyzeTool + StaticOptimization on the jump's
_model.osim, _ik.mot and _external_loads.xml (squared activations, 1 N·m reserves on every coordinate, pelvis
residuals 1000, no coordinate filter) over ``--frames`` frames from ``--at`` of the way into the contact.
Prints per frame the constraint violation and cost, the wall time per frame, and over the converged frames the
activation RMS against takeoff's _so_activations.sto (all muscles; the 28 major leg muscles) and the largest
reserves OpenSim needed.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one_jump(out: Path) -> Path:
    from takeoff.pipeline.run import run_session
    from takeoff.synthetic.render import RenderSetup
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    write_synthetic_session(out / "session", athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                            setup=RenderSetup(n_cameras=2), truth=False)
    run = run_session(out / "session", out / "out", images=False, quiet=True)
    if run["rows"][0]["status"] != "ok":
        raise SystemExit(f"the synthetic jump failed: {run['rows'][0]}")
    return out / "out" / "jumps"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jumps", type=Path, default=None, help="a run's results/jumps folder (default: a fresh run)")
    ap.add_argument("--jump", default="A01_J1")
    ap.add_argument("--at", type=float, default=0.6, help="first frame, as a fraction of the contact (0-1)")
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--max-iterations", type=int, default=2000, help="IPOPT iterations per frame")
    args = ap.parse_args()
    from takeoff.muscles.opensim_compare import compare_with_opensim, parse_violations
    from takeoff.outputs import load_result

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        jumps = args.jumps if args.jumps is not None else _one_jump(tmp)
        stem = jumps / args.jump
        res = load_result(f"{stem}.result.npz")
        on = np.linalg.norm(res.grf["right"].force, axis=1) + np.linalg.norm(res.grf["left"].force, axis=1) > 0
        contact = np.flatnonzero(on)
        k0 = contact[0] + int(args.at * (contact[-1] - contact[0]))
        k1 = min(k0 + args.frames - 1, contact[-1])
        t0, t1 = float(res.time[k0]), float(res.time[k1])
        cmd = [sys.executable, "-m", "takeoff.muscles.opensim_reference", "so", "--model", f"{stem}_model.osim",
               "--motion", f"{stem}_ik.mot", "--external-loads", f"{stem}_external_loads.xml", "--out",
               str(tmp / "osim_so"), "--start", repr(t0), "--end", repr(t1), "--cutoff", "-1",
               "--max-iterations", str(args.max_iterations)]
        print(f"{args.jump}: OpenSim StaticOptimization {t0:.4f}-{t1:.4f} s (subprocess) ...", flush=True)
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise SystemExit("OpenSim StaticOptimization failed:\n" + proc.stderr[-3000:])
        log = proc.stdout + proc.stderr
        costs = {round(float(line.split()[2]), 6): float(line.split()[5]) for line in log.splitlines()
                 if line.startswith("time = ") and "Performance = " in line}
        for t, v in sorted(parse_violations(log).items()):
            print(f"  t {t:.4f} s  constraint violation {v:.2e}  cost {costs.get(t, float('nan')):.2f}")
        fig = compare_with_opensim(tmp / "osim_so", f"{stem}_so_activations.sto", log)
    print(f"  {len(fig['converged'])} of {fig['frames']} frames converged; {wall:.1f} s in all "
          f"({wall / max(fig['frames'], 1):.1f} s per frame, model loading included)")
    if not fig["converged"]:
        return 1
    major = fig["rms_major"]
    worst = max(major, key=major.get)
    within = sum(v <= 0.10 for v in major.values())
    print(f"  activation RMS vs takeoff: all {fig['rms_all']:.3f}; the {len(major)} major leg muscles {within} within "
          f"0.10, mean {np.mean(list(major.values())):.3f}, worst {worst} {major[worst]:.3f}")
    top = sorted(fig["reserves"].items(), key=lambda kv: -kv[1])[:6]
    print(f"  reserves: hips/knees/ankles/L5-S1 at most {fig['max_leg_reserve']:.2f} N·m; largest "
          + ", ".join(f"{n} {v:.1f}" for n, v in top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
