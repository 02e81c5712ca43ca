"""Benchmark: OpenSim 4.6's StaticOptimization on a pipeline jump's own export vs takeoff's static optimisation.

    python benchmarks/bench_so_export_vs_opensim.py [--jumps DIR --jump A01_J1] [--at 0.6 --frames 4]
                                                     [--max-iterations 2000]

Without --jumps it runs a one-jump synthetic session first (``takeoff.synthetic.session.run_one_synthetic_jump``).
OpenSim (in a SUBPROCESS: opensim and casadi cannot share a process) runs AnalyzeTool + StaticOptimization on the jump's
_model.osim, _ik.mot and _external_loads.xml (squared activations, 1 N·m reserves on every coordinate, pelvis
residuals 1000, no coordinate filter) over ``--frames`` frames from ``--at`` of the way into the contact.
Prints per frame the constraint violation and cost, the wall time per frame, and over the converged frames the
activation RMS against takeoff's _so_activations.sto (all muscles; the 28 major leg muscles) and the largest
reserves OpenSim needed.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jumps", type=Path, default=None, help="a run's results/jumps folder (default: a fresh run)")
    ap.add_argument("--jump", default="A01_J1")
    ap.add_argument("--at", type=float, default=0.6, help="first frame, as a fraction of the contact (0-1)")
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--max-iterations", type=int, default=2000, help="IPOPT iterations per frame")
    args = ap.parse_args()
    from takeoff.muscles.opensim_compare import compare_with_opensim, parse_frames, push_window, run_opensim_so
    from takeoff.outputs import load_result
    from takeoff.synthetic.session import run_one_synthetic_jump

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        stem = args.jumps / args.jump if args.jumps is not None else run_one_synthetic_jump(tmp)
        t0, t1 = push_window(load_result(f"{stem}.result.npz"), args.at, args.frames)
        print(f"{stem.name}: OpenSim StaticOptimization {t0:.4f}-{t1:.4f} s (subprocess) ...", flush=True)
        start = time.perf_counter()
        log = run_opensim_so(stem, t0, t1, tmp / "osim_so", args.max_iterations)
        wall = time.perf_counter() - start
        for t, f in sorted(parse_frames(log).items()):
            print(f"  t {t:.4f} s  constraint violation {f['violation']:.2e}  cost {f['cost']:.2f}"
                  + ("  (OpenSim: the optimizer could not find a solution)" if f["failed"] else ""))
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
