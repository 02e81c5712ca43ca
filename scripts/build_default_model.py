"""Regenerate the default model shipped in takeoff/model/data/default_model.json (needs opensim).

    python scripts/build_default_model.py [--osim ../shared/models/Model_Pose2Sim_muscles_flex.osim]
                                          [--out takeoff/model/data/default_model.json] [--no-muscles]
                                          [--cache-dir DIR]

Source: Pose2Sim's full-body model (Rajagopal/Lai legs, Beaucage-Gauvreau lumbar spine, arms, head), keeping
the muscles that span a leg coordinate (the 40 Rajagopal/Lai muscles per leg) and the trunk muscles that act
on the lumbar joints (takeoff.model.osim_muscles.default_muscle_selection). The import report (fit errors of
the knee couplings, comparison with OpenSim at 200 random poses) is stored in the file.

The leg muscles' optimal fibre and tendon slack lengths are then scaled per muscle to the source model's own
geometry (takeoff.model.muscle_calibration: Pose2Sim's model kept Rajagopal's values on a longer shank), against
``--length-reference`` (default: OpenCap's LaiUhlrich2022 model scaled by OpenSim, ../shared/data/dropjump_subject4
/optimized_scale_and_markers.osim); ``--calibrate-only`` applies that step to the model file at ``--out`` alone.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


LENGTH_REFERENCE = ROOT.parent / "shared" / "data" / "dropjump_subject4" / "optimized_scale_and_markers.osim"


def calibrated(doc: dict, osim: str, reference: str) -> dict:
    """The model document with its muscles' length parameters scaled to ``osim``'s geometry against
    ``reference`` (takeoff.model.muscle_calibration), the factors in its import report and provenance."""
    from takeoff.model.muscle_calibration import calibrated_document

    doc, summary = calibrated_document(doc, osim, reference)
    doc["provenance"]["muscle_lengths"] += " (the reference: OpenCap's LaiUhlrich2022, scaled by OpenSim)"
    print(summary)
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--osim", default=str(ROOT.parent / "shared" / "models" / "Model_Pose2Sim_muscles_flex.osim"))
    ap.add_argument("--out", default=str(ROOT / "takeoff" / "model" / "data" / "default_model.json"))
    ap.add_argument("--no-muscles", action="store_true", help="skeleton only (muscles: null)")
    ap.add_argument("--check-poses", type=int, default=200)
    ap.add_argument("--cache-dir", default=None,
                    help="keep the sampled muscle paths (and their jump walks) here and reuse them")
    ap.add_argument("--length-reference", default=str(LENGTH_REFERENCE),
                    help="the model whose normalised fibre lengths the leg muscles' length parameters are scaled to")
    ap.add_argument("--calibrate-only", action="store_true",
                    help="only scale the length parameters of the model file at --out (no re-import)")
    args = ap.parse_args(argv)
    import opensim  # noqa: F401  (before pinocchio and casadi: it cannot be loaded after them)

    from takeoff.model import import_osim, save_model

    if args.calibrate_only:
        import json

        doc = json.loads(Path(args.out).read_text())
        save_model(calibrated(doc, args.osim, args.length_reference), args.out)
        print(f"wrote {args.out}")
        return 0

    muscles = None
    if not args.no_muscles:
        from takeoff.model.osim_muscles import default_muscle_selection

        muscles = default_muscle_selection(args.osim)
        print(f"{len(muscles)} muscles selected")
    model = import_osim(args.osim, muscles=muscles, check_poses=args.check_poses,
                         muscle_cache_dir=args.cache_dir)
    doc = dict(model.document)
    # the build machine's paths are not the user's: keep the source .osim's name only
    if doc.get("muscles") and doc["muscles"].get("source"):
        doc["muscles"] = {**doc["muscles"], "source": Path(doc["muscles"]["source"]).name}
    check = doc.get("import_report", {}).get("opensim_check")
    if isinstance(check, dict) and check.get("osim"):
        check["osim"] = Path(check["osim"]).name
    doc["name"] = "takeoff-default (Pose2Sim full body, Rajagopal/Lai legs)"
    doc["provenance"] = {
        "source": "Model_Pose2Sim_muscles_flex.osim (Pose2Sim, BSD-3-Clause)",
        "generator": "scripts/build_default_model.py -> takeoff.model.import_osim",
        "muscles": "none" if muscles is None else f"{len(muscles)} (leg + lumbar)",
        "importer_version": model.document["provenance"].get("importer_version"),
    }
    if muscles is not None:
        doc = calibrated(doc, args.osim, args.length_reference)
    save_model(doc, args.out)
    chk = doc["import_report"].get("opensim_check", {})
    print(f"wrote {args.out}: {len(model.coordinate_names)} coordinates, mass {model.mass:.3f} kg, "
          f"CoM max error {chk.get('com_max_error_m', float('nan')) * 1000:.3f} mm, "
          f"max point error {chk.get('max_point_error_m', float('nan')) * 1000:.3f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
