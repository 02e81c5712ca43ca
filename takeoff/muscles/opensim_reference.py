"""OpenSim-side reference data for static optimisation (run in its OWN process: imports ``opensim``).

``opensim`` bundles its own libcasadi and cannot share a process with the ``casadi`` package, so this module
never imports casadi and is meant to be run as a script::

    python -m takeoff.muscles.opensim_reference extract --model M.osim --motion q.mot --out cache.npz
    python -m takeoff.muscles.opensim_reference so --model M.osim --motion q.mot --external-loads L.xml \
        --start 1.5 --end 2.1 --out DIR --timing-json T.json

``extract`` writes, for every frame of the motion (coordinates low-pass filtered and splined as OpenSim's
tools do): musculotendon lengths (n, m) m, lengthening speeds (n, m) m/s, moment arms (n, m, c) m about every
coordinate (``Muscle.computeMomentArm``, constraints such as the patellar coupler included), the Millard
parameters of every muscle and the Millard rigid-tendon values (active force at full activation along the
tendon, passive force along the tendon, fibre length, pennation angle, normalised fibre velocity, curve
multipliers) so a solver core can be checked against OpenSim without the takeoff model code.

``so`` runs OpenSim's StaticOptimization (squared activations, force-length-velocity, reserves of 1 N·m on every
coordinate, pelvis residuals of 1000) over a time window and records the wall time per frame.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

PELVIS_COORDS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz")


def _filtered_coordinates(osim, model, motion: str, cutoff_hz: float):
    """Storage of the motion padded, low-pass filtered (as OpenSim's ID/SO tools) and in radians."""
    sto = osim.Storage(motion)
    times = osim.ArrayDouble()
    sto.getTimeColumn(times)
    t = np.array([times.get(i) for i in range(times.getSize())])
    if sto.isInDegrees():
        model.getSimbodyEngine().convertDegreesToRadians(sto)
    if cutoff_hz > 0:
        sto.pad(sto.getSize() // 2)
        sto.lowpassIIR(cutoff_hz)
    return sto, t


def extract(model_path: str, motion: str, out: str, cutoff_hz: float = 12.0, start: float = -np.inf,
            end: float = np.inf, coordinates: list[str] | None = None, stride: int = 1) -> Path:
    import opensim as osim

    model = osim.Model(model_path)
    muscles = model.getMuscles()
    for i in range(muscles.getSize()):
        muscles.get(i).set_ignore_tendon_compliance(True)
    state = model.initSystem()
    cs = model.getCoordinateSet()
    coord_names = [cs.get(j).getName() for j in range(cs.getSize())]
    sto, t = _filtered_coordinates(osim, model, motion, cutoff_hz)
    keep = (t >= start - 1e-9) & (t <= end + 1e-9)
    t = t[keep][::max(int(stride), 1)]
    splines = osim.GCVSplineSet(5, sto)
    if coordinates is None:
        coordinates = coord_names
    muscle_names = [muscles.get(i).getName() for i in range(muscles.getSize())]
    n, m, c = len(t), len(muscle_names), len(coordinates)
    out_arrays = {k: np.full((n, m), np.nan) for k in (
        "lengths", "length_rates", "active_force_full", "passive_force", "fiber_length", "pennation",
        "norm_fiber_velocity", "f_active_length", "f_velocity", "f_passive")}
    moment_arms = np.zeros((n, m, c))
    q_out = np.full((n, len(coord_names)), np.nan)
    qd_out = np.full((n, len(coord_names)), np.nan)
    coupler = {}
    for k in range(model.getConstraintSet().getSize()):
        cc = osim.CoordinateCouplerConstraint.safeDownCast(model.getConstraintSet().get(k))
        if cc is not None:
            coupler[cc.getDependentCoordinateName()] = (cc.getIndependentCoordinateNames().get(0),
                                                        cc.getFunction(),
                                                        osim.PropertyHelper.getValueDouble(cc.getPropertyByName('scale_factor')))
    coord_objs = [cs.get(name) for name in coordinates]
    for i, ti in enumerate(t):
        vals = {}
        for j, name in enumerate(coord_names):
            if splines.contains(name):
                sp = splines.get(name)
                vals[name] = (sp.calcValue(osim.Vector(1, ti)), sp.calcDerivative(osim.StdVectorInt([0]), osim.Vector(1, ti)))
        for dep, (ind, fn, scale) in coupler.items():
            if ind in vals:
                x = vals[ind][0]
                h = 1e-6
                dfdx = (fn.calcValue(osim.Vector(1, x + h)) - fn.calcValue(osim.Vector(1, x - h))) / (2 * h)
                vals[dep] = (scale * fn.calcValue(osim.Vector(1, x)), scale * dfdx * vals[ind][1])
        for j, name in enumerate(coord_names):
            if name in vals:
                cs.get(name).setValue(state, vals[name][0], False)
                cs.get(name).setSpeedValue(state, vals[name][1])
                q_out[i, j], qd_out[i, j] = vals[name]
        model.realizeVelocity(state)
        for k in range(m):
            mus = muscles.get(k)
            out_arrays["lengths"][i, k] = mus.getLength(state)
            out_arrays["length_rates"][i, k] = mus.getLengtheningSpeed(state)
            out_arrays["active_force_full"][i, k] = mus.calcInextensibleTendonActiveFiberForce(state, 1.0)
            for j, co in enumerate(coord_objs):
                moment_arms[i, k, j] = mus.computeMomentArm(state, co)
        for k in range(m):
            muscles.get(k).setActivation(state, 1.0)
        model.realizeDynamics(state)
        for k in range(m):
            mus = osim.Millard2012EquilibriumMuscle.safeDownCast(muscles.get(k))
            out_arrays["passive_force"][i, k] = mus.getPassiveFiberForceAlongTendon(state)
            out_arrays["fiber_length"][i, k] = mus.getFiberLength(state)
            out_arrays["pennation"][i, k] = mus.getPennationAngle(state)
            out_arrays["norm_fiber_velocity"][i, k] = mus.getNormalizedFiberVelocity(state)
            out_arrays["f_active_length"][i, k] = mus.getActiveForceLengthMultiplier(state)
            out_arrays["f_velocity"][i, k] = mus.getForceVelocityMultiplier(state)
            out_arrays["f_passive"][i, k] = mus.getPassiveForceMultiplier(state)
    params = {k: np.array(v) for k, v in {
        "max_isometric_force": [muscles.get(k).getMaxIsometricForce() for k in range(m)],
        "optimal_fiber_length": [muscles.get(k).getOptimalFiberLength() for k in range(m)],
        "tendon_slack_length": [muscles.get(k).getTendonSlackLength() for k in range(m)],
        "pennation_at_optimal": [muscles.get(k).getPennationAngleAtOptimalFiberLength() for k in range(m)],
        "max_contraction_velocity": [muscles.get(k).getMaxContractionVelocity() for k in range(m)],
        "min_activation": [osim.Millard2012EquilibriumMuscle.safeDownCast(muscles.get(k)).get_minimum_activation()
                           for k in range(m)],
    }.items()}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp, time=t, muscle_names=np.array(muscle_names), coordinate_names=np.array(coordinates),
             model_coordinate_names=np.array(coord_names), q=q_out, qd=qd_out, moment_arms=moment_arms,
             **out_arrays, **{"param_" + k: v for k, v in params.items()})
    tmp.replace(out)
    return out


def _reserve(osim, coord: str, optimal_force: float):
    act = osim.CoordinateActuator(coord)
    act.setName(f"reserve_{coord}")
    act.setOptimalForce(optimal_force)
    act.setMinControl(-np.inf)
    act.setMaxControl(np.inf)
    return act


def run_static_optimization(model_path: str, motion: str, external_loads: str | None, out_dir: str,
                            start: float, end: float, cutoff_hz: float = 12.0, reserve_force: float = 1.0,
                            residual_force: float = 1000.0, max_iterations: int = 100) -> dict:
    """Run OpenSim's StaticOptimization on [start, end]; returns timings and the written files.

    The model gets a CoordinateActuator on every coordinate (1 N·m; the pelvis ones 1000) and is written with
    an AnalyzeTool set-up file into ``out_dir``; the tool runs from that set-up, as the OpenSim GUI does.
    """
    import opensim as osim

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    model = osim.Model(str(model_path))
    cs = model.getCoordinateSet()
    for j in range(cs.getSize()):
        name = cs.get(j).getName()
        model.addForce(_reserve(osim, name, residual_force if name in PELVIS_COORDS else reserve_force))
    model_file = out_dir / "model_with_reserves.osim"
    model.printToXML(str(model_file))
    loads = ""
    if external_loads:
        ext = osim.ExternalLoads(str(external_loads), True)
        data = Path(ext.getDataFileName())
        if not data.is_absolute():
            data = (Path(external_loads).resolve().parent / data).resolve()
        ext.setDataFileName(str(data))
        ext_file = out_dir / "external_loads.xml"
        ext.printToXML(str(ext_file))
        loads = f"<external_loads_file>{ext_file}</external_loads_file>"
    setup = out_dir / "so_setup.xml"
    setup.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><AnalyzeTool name="bench">
<model_file>{model_file}</model_file><replace_force_set>false</replace_force_set>
<results_directory>{out_dir}</results_directory><output_precision>8</output_precision>
<initial_time>{start}</initial_time><final_time>{end}</final_time><solve_for_equilibrium_for_auxiliary_states>false</solve_for_equilibrium_for_auxiliary_states>
<AnalysisSet name="Analyses"><objects><StaticOptimization name="StaticOptimization"><on>true</on>
<start_time>{start}</start_time><end_time>{end}</end_time><step_interval>1</step_interval><in_degrees>true</in_degrees>
<use_model_force_set>true</use_model_force_set><activation_exponent>2</activation_exponent>
<use_muscle_physiology>true</use_muscle_physiology><optimizer_convergence_criterion>0.0001</optimizer_convergence_criterion>
<optimizer_max_iterations>{max_iterations}</optimizer_max_iterations></StaticOptimization></objects></AnalysisSet>
{loads}<coordinates_file>{Path(motion).resolve()}</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>{cutoff_hz}</lowpass_cutoff_frequency_for_coordinates>
</AnalyzeTool></OpenSimDocument>
""")
    tool = osim.AnalyzeTool(str(setup))
    t0 = time.perf_counter()
    tool.run()
    wall = time.perf_counter() - t0
    act_files = sorted(out_dir.glob("bench_StaticOptimization_activation.sto"))
    n_frames = 0
    if act_files:
        lines = act_files[0].read_text().splitlines()
        header_end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
        n_frames = len([line for line in lines[header_end + 2:] if line.strip()])
    return {"wall_s": wall, "frames": n_frames, "ms_per_frame": 1e3 * wall / max(n_frames, 1),
            "activation_file": str(act_files[0]) if act_files else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("extract")
    e.add_argument("--model", required=True)
    e.add_argument("--motion", required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--cutoff", type=float, default=12.0)
    e.add_argument("--start", type=float, default=-np.inf)
    e.add_argument("--end", type=float, default=np.inf)
    e.add_argument("--coordinates", nargs="*", default=None)
    e.add_argument("--stride", type=int, default=1, help="every k-th frame only")
    s = sub.add_parser("so")
    s.add_argument("--model", required=True)
    s.add_argument("--motion", required=True)
    s.add_argument("--external-loads", default=None)
    s.add_argument("--out", required=True)
    s.add_argument("--start", type=float, required=True)
    s.add_argument("--end", type=float, required=True)
    s.add_argument("--cutoff", type=float, default=12.0)
    s.add_argument("--timing-json", default=None)
    s.add_argument("--reserve-force", type=float, default=1.0, help="optimal force of every joint's reserve, N·m")
    s.add_argument("--residual-force", type=float, default=1000.0,
                   help="optimal force of the pelvis residuals, N / N·m (small = expensive)")
    s.add_argument("--max-iterations", type=int, default=100,
                   help="IPOPT iterations per frame (OpenSim's default 100; a full-body model may need more)")
    a = p.parse_args(argv)
    if a.cmd == "extract":
        extract(a.model, a.motion, a.out, a.cutoff, a.start, a.end, a.coordinates, a.stride)
        return 0
    info = run_static_optimization(a.model, a.motion, a.external_loads, a.out, a.start, a.end, a.cutoff,
                                   a.reserve_force, a.residual_force, a.max_iterations)
    text = json.dumps(info)
    if a.timing_json:
        Path(a.timing_json).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
