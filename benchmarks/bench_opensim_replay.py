"""OpenSim's InverseDynamicsTool replays a jump's outputs: _model.osim + _ik.mot + _external_loads.xml/.mot.

Runs the demo (or reads ``--jumps DIR``, a run's results/jumps), then on the first jump compares OpenSim's
generalized forces (mapped to takeoff's coordinates: coupled coordinates' forces added with their slopes) with
takeoff's inverse dynamics of the same q (read back from the _ik.mot) and the same loads, fed three ways:
  exact  - qd, qdd = OpenSim's own quintic GCV spline derivatives (the same model + loads: should agree ~1e-6);
  cubic  - qd, qdd from a cubic spline of q (scipy CubicSpline, not-a-knot);
  stored - the pipeline's own generalized forces (its filtered derivatives), as in the _id.sto.
Prints, per coordinate group over the contact frames, max |difference| (N·m / N) and relative to the peak, and
the tool's run time.   python benchmarks/bench_opensim_replay.py [--jumps DIR] [--jump A01_J1]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def replay(jumps: Path, key: str, work: Path) -> dict:
    from takeoff.dynamics import TableFrame
    from takeoff.dynamics.inverse_dynamics import inverse_dynamics
    from takeoff.kinematics.motion import read_motion
    from takeoff.model import load_model
    from takeoff.opensim_files import read_storage
    from takeoff.outputs import load_result
    from takeoff.outputs.opensim_loads import (agreement_by_group, opensim_to_takeoff, run_opensim_id,
                                               spline_derivatives, write_external_loads)

    stem = jumps / key
    model = load_model(f"{stem}_model.json")
    res = load_result(f"{stem}.result.npz")
    mot, xml = Path(f"{stem}_external_loads.mot"), Path(f"{stem}_external_loads.xml")
    if not xml.exists():     # a run from before the pipeline wrote them
        write_external_loads(res, mot, xml, model=model)
    t, q = read_motion(f"{stem}_ik.mot", model)
    osr = run_opensim_id(f"{stem}_model.osim", f"{stem}_ik.mot", xml, work, t[0], t[-1])
    sto = read_storage(osr["sto"])
    tau_os = opensim_to_takeoff(model, sto.names, sto.values)
    assert np.allclose(sto.time, t, atol=1e-6), "OpenSim's ID frames differ from the .mot's"
    g = TableFrame(inclination=np.radians(res.settings.get("table_inclination_deg", 0.0))).gravity
    loads = dict(grf=res.grf, body_loads=list(res.aero.values()), gravity=g)
    qd_os = np.column_stack([osr["qd"][c] for c in model.coordinate_names])
    qdd_os = np.column_stack([osr["qdd"][c] for c in model.coordinate_names])
    exact = inverse_dynamics(model, q, qd_os, qdd_os, **loads).generalized_forces.values
    qd_c, qdd_c = spline_derivatives(t, q)
    cubic = inverse_dynamics(model, q, qd_c, qdd_c, **loads).generalized_forces.values
    stored = res.generalized_forces.values
    on = np.zeros(len(t), bool)
    for fl in res.grf.values():
        on |= np.linalg.norm(np.nan_to_num(fl.force), axis=1) > 0
    frames = np.flatnonzero(on)
    # the pipeline low-passes the push and the flight apart: q is not twice differentiable at the release, and
    # a spline of the whole .mot rings there; "interior" leaves out the EDGE frames before the release and the
    # first EDGE frames of the clip (the splines' free end)
    interior = frames[(frames < frames.max() - EDGE) & (frames >= EDGE)]
    out = {"key": key, "frames": len(frames), "interior": len(interior), "n": len(t), "seconds": osr["seconds"],
           "release": res.release_index}
    for label, ref in (("exact", exact), ("cubic", cubic), ("stored", stored)):
        out[label] = agreement_by_group(model, ref, tau_os, frames)
        out[label + "_interior"] = agreement_by_group(model, ref, tau_os, interior)
    out["qdd_cubic_vs_osim"] = float(np.abs(qdd_c - qdd_os)[frames].max())
    out["qdd_cubic_vs_osim_interior"] = float(np.abs(qdd_c - qdd_os)[interior].max())
    return out


EDGE = 5   # frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jumps", type=Path, help="a run's results/jumps folder (default: run the demo)")
    ap.add_argument("--jump", default="A01_J1")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        jumps = a.jumps
        if jumps is None:
            subprocess.run(["takeoff", "demo", "--out", f"{tmp}/demo"], check=True, capture_output=True)
            jumps = Path(tmp) / "demo" / "results" / "jumps"
        t0 = time.perf_counter()
        r = replay(jumps, a.jump, Path(tmp) / "osim")
        total = time.perf_counter() - t0
    print(f"{r['key']}: {r['frames']} contact frames of {r['n']}; OpenSim InverseDynamicsTool.run() "
          f"{r['seconds']:.3f} s (replay incl. subprocess + takeoff IDs {total:.1f} s)")
    print(f"  release frame {r['release']}; 'interior' = the {r['interior']} contact frames >= {EDGE} after the clip's "
          f"start and > {EDGE} before the last contact frame")
    for label, what in (("exact", "takeoff ID, same q + OpenSim's own spline qd/qdd"),
                        ("cubic", "takeoff ID, same q + cubic-spline qd/qdd"),
                        ("stored", "the pipeline's generalized forces (its filtered qd/qdd, the _id.sto)")):
        for frames in ("", "_interior"):
            print(f"  OpenSim vs {what}, {'interior' if frames else 'all'} contact frames:")
            for g, e in r[label + frames].items():
                print(f"    {g:26s} max |d| {e['max_abs']:10.3g} {e['unit']:4s} peak {e['peak']:9.4g}  "
                      f"rel {e['rel']:9.2e}  (worst {e['worst']})")
    print(f"  qdd, cubic spline vs OpenSim's quintic: max |d| {r['qdd_cubic_vs_osim']:.3g} (rad|m)/s^2 all contact, "
          f"{r['qdd_cubic_vs_osim_interior']:.3g} interior")
    return 0


if __name__ == "__main__":
    sys.exit(main())
