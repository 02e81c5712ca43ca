"""The Foxglove / Lichtblick layout written beside the MCAP logs: the viewers' layout-data shape, and every topic
and plot field it names present in a real run's MCAP."""
from __future__ import annotations

import json
import re

import pytest

from takeoff.outputs.foxglove_layout import layout, write_layout

PANEL_ID = re.compile(r"(3D|Image|Plot|RawMessages)![A-Za-z0-9_]+")


def _leaves(node) -> list[str]:
    """Panel ids of a mosaic tree; each branch holds only the keys Lichtblick's layout tree has."""
    if isinstance(node, str):
        return [node]
    assert set(node) <= {"first", "second", "direction", "splitPercentage"} and node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return _leaves(node["first"]) + _leaves(node["second"])


def test_the_layout_has_the_viewers_shape(tmp_path):
    data = json.loads(write_layout(tmp_path / "takeoff_layout.json", ["cam1", "cam 2", "cam3"]).read_text())
    assert set(data) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
    ids = _leaves(data["layout"])
    assert sorted(ids) == sorted(data["configById"]) and len(set(ids)) == len(ids)
    assert all(PANEL_ID.fullmatch(i) for i in ids), ids
    three_d = data["configById"]["3D!scene"]
    assert three_d["followTf"] == "table" and three_d["topics"] == {"/scene": {"visible": True}}
    images = {k: v for k, v in data["configById"].items() if k.startswith("Image!")}
    assert [v["imageMode"]["imageTopic"] for v in images.values()] == [
        "/camera/cam1/image", "/camera/cam 2/image", "/camera/cam3/image"]
    assert images["Image!cam_2"]["imageMode"]["annotations"] == {"/camera/cam 2/keypoints": {"visible": True}}
    for pid, cfg in data["configById"].items():
        assert cfg["lichtblickPanelTitle"] == cfg["foxglovePanelTitle"], pid
        if pid.startswith("Plot!"):
            assert cfg["xAxisVal"] in ("timestamp", "index", "custom", "currentCustom")
            assert all(set(p) >= {"value", "enabled", "timestampMethod"} for p in cfg["paths"]), pid
    with pytest.raises(ValueError, match="at least one camera"):
        layout([])


def test_a_run_writes_a_layout_whose_topics_and_fields_are_in_its_mcap(tmp_path):
    """A real run (the synthetic take-off, 2 cameras): takeoff_layout.json beside the results, and every image,
    annotation, calibration and plot path it names is a topic (and field) of the jump's MCAP."""
    from mcap.reader import make_reader

    from takeoff.pipeline.run import run_session
    from takeoff.synthetic.render import RenderSetup
    from takeoff.synthetic.session import DEMO_ATHLETES, write_synthetic_session

    folder = tmp_path / "session"
    write_synthetic_session(folder, athletes=DEMO_ATHLETES[:1], jumps_per_athlete=1,
                            setup=RenderSetup(n_cameras=2), truth=False, videos=True)
    out = tmp_path / "out"
    run = run_session(folder, out, images=True, quiet=True)
    assert run["failed"] == 0
    data = json.loads((out / "takeoff_layout.json").read_text())
    mcap = next((out / "jumps").glob("*.mcap"))
    with open(mcap, "rb") as fh:
        summary = make_reader(fh).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    fields = {t: set(json.loads(summary.schemas[c.schema_id].data)["properties"]) for t, c in topics.items()
              if t.startswith("/plot/")}
    named = []
    for pid, cfg in data["configById"].items():
        if pid.startswith("3D!"):
            named += list(cfg["topics"])
        elif pid.startswith("Image!"):
            m = cfg["imageMode"]
            named += [m["imageTopic"], m["calibrationTopic"], *m["annotations"]]
        elif pid.startswith("RawMessages!"):
            named.append(cfg["topicPath"])
        elif pid.startswith("Plot!"):
            for path in cfg["paths"]:
                topic, field = path["value"].rsplit(".", 1)
                assert field in fields[topic], path["value"]
                named.append(topic)
    missing = sorted(set(named) - set(topics))
    assert not missing, missing
