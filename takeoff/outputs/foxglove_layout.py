"""A ready-made Foxglove Studio / Lichtblick layout for the jumps' MCAP logs (``takeoff_layout.json``).

Import it once ("Layouts" > "Import from file") and open any jump's ``.mcap``: a 3D panel on the table frame with
the stick figure and the force arrows, one image panel per camera with its 2D keypoints, plots of the GRF, the
knee and hip angles, the joint moments, a few leg muscles' activations and the air forces, and the per-frame fit
quality. The file is the viewers' layout data (``LayoutData``: ``configById``, ``layout``, ``globalVariables``,
``userNodes``, ``playbackConfig``), with panel ids ``<type>!<name>``; the keys each panel reads are those of
Lichtblick's panels (3D: ``followTf``, ``topics``; Image: ``imageMode``; Plot: ``paths``, ``xAxisVal``; Raw
Messages: ``topicPath``). Plot paths name the MCAP's ``/plot/<group>.<field>`` (see ``mcap_log``).
"""
from __future__ import annotations

import json
from pathlib import Path

#: (panel name, title, [(group, field, label)]): the plots, top to bottom
PLOTS = (
    ("grf", "GRF normal to the table (BW)",
     [("grf", "total_normal_BW", "both skis"), ("grf", "right_normal_BW", "right"),
      ("grf", "left_normal_BW", "left")]),
    ("angles", "Knee and hip angles (deg)",
     [("joint_angles", "knee_angle_r_deg", "knee R"), ("joint_angles", "knee_angle_l_deg", "knee L"),
      ("joint_angles", "hip_flexion_r_deg", "hip flexion R"), ("joint_angles", "hip_flexion_l_deg", "hip flexion L")]),
    ("moments", "Joint moments, right (N·m)",
     [("joint_moments", "hip_flexion_r_moment_Nm", "hip flexion"), ("joint_moments", "knee_angle_r_moment_Nm", "knee"),
      ("joint_moments", "ankle_angle_r_moment_Nm", "ankle")]),
    ("activations", "Muscle activations, right (0-1)",
     [("activations", m, m) for m in ("vaslat_r", "recfem_r", "glmax1_r", "bflh_r", "gasmed_r", "soleus_r")]),
    ("aero", "Air forces (N)",
     [("aerodynamics", "total_drag_N", "drag"), ("aerodynamics", "total_lift_N", "lift")]),
)


def _title(text: str) -> dict:
    # Lichtblick reads lichtblickPanelTitle, Foxglove Studio foxglovePanelTitle; each keeps the other's key
    return {"lichtblickPanelTitle": text, "foxglovePanelTitle": text}


def _split(ids: list, direction: str):
    """A mosaic tree giving each of ``ids`` an equal share along ``direction`` ("row" or "column")."""
    if len(ids) == 1:
        return ids[0]
    return {"direction": direction, "first": ids[0], "second": _split(ids[1:], direction),
            "splitPercentage": round(100.0 / len(ids), 2)}


def layout(cameras: list[str] | tuple[str, ...]) -> dict:
    """The layout data for a session filmed by ``cameras`` (their names, as in the MCAP's /camera/<name>/...)."""
    if not cameras:
        raise ValueError("a layout needs at least one camera name")
    config: dict = {"3D!scene": {**_title("Table frame: athlete, GRF and air forces"), "followTf": "table",
                                 "followMode": "follow-pose",
                                 "topics": {"/scene": {"visible": True}}}}
    images = []
    for cam in cameras:
        pid = f"Image!{''.join(c if c.isalnum() else '_' for c in cam)}"
        images.append(pid)
        config[pid] = {**_title(f"{cam}: video and 2D keypoints"),
                       "imageMode": {"imageTopic": f"/camera/{cam}/image",
                                     "calibrationTopic": f"/camera/{cam}/calibration",
                                     "annotations": {f"/camera/{cam}/keypoints": {"visible": True}}}}
    plots = []
    for name, title, paths in PLOTS:
        pid = f"Plot!{name}"
        plots.append(pid)
        config[pid] = {**_title(title), "xAxisVal": "timestamp", "showLegend": True, "legendDisplay": "floating",
                       "isSynced": True,
                       "paths": [{"value": f"/plot/{group}.{field}", "enabled": True, "timestampMethod": "receiveTime",
                                  "label": label} for group, field, label in paths]}
    config["RawMessages!quality"] = {**_title("Fit quality per frame"), "topicPath": "/plot/quality",
                                     "diffEnabled": False, "diffMethod": "custom", "diffTopicPath": "",
                                     "showFullMessageForDiff": False}
    left = {"direction": "column", "first": "3D!scene", "second": _split(images, "row"), "splitPercentage": 55}
    right = {"direction": "column", "first": _split(plots, "column"), "second": "RawMessages!quality",
             "splitPercentage": 85}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 0.2},
            "layout": {"direction": "row", "first": left, "second": right, "splitPercentage": 55}}


def write_layout(path: str | Path, cameras: list[str] | tuple[str, ...]) -> Path:
    """Write ``layout(cameras)`` to ``path`` (JSON, atomically); returns the path."""
    from takeoff.fileio import atomic_write_text

    path = Path(path)
    atomic_write_text(path, json.dumps(layout(cameras), indent=1, ensure_ascii=False) + "\n")
    return path
