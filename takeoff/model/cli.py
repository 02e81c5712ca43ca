"""`takeoff model import|export|info|moment-arms|scale`: convert an OpenSim model (and back), describe a model,
evaluate muscle geometry, scale a model to an athlete. Every MODEL argument is read by
``takeoff.model.resolve.load_model_arg``: ``default`` (or nothing) is the shipped model, as for ik, id and so."""
from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from pathlib import Path


MODEL_HELP = "takeoff model file, or 'default' (the shipped model, also when omitted)"


def register(subparsers) -> None:
    p = subparsers.add_parser("model", help="musculoskeletal model: import from / export to OpenSim, info, moment "
                                            "arms, scale to an athlete")
    sub = p.add_subparsers(dest="model_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    imp = sub.add_parser("import", help="convert an OpenSim .osim model into a takeoff model file (needs opensim)")
    imp.add_argument("osim", help="OpenSim model (.osim)")
    imp.add_argument("--out", required=True, help="takeoff model file to write (.json)")
    imp.add_argument("--muscles", default="all",
                     help="'all' (default), 'none', 'default' (leg + lumbar muscles) or comma-separated names")
    imp.add_argument("--check-poses", type=int, default=200,
                     help="random poses for the comparison with OpenSim stored in the import report (0: skip)")
    imp.add_argument("--cache-dir", default=None, metavar="DIR",
                     help="keep the sampled OpenSim muscle paths and the walks that screen them for jumps here, "
                          "and reuse them on the next import")
    imp.add_argument("--length-reference", default=None, metavar="OSIM",
                     help="scale each muscle's optimal fibre and tendon slack lengths so that its normalised fibre "
                          "lengths follow this model's (same muscle names; one scaled by OpenSim), for a skeleton "
                          "scaled without its muscles (takeoff.model.muscle_calibration)")
    imp.set_defaults(func=_import)

    exp = sub.add_parser("export", help="write a takeoff model file as an OpenSim .osim model (skeleton, markers, "
                                        "muscles on function-based paths for OpenSim 4.5+; opensim not needed)")
    exp.add_argument("file", nargs="?", default=None, help=MODEL_HELP)
    exp.add_argument("--out", required=True, help="OpenSim model to write (.osim)")
    exp.add_argument("--gravity", nargs=3, type=float, default=None, metavar=("GX", "GY", "GZ"),
                     help="gravity in the ground frame, m/s^2 (default: the model's)")
    exp.add_argument("--keypoint-skeleton", default=None, metavar="SKELETON",
                     help="name this skeleton's keypoint sites by their bare keypoint names, as the session's .trc "
                          "columns (default: every site is SKELETON:KEYPOINT)")
    exp.add_argument("--no-muscles", action="store_true",
                     help="leave the muscles out (the skeleton and markers only, for OpenSim before 4.5)")
    exp.set_defaults(func=_export)

    info = sub.add_parser("info", help="bodies, coordinates, muscles, mass, sites of a model file")
    info.add_argument("file", nargs="?", default=None, help=MODEL_HELP)
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(func=_info)

    ma = sub.add_parser("moment-arms", help="musculotendon lengths and moment arms at given poses")
    ma.add_argument("file", nargs="?", default=None, help=MODEL_HELP)
    ma.add_argument("--poses", required=True,
                    help="CSV, one row per pose, columns named by coordinate (rad, m); missing coordinates "
                         "take the model's default value")
    ma.add_argument("--json", action="store_true", help="print JSON (the only output format)")
    ma.set_defaults(func=_moment_arms)

    sc = sub.add_parser(
        "scale", help="scale a model to an athlete (height, mass; segments from a .trc) for takeoff ik / id / so",
        description="Scale a model to an athlete the way takeoff process does (takeoff.model.scaling.scale_model): "
                    "every body by height / model height and every mass by mass / model mass, muscle strength by "
                    "the Handsfield height x mass regression (x2 for athletes). With --trc (the athlete's 3D "
                    "keypoints, e.g. takeoff triangulate's .trc or a processed jump's jumps/<key>.trc) each segment "
                    "is scaled by its measured length instead (median over frames, corrected for the points' "
                    "noise), as the pipeline does; segments the .trc cannot measure keep the height factor. "
                    "Also locks the joints the pipeline locks (--locks). The result is a takeoff model .json for "
                    "takeoff ik / id / so --model.")
    sc.add_argument("file", nargs="?", default=None, metavar="MODEL",
                    help="model to scale: a takeoff model file, or 'default' (the shipped, unscaled 84 kg model; "
                         "also when omitted)")
    sc.add_argument("--height-m", type=float, required=True, metavar="H",
                    help="athlete's standing height, m (as height_m in session.toml)")
    sc.add_argument("--mass-kg", type=float, required=True, metavar="M",
                    help="athlete's mass, kg (as mass_kg in session.toml)")
    sc.add_argument("--equipment-kg", type=float, default=0.0, metavar="KG",
                    help="skis, bindings and boots, carried at the feet (as equipment_kg in session.toml; default 0)")
    sc.add_argument("--trc", type=Path, default=None, metavar="FILE.trc",
                    help="3D keypoints of the athlete (.trc, table frame): segment lengths from them, as the "
                         "pipeline scales")
    sc.add_argument("--skeleton", choices=["blazepose", "halpe26", "coco17"], default=None,
                    help="keypoint set of the .trc names (default: the model's keypoint set that matches most names)")
    sc.add_argument("--locks", choices=("pipeline", "model"), default="pipeline",
                    help="pipeline (default): lock the subtalar and MTP joints (the ski boot) and, when the "
                         "keypoints have no hand points (Halpe-26, COCO-17; with no --trc/--skeleton: kept free), "
                         "the forearm and wrist rotations, as takeoff process does; model: keep the model's locks")
    sc.add_argument("--out", required=True, type=Path, help="takeoff model file to write (.json)")
    sc.add_argument("--json", action="store_true", help="print what was done as JSON")
    sc.set_defaults(func=_scale)


@contextmanager
def _stage(label: str):
    """Print ``model import: label ...`` on stderr, then the seconds it took (a long import shows where it is)."""
    sys.stderr.write(f"model import: {label} ...\n")
    sys.stderr.flush()
    start = time.perf_counter()
    yield
    sys.stderr.write(f"model import: {label}: done in {time.perf_counter() - start:.1f} s\n")
    sys.stderr.flush()


def _import(args) -> int:
    from takeoff.errors import InputError
    from takeoff.fileio import check_outputs
    from takeoff.model import import_osim, save_model

    check_outputs({"--out": args.out}, inputs=[args.osim])
    choice = args.muscles.strip()
    if choice.lower() == "none":
        muscles = None
    elif choice.lower() == "all":
        muscles = "all"
    elif choice.lower() == "default":
        from takeoff.model.osim_muscles import default_muscle_selection

        with _stage(f"selecting the default (leg and lumbar) muscles of {args.osim}"):
            muscles = default_muscle_selection(args.osim)
    else:
        muscles = [m.strip() for m in choice.split(",") if m.strip()]
    what = ("skeleton only" if muscles is None else f"{'all' if muscles == 'all' else len(muscles)} muscles, "
            "whose paths are sampled and fitted (minutes)")
    checks = f", checked against OpenSim at {args.check_poses} poses" if args.check_poses else ""
    with _stage(f"importing {args.osim} ({what}{checks})"):
        model = import_osim(args.osim, muscles=muscles, check_poses=args.check_poses,
                            muscle_cache_dir=args.cache_dir)
    from takeoff.model.muscle_calibration import STRETCHED, stretched_at_default_pose

    if args.length_reference:
        if model.muscles is None:
            raise InputError("--length-reference scales muscles, but the import has none (--muscles none)",
                             args.osim)
        from takeoff.model.model import model_from_dict
        from takeoff.model.muscle_calibration import calibrated_document

        with _stage(f"scaling the muscles' length parameters against {args.length_reference}"):
            doc, summary = calibrated_document(model.document, args.osim, args.length_reference)
            model = model_from_dict(doc, model.path)
        print(summary)
    stretched = stretched_at_default_pose(model)
    if stretched:
        listing = ", ".join(f"{n} {v:.2f}" for n, v in stretched[:6]) + (f" and {len(stretched) - 6} more"
                                                                         if len(stretched) > 6 else "")
        print(f"warning: with a rigid tendon, {len(stretched)} muscles' fibres lie beyond {STRETCHED:g} optimal "
              f"lengths at the default pose ({listing}): their tendon slack lengths do not fit the skeleton "
              "(scaled without its muscles?), and static optimisation will find them weak; --length-reference "
              "MODEL.osim (a model with the same muscles scaled by OpenSim) rescales them", file=sys.stderr)
    with _stage(f"writing {args.out}"):
        save_model(model, args.out)
    print(f"wrote {args.out}")
    print(_summary_text(model, brief=True))
    return 0


def _export(args) -> int:
    from takeoff.errors import InputError
    from takeoff.model.resolve import is_default, load_model_arg
    from takeoff.fileio import check_outputs
    from takeoff.model.model import DEFAULT_MODEL_PATH
    from takeoff.model.osim_export import LINK_MASS_KG, coupled_coordinates, export_osim, link_bodies

    source = DEFAULT_MODEL_PATH if is_default(args.file) else args.file
    check_outputs({"--out": args.out}, inputs=[source])
    if Path(args.out).suffix.lower() != ".osim":
        raise InputError(f"--out must be an OpenSim model file ending in .osim, found "
                         f"{Path(args.out).suffix or 'no suffix'!r}", args.out)
    model = load_model_arg(args.file, osim=False)
    start = time.perf_counter()
    export_osim(model, args.out, gravity=args.gravity, keypoint_skeleton=args.keypoint_skeleton,
                muscles=not args.no_muscles)
    coupled = coupled_coordinates(model)
    extra = [n for n in coupled if n not in model.dependent_coordinates]
    links = len(link_bodies(model))
    print(f"wrote {args.out} ({time.perf_counter() - start:.2f} s): {len(model.body_names)} bodies "
          f"(+ {links} link bodies of {LINK_MASS_KG:g} kg), {model.n_coordinates} coordinates + {len(coupled)} "
          f"coupled ones "
          f"(CoordinateCouplerConstraints), mass {model.mass:.3f} kg")
    if extra:
        print(f"  {len(extra)} coupled coordinates exist only in the .osim (axis chains of fitted joints, e.g. "
              f"{extra[0]}); they are free to satisfy constraints: assembly sets them from the model's coordinates")
    if model.muscles is None or args.no_muscles:
        print("  no muscles" + (" (--no-muscles)" if model.muscles is not None else " (the model has none)")
              + "; no mesh geometry")
    else:
        ms = model.muscles
        blended = sum(p.blend is not None for p in ms.polynomials)
        print(f"  {ms.n_muscles} muscles (DeGrooteFregly2016, rigid tendons) on FunctionBasedPath length functions of "
              f"their coordinates, as takeoff's: {ms.n_muscles - blended} MultivariatePolynomialFunctions"
              + (f", {blended} ExpressionBasedFunctions (paths blended between two polynomials)" if blended else "")
              + "; they need OpenSim 4.5 or later (--no-muscles for an older one); no path points, no mesh geometry")
    return 0


def describe(model) -> dict:
    """Plain-data description of a model (what `takeoff model info --json` prints)."""
    pm = model.pin_model
    muscles = model.muscles
    rep = model.import_report
    return {
        "name": model.name, "file": None if model.path is None else str(model.path),
        "mass_kg": model.mass,
        "bodies": [{"name": b, "mass_kg": float(next(x["mass"] for x in model.document["bodies"] if x["name"] == b))}
                   for b in model.body_names],
        "coordinates": [{"name": n, "type": t, "range": [float(r[0]), float(r[1])], "locked": bool(lk),
                         "default": float(d)}
                        for n, t, r, lk, d in zip(model.coordinate_names, model.coordinate_types,
                                                  model.coordinate_ranges, model.locked, model.default_q)],
        "dependent_coordinates": model.dependent_coordinates,
        "pinocchio": {"njoints": int(pm.njoints), "nq": int(pm.nq), "nv": int(pm.nv)},
        "markers": sorted(model.markers),
        "sites": {sk: list(pts) for sk, pts in model.sites.items()},
        "contacts": {side: {k: [v[0], v[1].tolist()] for k, v in pts.items()} for side, pts in model.contacts.items()},
        "muscles": None if muscles is None else list(muscles.names),
        "gravity": model.gravity.tolist(),
        "import_report": {k: v for k, v in rep.items()},
    }


def _summary_text(model, brief: bool = False) -> str:
    d = describe(model)
    lines = [f"model {d['name']}" + (f" ({d['file']})" if d["file"] else ""),
             f"  mass {d['mass_kg']:.3f} kg, {len(d['bodies'])} bodies, {len(d['coordinates'])} coordinates "
             f"(q order below), {len(d['markers'])} markers, muscles: "
             + ("none (kinematics and dynamics only)" if d["muscles"] is None else f"{len(d['muscles'])}")]
    chk = d["import_report"].get("opensim_check")
    if chk:
        lines.append(f"  vs OpenSim at {chk['n_poses']} random poses: mass error {chk['mass_error_kg']:.2e} kg, "
                     f"CoM max {chk['com_max_error_m'] * 1e3:.2f} mm, point max {chk['max_point_error_m'] * 1e3:.2f} mm")
    for f in d["import_report"].get("fitted_joints", []):
        lines.append(f"  approximated joint {f['joint']} ({f['coordinate']}): {f['revolutes']} revolutes, "
                     f"probe error max {f['max_error_m'] * 1e3:.2f} mm, rms {f['rms_error_m'] * 1e3:.2f} mm")
    if brief:
        return "\n".join(lines)
    lines.append("coordinates (q order; * locked):")
    for c in d["coordinates"]:
        unit = "m" if c["type"] == "translation" else "rad"
        lines.append(f"  {c['name']:<24s} {c['type']:<11s} [{c['range'][0]:8.3f}, {c['range'][1]:8.3f}] {unit}"
                     f"{'  *locked' if c['locked'] else ''}")
    if d["dependent_coordinates"]:
        lines.append("dependent (coupled, not in q):")
        for n, info in d["dependent_coordinates"].items():
            how = (f"{info['slope']:+.4g} * {info['independent']} {info['intercept']:+.4g}"
                   if info.get("slope") is not None else f"{info['function']}({info['independent']})")
            lines.append(f"  {n:<24s} = {how}")
    lines.append("bodies: " + ", ".join(f"{b['name']} {b['mass_kg']:.3f}" for b in d["bodies"]))
    for sk, names in d["sites"].items():
        lines.append(f"sites {sk} ({len(names)}): {', '.join(names)}")
    for side, pts in d["contacts"].items():
        lines.append(f"contacts {side}: " + ", ".join(f"{k} on {v[0]}" for k, v in pts.items()))
    if d["markers"]:
        lines.append(f"markers ({len(d['markers'])}): {', '.join(d['markers'])}")
    if d["muscles"] is not None:
        lines.append(f"muscles ({len(d['muscles'])}): {', '.join(d['muscles'])}")
    return "\n".join(lines)


def _info(args) -> int:
    from takeoff.model.resolve import load_model_arg

    model = load_model_arg(args.file, osim=False)
    if args.json:
        print(json.dumps(describe(model), indent=1, default=float))
    else:
        print(_summary_text(model))
    return 0


def read_poses_csv(path, model) -> dict:
    """Poses CSV -> {coordinate: (n,) values}; unknown columns are an InputError, missing ones take defaults."""
    import csv

    import numpy as np

    from takeoff.errors import InputError

    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"cannot read poses ({exc})", p) from None
    if len(rows) < 2:
        raise InputError("expected a header of coordinate names and at least one row of values", p)
    header = [h.strip() for h in rows[0]]
    known = set(model.coordinate_names) | set(model.dependent_coordinates)
    unknown = [h for h in header if h not in known]
    if unknown:
        raise InputError(f"unknown coordinate columns {unknown}; expected names from "
                         f"{', '.join(model.coordinate_names)}", p)
    try:
        values = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise InputError(f"non-numeric value ({exc})", p) from None
    if values.shape[1] != len(header):
        raise InputError(f"rows have {values.shape[1]} values, header has {len(header)} columns", p)
    n = len(values)
    poses = {c: np.full(n, d) for c, d in zip(model.coordinate_names, model.default_q)}
    for j, h in enumerate(header):
        poses[h] = values[:, j]
    for dep, info in model.dependent_coordinates.items():
        if dep not in header and info.get("slope") is not None:
            poses[dep] = info["slope"] * poses[info["independent"]] + info["intercept"]
    return poses


def _moment_arms(args) -> int:
    from takeoff.model.muscles import moment_arm_report
    from takeoff.model.resolve import load_model_arg

    model = load_model_arg(args.file, osim=False)
    poses = read_poses_csv(args.poses, model)
    muscles = model.require_muscles()
    if not len(muscles.names):
        from takeoff.errors import InputError

        raise InputError("the model has no muscles (its muscle set is empty): moment arms need a model imported "
                         "with muscles (takeoff model import --muscles all|default)", model.path or args.file)
    json.dump(moment_arm_report(muscles, poses), sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


def _best_skeleton(model, names) -> str | None:
    """The model's keypoint set whose site names match most of ``names`` (None when none matches any)."""
    counts = {sk: len(set(names) & set(sites)) for sk, sites in model.sites.items()}
    best = max(counts, key=counts.get, default=None)
    return best if best is not None and counts[best] > 0 else None


def scale_to_athlete(model, height_m: float, mass_kg: float, trc=None, skeleton: str | None = None,
                     locks: str = "pipeline"):
    """``model`` scaled to the athlete as ``takeoff process`` scales it (``takeoff.model.scaling.scale_model``;
    with ``trc``, segment factors from the keypoints by ``segment_scales_from_keypoints`` with the points' noise
    covariance, as ``takeoff.kinematics.athlete_fit.fit_athlete``), with the pipeline's locked coordinates
    (``takeoff.pipeline.process.BOOT_LOCKED``, and ``HAND_COORDINATES`` when the keypoints have no hand point)
    when ``locks`` is 'pipeline'. Returns (scaled model, info dict)."""
    import copy

    import numpy as np

    from takeoff.errors import InputError
    from takeoff.kinematics.filtering import point_noise_covariance, sample_rate
    from takeoff.model.model import model_from_dict
    from takeoff.model.scaling import model_height, scale_model, segment_scales_from_keypoints
    from takeoff.pipeline.process import BOOT_LOCKED, HAND_COORDINATES, HAND_KEYPOINTS

    for flag, v in (("--height-m", height_m), ("--mass-kg", mass_kg)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{flag} must be a positive number, found {v:g}")
    if not 1.0 < height_m < 2.5:
        raise InputError(f"--height-m {height_m:g}: expected the athlete's height in metres (1-2.5)")
    if not 20.0 <= mass_kg <= 250.0:
        raise InputError(f"--mass-kg {mass_kg:g}: expected the athlete's mass in kilograms (20-250)")
    names, segments, noise = None, {}, None
    if trc is not None:
        from takeoff.kinematics.cli import check_marker_units
        from takeoff.opensim_files import read_trc

        md = read_trc(trc)
        check_marker_units(md, trc)
        names = list(md.names)
        skeleton = skeleton or _best_skeleton(model, names)
        if skeleton is None or skeleton not in model.sites:
            raise InputError(f"no keypoint set of the model ({', '.join(model.sites) or 'none'}) matches the .trc's "
                             f"point names ({', '.join(names[:6])}...): segment scaling needs keypoints (give "
                             "--skeleton, or leave --trc out to scale by height and mass only)", trc)
        try:
            rate = sample_rate(md.time) if len(md.time) > 1 else float(md.rate)
        except ValueError as exc:
            raise InputError(str(exc), trc) from None
        try:
            noise = point_noise_covariance(md.positions, rate)
        except ValueError:          # too few complete samples: the plain median ratio, as fit_athlete does
            noise = None
        segments = segment_scales_from_keypoints(model, md.positions, names, skeleton, noise_cov=noise)
    elif skeleton is not None:
        from takeoff.keypoints import skeleton_names

        names = list(skeleton_names(skeleton))
    locked = []
    base = model
    if locks == "pipeline":
        lock = set(BOOT_LOCKED)
        if names is not None and not any(h in n for n in names for h in HAND_KEYPOINTS):
            lock |= set(HAND_COORDINATES)
        doc = copy.deepcopy(model.document)
        for c in doc["coordinates"]:
            if c["name"] in lock and not c.get("locked"):
                c["locked"] = True
                locked.append(c["name"])
        base = model_from_dict(doc, model.path)
    try:
        scaled = scale_model(base, height_m=height_m, mass_kg=mass_kg, segment_scales=segments)
    except InputError as exc:
        raise InputError(exc.message.replace("scale_model: ", ""), exc.path) from None
    height_factor = height_m / model_height(model)
    info = {"model": model.name, "model_mass_kg": float(model.mass), "model_height_m": float(model_height(model)),
            "height_m": float(height_m), "mass_kg": float(mass_kg), "height_factor": float(height_factor),
            "trc": None if trc is None else str(trc), "skeleton": skeleton,
            "noise_corrected": noise is not None,
            "measured_segments": {b: float(np.mean(v)) for b, v in segments.items()},
            "locked": locked, "locks": locks, "scaled_mass_kg": float(scaled.mass)}
    return scaled, info


def _scale(args) -> int:
    from takeoff.fileio import check_outputs
    from takeoff.model import save_model
    from takeoff.model.resolve import load_model_arg, model_input_paths

    check_outputs({"--out": args.out}, inputs=[*model_input_paths(args.file), args.trc])
    if args.out.suffix.lower() != ".json":
        from takeoff.errors import InputError

        raise InputError(f"--out must be a takeoff model file ending in .json, found "
                         f"{args.out.suffix or 'no suffix'!r}", args.out)
    model = load_model_arg(args.file, osim=False)
    scaled, info = scale_to_athlete(model, args.height_m, args.mass_kg, trc=args.trc, skeleton=args.skeleton,
                                    locks=args.locks)
    if args.equipment_kg:
        from takeoff.model.scaling import with_equipment

        scaled = with_equipment(scaled, args.equipment_kg)
        info.update(equipment_kg=float(args.equipment_kg), scaled_mass_kg=float(scaled.mass))
    save_model(scaled, args.out)
    info["out"] = str(args.out)
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    print(f"wrote {args.out}: {info['model']} ({info['model_height_m']:.3f} m, {info['model_mass_kg']:.1f} kg) "
          f"scaled to {info['height_m']:.3f} m, {info['mass_kg']:.1f} kg (height factor "
          f"{info['height_factor']:.3f}; mass {info['scaled_mass_kg']:.1f} kg)")
    seg = info["measured_segments"]
    if args.trc is not None:
        print(f"  segments from {args.trc} ({info['skeleton']} keypoints"
              f"{', noise-corrected' if info['noise_corrected'] else ''}): "
              + (", ".join(f"{b} {f:.3f}" for b, f in seg.items()) if seg else "none measurable")
              + "; the other bodies take the height factor")
    else:
        print("  every segment by the height factor (give --trc for segment lengths from the keypoints, as "
              "takeoff process does)")
    if info["locked"]:
        print(f"  locked as takeoff process does: {', '.join(info['locked'])}")
    print(f"  use it with: takeoff ik --model {args.out} ..., takeoff id --model {args.out} ..., "
          f"takeoff so --model {args.out} ...")
    return 0
