"""A jump's external loads (GRF per foot, aerodynamic load per body part) for OpenSim's tools: one ``.mot`` with
every load and an ``ExternalLoads`` XML with one ``ExternalForce`` per load, so that OpenSim's
InverseDynamicsTool on the jump's ``_model.osim`` and ``_ik.mot`` applies the wrenches takeoff's ID applied.

Convention (checked against ``takeoff.dynamics.external_loads``): takeoff applies a FootLoad / BodyPartLoad as
the world wrench about the origin (f, m + p x f) -- f at p plus the moment m as a free moment (for the aerodynamic
parts "the moment about p", the same thing). OpenSim's ExternalForce applies the force at the point and the
torque as a free body torque: (f, p x f + torque). So torque = m, unchanged; forces, points and torques are all in
ground = the table frame. Missing values (NaN) are no load in takeoff's ID (component-wise zero); they are written
as 0 here, as OpenSim would otherwise propagate NaN.

Columns per load, prefix P (``ground_force_1`` right foot, ``ground_force_2`` left foot, ``aero_<part>``):
``P_vx P_vy P_vz`` (N), ``P_px P_py P_pz`` (m), ``P_mx P_my P_mz`` (N·m). The XML's identifiers are ``P_v``,
``P_p``, ``P_m`` (OpenSim appends x, y, z).
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from takeoff.errors import InputError
from takeoff.fileio import atomic_write_text
from takeoff.opensim_files import write_storage

DEFAULT_FOOT_BODIES = {"right": "calcn_r", "left": "calcn_l"}
FOOT_PREFIX = {"right": "ground_force_1", "left": "ground_force_2"}
FRAME = "table (X along the table, Y normal up, Z right)"


def _finite(a, n: int, what: str, path) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape == (3,):
        a = np.broadcast_to(a, (n, 3))
    if a.shape != (n, 3):
        raise InputError(f"{what} has shape {a.shape}, expected ({n}, 3) (one row per frame)", path)
    return np.where(np.isfinite(a), a, 0.0)


def foot_bodies_of(model) -> dict[str, str]:
    """'right'/'left' -> the body carrying that foot's GRF in ``model`` (its 2nd-metatarsal contact's body, as
    takeoff's ID applies it)."""
    from takeoff.dynamics.inverse_dynamics import foot_body

    return {side: foot_body(model, side) for side in ("right", "left")}


def external_load_table(result, foot_bodies: dict[str, str] | None = None, path=None):
    """Every external load of ``result`` as (loads, names, values): loads = list of (name, body, prefix);
    names: the .mot columns; values (n, 9 * n_loads) N, m, N·m, table frame, NaN written as 0."""
    feet = {**DEFAULT_FOOT_BODIES, **(foot_bodies or {})}
    n = int(np.asarray(result.time).shape[0])
    loads, names, cols = [], [], []

    def add(name, body, prefix, force, point, moment):
        loads.append((name, body, prefix))
        for kind, arr, what in (("v", force, "force"), ("p", point, "point"), ("m", moment, "moment")):
            a = _finite(arr, n, f"{name}: {what}", path)
            for k, ax in enumerate("xyz"):
                names.append(f"{prefix}_{kind}{ax}")
                cols.append(a[:, k])

    for i, (side, fl) in enumerate((result.grf or {}).items(), start=1):
        if side in feet:
            body, prefix = feet[side], FOOT_PREFIX.get(side, f"ground_force_{i}")
        else:   # a GRF keyed by body name (takeoff's ID accepts one)
            body, prefix = side, f"ground_force_{i}"
        add(f"grf_{side}", body, prefix, fl.force, fl.point, fl.moment)
    for part, bl in (result.aero or {}).items():
        add(f"aero_{part}", bl.body, f"aero_{part}", bl.force, bl.point, bl.moment)
    if len(set(names)) != len(names):
        raise InputError(f"two external loads share a column prefix ({[p for _, _, p in loads]})", path)
    values = np.column_stack(cols) if cols else np.empty((n, 0))
    return loads, names, values


def external_loads_xml(loads, datafile: str, name: str = "external_loads") -> str:
    """OpenSim 4 ``ExternalLoads`` document: one ExternalForce per (name, body, prefix), all in ground."""
    parts = [f'<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">\n'
             f'\t<ExternalLoads name="{escape(name)}">\n\t\t<objects>\n']
    for load, body, prefix in loads:
        parts.append(
            f'\t\t\t<ExternalForce name="{escape(load)}">\n'
            f'\t\t\t\t<appliesForce>true</appliesForce>\n'
            f'\t\t\t\t<applied_to_body>{escape(body)}</applied_to_body>\n'
            f'\t\t\t\t<force_expressed_in_body>ground</force_expressed_in_body>\n'
            f'\t\t\t\t<point_expressed_in_body>ground</point_expressed_in_body>\n'
            f'\t\t\t\t<force_identifier>{escape(prefix)}_v</force_identifier>\n'
            f'\t\t\t\t<point_identifier>{escape(prefix)}_p</point_identifier>\n'
            f'\t\t\t\t<torque_identifier>{escape(prefix)}_m</torque_identifier>\n'
            f'\t\t\t\t<data_source_name>{escape(Path(datafile).name)}</data_source_name>\n'
            f'\t\t\t</ExternalForce>\n')
    parts.append(f'\t\t</objects>\n\t\t<groups />\n\t\t<datafile>{escape(datafile)}</datafile>\n'
                 f'\t</ExternalLoads>\n</OpenSimDocument>\n')
    return "".join(parts)


def write_external_loads(result, mot_path: str | Path, xml_path: str | Path, model=None,
                         foot_bodies: dict[str, str] | None = None) -> tuple[Path, Path]:
    """Write ``result``'s GRF (2 feet) and aerodynamic loads (per part) as one OpenSim ``.mot`` (mot_path) and
    the ``ExternalLoads`` XML (xml_path) that applies each to its body (module doc for the columns).

    The feet's bodies: ``foot_bodies`` where given, else those of ``model``'s 2nd-metatarsal contacts (as takeoff's
    ID applies the GRF), else calcn_r / calcn_l. The XML names the data file relative to its own folder when both
    lie in one folder (OpenSim resolves it from there), else by its absolute path. Returns (mot_path, xml_path)."""
    mot_path, xml_path = Path(mot_path), Path(xml_path)
    feet = dict(foot_bodies or {})
    if model is not None:
        feet = {**foot_bodies_of(model), **feet}
    loads, names, values = external_load_table(result, feet, mot_path)
    if model is not None:
        missing = sorted({b for _, b, _ in loads if b not in model.body_names})
        if missing:
            raise InputError(f"external loads are applied to bodies the model lacks: {missing}", xml_path)
    header = {"DataType": "double", "frame": FRAME,
              "loads": " ".join(f"{p}:{b}" for _, b, p in loads)}
    write_storage(mot_path, result.time, names, values, title="takeoff external loads", extra_header=header)
    same = mot_path.resolve().parent == xml_path.resolve().parent
    datafile = mot_path.name if same else str(mot_path.resolve())
    atomic_write_text(xml_path, external_loads_xml(loads, datafile, name=f"{mot_path.stem}"))
    return mot_path, xml_path


# --- replay in OpenSim's InverseDynamicsTool (a subprocess: opensim cannot share a process with casadi) ---------

OSIM_ID_SCRIPT = r"""
import json, sys, time
import opensim as osim
osim.Logger.setLevelString("warn")
a = json.loads(sys.argv[1])
model = osim.Model(a["osim"])
tool = osim.InverseDynamicsTool()
tool.setModel(model)
tool.setCoordinatesFileName(a["ik"])
tool.setExternalLoadsFileName(a["xml"])
tool.setLowpassCutoffFrequency(-1)          # no filter: the splines of the coordinates as written
tool.setStartTime(a["start"])
tool.setEndTime(a["end"])
tool.setResultsDir(a["out"])
tool.setOutputGenForceFileName(a["name"])
excluded = osim.ArrayStr()
excluded.append("Muscles")
tool.setExcludedForces(excluded)
t0 = time.perf_counter()
ok = tool.run()
seconds = time.perf_counter() - t0
# the tool's own derivatives: quintic GCV splines (no smoothing) of each column of the coordinates file
store = osim.Storage(a["ik"])
splines = osim.GCVSplineSet(5, store)
table = osim.TimeSeriesTable(a["ik"])
times = [t for t in table.getIndependentColumn() if a["start"] - 1e-9 <= t <= a["end"] + 1e-9]
d1, d2 = osim.StdVectorInt(), osim.StdVectorInt()
d1.append(0)
d2.append(0)
d2.append(0)
deriv = {}
for i in range(splines.getSize()):
    s = splines.get(i)
    x = [osim.Vector(1, t) for t in times]
    deriv[s.getName()] = [[s.calcDerivative(d1, v) for v in x], [s.calcDerivative(d2, v) for v in x]]
print("OSIMID " + json.dumps({"ok": bool(ok), "seconds": seconds, "times": times, "derivatives": deriv}))
"""


def run_opensim_id(osim_path, ik_path, xml_path, out_dir, start: float, end: float, name: str = "opensim_id.sto",
                   timeout: float = 600.0) -> dict:
    """OpenSim's InverseDynamicsTool on the .osim, the coordinates .mot and the ExternalLoads XML (no filter), in
    a subprocess. Returns {'sto': path of its generalized forces, 'seconds': the tool's run time, 'times',
    'qd'/'qdd': coordinate -> (n,) its spline derivatives (rad/s, rad/s^2 or m/s, m/s^2)}."""
    import json
    import subprocess
    import sys

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    args = {"osim": str(Path(osim_path).resolve()), "ik": str(Path(ik_path).resolve()),
            "xml": str(Path(xml_path).resolve()), "out": str(out_dir.resolve()), "start": float(start),
            "end": float(end), "name": name}
    run = subprocess.run([sys.executable, "-c", OSIM_ID_SCRIPT, json.dumps(args)], capture_output=True, text=True,
                         timeout=timeout)
    line = next((x for x in run.stdout.splitlines() if x.startswith("OSIMID ")), None)
    if run.returncode != 0 or line is None:
        raise InputError(f"OpenSim's InverseDynamicsTool failed (rc {run.returncode}): "
                         f"{(run.stderr or run.stdout)[-2000:]}", xml_path)
    got = json.loads(line[7:])
    if not got["ok"]:
        raise InputError("OpenSim's InverseDynamicsTool reported failure", xml_path)
    d = got["derivatives"]
    return {"sto": out_dir / name, "seconds": got["seconds"], "times": np.array(got["times"]),
            "qd": {k: np.array(v[0]) for k, v in d.items()}, "qdd": {k: np.array(v[1]) for k, v in d.items()}}


def opensim_to_takeoff(model, names, values) -> np.ndarray:
    """OpenSim ID columns (``<coord>_moment``/``_force`` of every .osim coordinate; values (n, k)) -> takeoff's
    generalized forces (n, nq): a coupled coordinate's force adds slope x its own to its independent coordinate
    (virtual work; OpenSim's ID ignores the coupler constraints)."""
    from takeoff.model.osim_export import fold_coupled_forces

    col = {}
    for j, nm in enumerate(names):
        for suffix in ("_moment", "_force"):
            if nm.endswith(suffix):
                col[nm[: -len(suffix)]] = values[:, j]
    missing = [c for c in model.coordinate_names if c not in col]
    if missing:
        raise InputError(f"OpenSim's ID has no column for coordinates {missing[:5]}")
    return fold_coupled_forces(model, col)


def spline_derivatives(time: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qd, qdd (n, nq) from a not-a-knot cubic spline of q (n, nq) over time (n,) s."""
    from scipy.interpolate import CubicSpline

    cs = CubicSpline(time, q, axis=0)
    return cs(time, 1), cs(time, 2)


COORDINATE_GROUPS = {
    "pelvis residuals": ("pelvis_",),
    "hip": ("hip_",),
    "knee": ("knee_",),
    "ankle": ("ankle_", "subtalar_", "mtp_"),
    "lumbar": ("L5_S1_", "Abs_"),   # Abs_t1, Abs_t2: the abdomen's translations (N)
}


def agreement_by_group(model, ref: np.ndarray, other: np.ndarray, frames: np.ndarray) -> dict[str, dict]:
    """Per coordinate group (``COORDINATE_GROUPS``): max |other - ref| over ``frames`` (index array), the peak
    |ref| there, their ratio, the unit and the worst coordinate; a group with rotations (N·m) and translations (N)
    is listed as two ('pelvis residuals (moment)', '... (force)'). ref, other: (n, nq) takeoff order."""
    out = {}
    rot = np.array([str(t).lower().startswith("rot") for t in model.coordinate_types])
    for group, prefixes in COORDINATE_GROUPS.items():
        idx = [i for i, c in enumerate(model.coordinate_names) if c.startswith(prefixes)]
        for kind, mask in (("moment", rot), ("force", ~rot)):
            sel = [i for i in idx if mask[i]]
            if not sel:
                continue
            d = np.abs(other[np.ix_(frames, sel)] - ref[np.ix_(frames, sel)])
            peak = float(np.nanmax(np.abs(ref[np.ix_(frames, sel)])))
            key = f"{group} ({kind})" if any(mask[i] for i in idx) and any(~mask[i] for i in idx) else group
            out[key] = {"max_abs": float(np.nanmax(d)), "peak": peak, "rel": float(np.nanmax(d) / max(peak, 1e-12)),
                        "unit": "N·m" if kind == "moment" else "N",
                        "worst": model.coordinate_names[sel[int(np.nanargmax(np.nanmax(d, axis=0)))]]}
    return out
