"""takeoff's static optimisation against OpenSim's StaticOptimization output (no opensim import here).

``push_window(result)`` picks the frames, ``run_opensim_so(stem, t0, t1, out_dir)`` runs the tool on a pipeline
jump's own files (``takeoff.muscles.opensim_reference so`` in a subprocess: opensim and casadi cannot share a
process) and returns its log.

``compare_with_opensim(so_dir, ours_sto, log)`` reads the tool's ``*_StaticOptimization_activation.sto`` and
``*_force.sto`` (``takeoff.muscles.opensim_reference so`` writes them with the prefix ``bench``) and a
takeoff ``_so_activations.sto``, and returns the figures: which frames converged, activation RMS over the
converged frames (all muscles and the 28 major leg muscles), and the reserves OpenSim needed.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from takeoff.opensim_files import read_storage

MAJOR_LEG_MUSCLES = ("gasmed", "gaslat", "soleus", "tibpost", "recfem", "vaslat", "vasmed", "vasint", "glmax1",
                     "glmax2", "glmax3", "semimem", "semiten", "bflh")   # each side: 28 muscles
LEG_RESERVES = ("hip_flexion", "hip_adduction", "knee_angle_r", "knee_angle_l", "ankle_angle", "L5_S1")
CONVERGED = 1e-6   # acceleration-constraint violation below which a frame counts as solved


def push_window(result, at: float = 0.6, frames: int = 4) -> tuple[float, float]:
    """(t0, t1) s: ``frames`` frames from ``at`` (0-1) of the way into the contact (a ski loaded), of a JumpResult."""
    on = np.linalg.norm(result.grf["right"].force, axis=1) + np.linalg.norm(result.grf["left"].force, axis=1) > 0
    contact = np.flatnonzero(on)
    if contact.size == 0:
        raise ValueError("the jump has no contact frame")
    k0 = contact[0] + int(at * (contact[-1] - contact[0]))
    k1 = min(k0 + frames - 1, contact[-1])
    return float(result.time[k0]), float(result.time[k1])


def run_opensim_so(stem: str | Path, t0: float, t1: float, out_dir: str | Path, max_iterations: int = 2000) -> str:
    """OpenSim's StaticOptimization on the jump ``stem`` (its ``_model.osim``, ``_ik.mot``,
    ``_external_loads.xml``; 1 N·m reserves, pelvis residuals 1000, no coordinate filter) from t0 to t1 s into
    ``out_dir``; returns the tool's log (stdout + stderr). RuntimeError with the log's end if the process fails."""
    cmd = [sys.executable, "-m", "takeoff.muscles.opensim_reference", "so", "--model", f"{stem}_model.osim",
           "--motion", f"{stem}_ik.mot", "--external-loads", f"{stem}_external_loads.xml", "--out", str(out_dir),
           "--start", repr(float(t0)), "--end", repr(float(t1)), "--cutoff", "-1",
           "--max-iterations", str(max_iterations)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError("OpenSim StaticOptimization failed:\n" + proc.stderr[-3000:])
    return proc.stdout + proc.stderr


FAILED = "The optimizer could not find a solution at time = "


def parse_frames(log: str) -> dict[float, dict[str, float]]:
    """time (s, rounded to 1e-6) -> {"cost", "violation", "failed"}: the tool's per-frame log lines
    (``time = T Performance = P Constraint violation = V``), failed where it also warned that ``the optimizer
    could not find a solution`` at T (IPOPT stopped, e.g. "Restoration failed"): then it records its last
    iterate, which may meet the constraints and still be no optimum."""
    out, failed = {}, set()
    for line in log.splitlines():
        if FAILED in line:
            failed.add(round(float(line.split(FAILED, 1)[1].strip().rstrip(".")), 6))
        if line.startswith("time = ") and "Performance = " in line and "Constraint violation = " in line:
            words = line.split()
            out[round(float(words[2]), 6)] = {"cost": float(words[5]), "violation": float(line.rsplit("=", 1)[1])}
    for t, f in out.items():
        f["failed"] = t in failed
    return out


def compare_with_opensim(so_dir: str | Path, ours_sto: str | Path, log: str, prefix: str = "bench") -> dict:
    """Figures of OpenSim's StaticOptimization in ``so_dir`` against takeoff's activations ``ours_sto``.

    Returns: frames, converged (times whose violation < CONVERGED and whose optimisation did not fail), rms_all (all
    common muscles, converged frames), rms_major (muscle -> RMS, the 28 major leg muscles), peak_major_activation
    (takeoff's, max), max_leg_reserve (N·m, hips / knees / ankles / L5-S1), reserves (name -> max |force|, N·m or N),
    max_time_offset (s, takeoff's nearest frames)."""
    so_dir = Path(so_dir)
    act = read_storage(so_dir / f"{prefix}_StaticOptimization_activation.sto")
    force = read_storage(so_dir / f"{prefix}_StaticOptimization_force.sto")
    ours = read_storage(ours_sto)
    frames = parse_frames(log)
    violations = {t: f["violation"] for t, f in frames.items()}

    def converged(t) -> bool:
        f = frames.get(round(float(t), 6))
        return f is not None and f["violation"] < CONVERGED and not f["failed"]

    ok = [i for i, t in enumerate(act.time) if converged(t)]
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
