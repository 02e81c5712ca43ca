"""Speed of MuscleSet.evaluate (all muscle lengths and moment arms) for the default model's muscles.

    python benchmarks/bench_muscles_speed.py [--muscles FILE.json] [--threads 1]

FILE.json: a MuscleSet.to_dict() (or a model file holding one under "muscles"); without it the default model's
muscles are used (takeoff.model.load_model()). Prints microseconds per pose for 1, 10, 32, 100 and 1000 poses per
call, which code runs them (up to 32 poses: the compiled kernel takeoff.model._muscle_kernel where it was built,
with its instruction set; more: the NumPy batch plan), the one-pose NumPy plan for comparison, and the time of a
trivial numpy operation as a load indicator (~0.4 us on an idle core): the shared 2-core development machine is
usually loaded, so compare against that.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _rate(fn, seconds=1.0) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) per call; CPU time is what the call costs on an idle core
    (the wall time also counts waiting for the other engineers' processes)."""
    fn()
    t, c = time.perf_counter(), time.process_time()
    k = 0
    while time.perf_counter() - t < seconds:
        fn()
        k += 1
    return (time.perf_counter() - t) / k, (time.process_time() - c) / k


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--muscles", default=None)
    ap.add_argument("--threads", default="1", help="OPENBLAS_NUM_THREADS (default 1; 'keep' leaves it)")
    args = ap.parse_args(argv)
    if args.threads != "keep":
        os.environ["OPENBLAS_NUM_THREADS"] = args.threads
    import numpy as np

    from takeoff.model.muscles import MuscleSet

    if args.muscles:
        d = json.load(open(args.muscles))
        ms = MuscleSet.from_dict(d["muscles"] if isinstance(d.get("muscles"), dict) else d)  # model file or set
        src = args.muscles
    else:
        from takeoff.model import load_model

        ms = load_model().require_muscles()
        src = "default model"
    rng = np.random.default_rng(0)
    lo, hi = ms.coordinate_centre - ms.coordinate_scale, ms.coordinate_centre + ms.coordinate_scale
    q = rng.uniform(lo, hi, size=(1000, len(ms.coordinate_names)))
    a = np.ones(10)
    print(f"{src}: {len(ms.names)} muscles over {len(ms.coordinate_names)} coordinates; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
          f"load indicator (small numpy add, wall / CPU): "
          f"{' / '.join(f'{v * 1e6:.2f}' for v in _rate(lambda: a + a, 0.3))} us (idle core: ~0.4 us)")
    from takeoff.model import muscle_evaluation

    kernel = muscle_evaluation._muscle_kernel
    print("compiled kernel: " + (f"built, {kernel.instruction_set}" if kernel is not None else
                                 "NOT built (NumPy runs every call; reinstall with a C compiler: pip install -e .)"))
    print("us per pose, wall / CPU:")
    numpy_plan = muscle_evaluation.SinglePosePlan(ms._blends.view, ms._plan.ma_dst, kernel=False)
    t, tc = _rate(lambda: numpy_plan.outputs(q[0]))
    print(f"  one pose, NumPy plan's arithmetic alone (what runs without the kernel): {t * 1e6:8.1f} / {tc * 1e6:7.1f}")
    for n in (1, 10, 32, 100, 1000):
        qq = q[:n]
        t, tc = _rate(lambda: ms.evaluate(qq))
        u, uc = _rate(lambda: ms.evaluate_compact(qq))
        print(f"  {n:5d} poses per call: evaluate {t / n * 1e6:8.1f} / {tc / n * 1e6:7.1f}"
              f"   evaluate_compact {u / n * 1e6:8.1f} / {uc / n * 1e6:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
