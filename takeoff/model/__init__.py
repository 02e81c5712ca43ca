"""The musculoskeletal model: file format, Pinocchio skeleton, OpenSim import, scaling.

``load_model(path=None)`` reads a takeoff model file (None -> the shipped default model); ``import_osim``
converts an OpenSim model (needs ``opensim``, imported lazily); ``export_osim`` writes one (no ``opensim``
needed). See docs/model_format.md.
"""
from takeoff.model.evaluate import (PointSet, body_poses, com, com_jacobian, marker_jacobians, point_set,
                                    resolve_point, site_positions)
from takeoff.model.model import DEFAULT_MODEL_PATH, Model, load_model, model_from_dict, save_model


def import_osim(osim_path, muscles="all", **kwargs) -> Model:
    """Import an OpenSim .osim model (see takeoff.model.osim_import.import_osim)."""
    from takeoff.model.osim_import import import_osim as _imp

    return _imp(osim_path, muscles=muscles, **kwargs)


def export_osim(model, path, gravity=None, **kwargs):
    """Write ``model`` as an OpenSim .osim file (see takeoff.model.osim_export.export_osim; no opensim needed)."""
    from takeoff.model.osim_export import export_osim as _exp

    return _exp(model, path, gravity=gravity, **kwargs)


def scale_model(model, height_m=None, mass_kg=None, segment_scales=None, **kwargs) -> Model:
    """Scale ``model`` to an athlete (see takeoff.model.scaling.scale_model)."""
    from takeoff.model.scaling import scale_model as _scale

    return _scale(model, height_m=height_m, mass_kg=mass_kg, segment_scales=segment_scales, **kwargs)


def segment_scales_from_keypoints(model, points_3d, keypoint_names, skeleton):
    """Per-body scale factors from measured 3D keypoints (see takeoff.model.scaling)."""
    from takeoff.model.scaling import segment_scales_from_keypoints as _seg

    return _seg(model, points_3d, keypoint_names, skeleton)


__all__ = ["Model", "PointSet", "DEFAULT_MODEL_PATH", "load_model", "save_model", "model_from_dict",
           "import_osim", "export_osim", "scale_model", "segment_scales_from_keypoints", "site_positions",
           "marker_jacobians", "point_set", "resolve_point", "com", "com_jacobian", "body_poses"]
