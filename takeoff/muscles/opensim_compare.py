"""takeoff's static optimisation against OpenSim's StaticOptimization output (no opensim import here).

``compare_with_opensim(so_dir, ours_sto, log)`` reads the tool's ``*_StaticOptimization_activation.sto`` and
``*_force.sto`` (``takeoff.muscles.opensim_reference so`` writes them with the prefix ``bench``) and a
takeoff ``_so_activations.sto``, and returns the figures: which frames converged, activation RMS over the
converged frames (all muscles and the 28 major leg muscles), and the reserves OpenSim needed.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from takeoff.opensim_files import read_storage

MAJOR_LEG_MUSCLES = ("gasmed", "gaslat", "soleus", "tibpost", "recfem", "vaslat", "vasmed", "vasint", "glmax1",
                     "glmax2", "glmax3", "semimem", "semiten", "bflh")   # each side: 28 muscles
LEG_RESERVES = ("hip_flexion", "hip_adduction", "knee_angle_r", "knee_angle_l", "ankle_angle", "L5_S1")
CONVERGED = 1e-6   # acceleration-constraint violation below which a frame counts as solved


def parse_violations(log: str) -> dict[float, float]:
    """time (s, rounded to 1e-6) -> acceleration-constraint violation, from the tool's per-frame log lines."""
    out = {}
    for line in log.splitlines():
        if line.startswith("time = ") and "Constraint violation = " in line:
            out[round(float(line.split()[2]), 6)] = float(line.rsplit("=", 1)[1])
    return out


def compare_with_opensim(so_dir: str | Path, ours_sto: str | Path, log: str, prefix: str = "bench") -> dict:
    """Figures of OpenSim's StaticOptimization in ``so_dir`` against takeoff's activations ``ours_sto``.

    Returns: frames, converged (times whose violation < CONVERGED), rms_all (all common muscles, converged
    frames), rms_major (muscle -> RMS, the 28 major leg muscles), peak_major_activation (takeoff's, max),
    max_leg_reserve (N·m, hips / knees / ankles / L5-S1), reserves (name -> max |force|, N·m or N),
    max_time_offset (s, takeoff's nearest frames)."""
    so_dir = Path(so_dir)
    act = read_storage(so_dir / f"{prefix}_StaticOptimization_activation.sto")
    force = read_storage(so_dir / f"{prefix}_StaticOptimization_force.sto")
    ours = read_storage(ours_sto)
    violations = parse_violations(log)
    ok = [i for i, t in enumerate(act.time) if violations.get(round(float(t), 6), np.inf) < CONVERGED]
    out = {"frames": len(act.time), "converged": [float(act.time[i]) for i in ok], "violations": violations}
    if not ok:
        return out
    rows = [int(np.argmin(np.abs(ours.time - act.time[i]))) for i in ok]
    names = [n for n in ours.names if n in act.names]
    a = np.column_stack([ours.column(n)[rows] for n in names])
    b = np.column_stack([act.column(n)[ok] for n in names])
    rms = np.sqrt(np.mean((a - b) ** 2, axis=0))
    major = [j for j, n in enumerate(names) if n.rsplit("_", 1)[0] in MAJOR_LEG_MUSCLES]
    reserves = {n[len("reserve_"):]: float(np.abs(force.column(n)[ok]).max()) for n in force.names
                if n.startswith("reserve_")}
    legs = [v for n, v in reserves.items() if any(k in n for k in LEG_RESERVES)]
    out.update(max_time_offset=float(np.abs(ours.time[rows] - act.time[ok]).max()),
               rms_all=float(np.sqrt(np.mean((a - b) ** 2))), rms_major={names[j]: float(rms[j]) for j in major},
               peak_major_activation=float(np.abs(a[:, major]).max()) if major else float("nan"),
               max_leg_reserve=max(legs) if legs else float("nan"), reserves=reserves)
    return out
