"""Outputs: the MCAP log read back with the mcap reader, the PDF rasterised page by page, the CSV tables."""
from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from example_result import example_result

from takeoff.errors import InputError
from takeoff.outputs import load_result, save_result
from takeoff.outputs.mcap_log import write_mcap
from takeoff.outputs.report_csv import jump_summary, write_jump_csv, write_summary_csv
from takeoff.outputs.report_pdf import write_athlete_report


def _write_video(path, n=40, size=(320, 180)):
    import cv2
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 120, size)
    for i in range(n):
        frame = np.full((size[1], size[0], 3), i * 5 % 255, np.uint8)
        w.write(frame)
    w.release()


def test_result_roundtrip(tmp_path):
    r = example_result()
    back = load_result(save_result(r, tmp_path / "r.npz"))
    assert back.athlete == r.athlete and back.jump == r.jump and back.release_index == r.release_index
    np.testing.assert_array_equal(back.points_3d, r.points_3d)
    np.testing.assert_array_equal(back.grf["left"].force, r.grf["left"].force)
    assert back.activations.names == r.activations.names
    assert back.torque_contributions["knee_angle_r"].names == ("vaslat_r", "recfem_r")
    with pytest.raises(InputError, match="bad.npz"):
        (tmp_path / "bad.npz").write_bytes(b"not a zip")
        load_result(tmp_path / "bad.npz")


class JsonDecoderFactory:
    """Decodes the JSON time-series channels (mcap ships no JSON decoder)."""

    def decoder_for(self, message_encoding, schema):
        if message_encoding == "json":
            return lambda data: json.loads(data)
        return None


EXPECTED_SCHEMAS = {
    "/scene": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms",
    "/camera/cam1/keypoints": "foxglove.ImageAnnotations", "/camera/cam1/calibration": "foxglove.CameraCalibration",
    "/camera/cam1/image": "foxglove.CompressedImage",
}


def test_mcap_reads_back(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    video = tmp_path / "cam.mp4"
    _write_video(video)
    r = example_result(video=str(video))
    r = replace(r, quality={**r.quality, "warnings": ["sync: a", "kinematics: b"],
                            "sync_offsets_frames": {"cam1": 0.0, "cam2": -0.38}})
    out = write_mcap(r, tmp_path / "jump.mcap", images=True, image_scale=0.5)
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        for topic, schema in EXPECTED_SCHEMAS.items():
            assert channels[topic].name == schema, topic
        assert channels["/plot/grf"].encoding == "jsonschema"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["takeoff"]["athlete_id"] == "A01" and meta["takeoff"]["jump"] == "J1"
        assert meta["takeoff"]["warnings"] == "sync: a\nkinematics: b"      # the cover's warnings, for Foxglove
        assert json.loads(meta["takeoff"]["sync_offsets_frames"]) == {"cam1": 0.0, "cam2": -0.38}
        counts: dict[str, int] = {}
        last: dict[str, int] = {}
        fh.seek(0)
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.log_time >= last.get(channel.topic, -1), channel.topic
            last[channel.topic] = message.log_time
            if channel.topic == "/plot/grf":
                assert "right_normal_BW" in decoded
            if channel.topic == "/scene":
                assert {e.id for e in decoded.entities} == {"athlete", "forces", "table"}
            if channel.topic == "/camera/cam1/keypoints":   # the points, and the stick figure between them
                dots, sticks = decoded.points
                assert sticks.type == sticks.LINE_LIST and len(sticks.points) % 2 == 0
                assert len(sticks.points) >= 2 and len(dots.points) >= 2
                assert {(q.x, q.y) for q in sticks.points} <= {(q.x, q.y) for q in dots.points}
    for topic in ("/scene", "/tf", "/camera/cam1/keypoints", "/camera/cam2/calibration", "/plot/grf",
                  "/plot/activations", "/camera/cam1/image"):
        assert counts[topic] == r.n_frames, topic
    assert last["/scene"] == pytest.approx(r.time[-1] * 1e9, abs=1)   # log time = synchronised video time
    assert len(summary.schemas) == len({s.name for s in summary.schemas.values()})   # one record per schema


def _foxglove_field_type(schema: dict, name: str) -> str:
    """What Foxglove's and Lichtblick's ``parseJsonSchema`` (mcap-support) makes of one property: it switches on
    the property's "type" as one value (boolean, string, number, integer, object, array) and throws "Unsupported
    type" on anything else, a list such as ["number", "null"] included, which loses the whole topic."""
    kind = schema["properties"][name].get("type")
    if kind not in ("boolean", "string", "number", "integer", "object", "array"):
        raise AssertionError(f"Foxglove/Lichtblick: Unsupported type {json.dumps(kind)} for {name}")
    return kind


def test_plot_topics_parse_in_foxglove_and_lichtblick(tmp_path):
    """Every /plot schema is one Foxglove and Lichtblick can parse (a single "type" per field: the earlier
    ["number", "null"] made them throw and drop every plot topic), and every message fits it: numbers only, a
    value that is not finite (a GRF after release, a failed frame) left out of its frame's message, no null."""
    from mcap.reader import make_reader

    r = example_result()
    normal = r.grf["right"].force.copy()
    normal[3:5] = np.nan
    r = replace(r, grf={**r.grf, "right": replace(r.grf["right"], force=normal)})
    out = write_mcap(r, tmp_path / "jump.mcap", images=False)
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {c.topic: json.loads(summary.schemas[c.schema_id].data) for c in summary.channels.values()
                   if c.topic.startswith("/plot/")}
        assert len(schemas) >= 8
        for topic, schema in schemas.items():
            assert schema["type"] == "object", topic
            assert {_foxglove_field_type(schema, f) for f in schema["properties"]} == {"number"}, topic
        seen = {}
        for _, channel, message in reader.iter_messages(topics=list(schemas)):
            row = json.loads(message.data, parse_constant=lambda c: pytest.fail(f"{c} in {channel.topic}"))
            props = schemas[channel.topic]["properties"]
            assert set(row) <= set(props), channel.topic
            assert all(type(v) in (int, float) for v in row.values()), (channel.topic, row)
            seen.setdefault(channel.topic, []).append(row)
    grf = seen["/plot/grf"]
    assert len(grf) == r.n_frames
    assert "right_normal_N" not in grf[3] and "right_normal_N" not in grf[4] and "left_normal_N" in grf[3]
    assert grf[2]["right_normal_N"] == pytest.approx(r.grf["right"].force[2, 1])
    assert all("time_to_release_s" in m for m in grf) and all("time_s" in m for m in seen["/plot/quality"])


def test_mcap_images_are_the_frames_the_keypoints_came_from(tmp_path):
    """A clip analysed from synchronised frame 3 on, with cam1's video shifted by +1.4 frames: the image
    logged with analysed frame i is video frame round(3 + i + 1.4), and it is logged at that frame's time,
    between the frame's other messages (the file is in log-time order)."""
    from dataclasses import replace

    import cv2
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    video = tmp_path / "cam.mp4"
    _write_video(video)   # frame k is a flat grey of k * 5
    r = example_result(n=30, video=str(video))
    r = replace(r, time=r.time + 3 / r.fps, cameras=[replace(r.cameras[0], frame_offset=1.4)] + r.cameras[1:])
    out = write_mcap(r, tmp_path / "jump.mcap", images=True, image_scale=0.5)
    grey, times = [], []
    with open(out, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            times.append(message.log_time)
            if channel.topic == "/camera/cam1/image":
                assert message.log_time == round(r.time[message.sequence] * 1e9)
                img = cv2.imdecode(np.frombuffer(decoded.data, np.uint8), cv2.IMREAD_GRAYSCALE)
                grey.append((message.sequence, float(img.mean())))
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert [k for k, _ in grey] == list(range(r.n_frames))
    cap = cv2.VideoCapture(str(video))   # the video's own frames, as decoded, to tell which one each image is
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(float(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).mean()))
    shown = [int(np.argmin(np.abs(np.array(frames) - g))) for _, g in grey]
    assert shown == [round(3 + i + 1.4) for i in range(r.n_frames)]


def test_mcap_notes_the_frames_a_shifted_video_does_not_show(tmp_path):
    """A 40-frame video and 40 analysed frames, with cam1 shifted by +2.3 frames by the synchronisation: the
    last 2 analysed frames are video frames 40 and 41, which it does not have. The log's ``takeoff_images``
    metadata and the notes say so; cam2 (no video) is not named."""
    from dataclasses import replace

    from mcap.reader import make_reader

    video = tmp_path / "cam.mp4"
    _write_video(video)
    r = example_result(n=40, video=str(video))
    r = replace(r, cameras=[replace(r.cameras[0], frame_offset=2.3), replace(r.cameras[1], video=None)])
    notes: list[str] = []
    out = write_mcap(r, tmp_path / "jump.mcap", images=True, notes=notes)
    assert notes == ["camera cam1: 38 of the 40 analysed frames have a video image in the log (its synchronisation "
                     "shift of +2.30 frames puts the others outside its video)"]
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        n_images = sum(1 for _, ch, _ in reader.iter_messages(topics=["/camera/cam1/image"]))
    assert n_images == 38
    assert meta["takeoff_images"] == {"cam1": notes[0]}
    # unshifted, every frame has its image: no note
    notes.clear()
    write_mcap(replace(r, cameras=[replace(r.cameras[0], frame_offset=0.0)] + r.cameras[1:]),
               tmp_path / "all.mcap", images=True, notes=notes)
    assert notes == []


def test_csv_tables_load_with_pandas(tmp_path):
    r = example_result()
    df = pd.read_csv(write_jump_csv(r, tmp_path / "j.csv"))
    assert len(df) == r.n_frames
    assert {"time_s", "knee_angle_r_deg", "grf_right_normal_BW", "aero_drag_N", "activation_vaslat_r",
            "knee_angle_r_moment_Nm_per_kg"} <= set(df.columns)
    np.testing.assert_allclose(df["knee_angle_r_deg"], np.degrees(r.coordinates["knee_angle_r"]), rtol=1e-5)
    rows = [jump_summary(r), jump_summary(example_result(jump="J2", seed=1))]
    s = pd.read_csv(write_summary_csv(rows, tmp_path / "s.csv"))
    assert list(s["jump"]) == ["J1", "J2"] and s["takeoff_speed_m_s"].iloc[0] == pytest.approx(23.0)


def test_pdf_pages_are_not_empty(tmp_path):
    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm (poppler-utils) not installed")
    from PIL import Image

    results = [example_result(jump="J1"), example_result(jump="J2", seed=1, n=44)]
    pdf = write_athlete_report(results, tmp_path / "A01.pdf",
                               failed=[{"jump": "J3", "stage": "triangulation", "error": "cam2 missing"}])
    subprocess.run(["pdftoppm", "-r", "40", "-png", str(pdf), str(tmp_path / "page")], check=True)
    pages = sorted(tmp_path.glob("page*.png"))
    assert len(pages) == 8
    for p in pages:
        img = np.asarray(Image.open(p).convert("L"), dtype=float)
        assert (img < 200).mean() > 0.005, f"{p.name} looks empty"


def _overflowing_texts(fig) -> list[str]:
    """Texts of a drawn figure that leave the page, and table cells whose text is wider or taller than the cell."""
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    texts = list(fig.texts) + ([fig._suptitle] if fig._suptitle is not None else [])
    bad = []
    for ax in fig.axes:
        texts += [ax.title, ax.xaxis.label, ax.yaxis.label]
        if ax.get_legend() is not None:
            texts += list(ax.get_legend().get_texts())
        for tbl in ax.tables:
            for cell in tbl.get_celld().values():
                t, c = cell.get_text().get_window_extent(renderer), cell.get_window_extent(renderer)
                if cell.get_text().get_text() and (t.x0 < c.x0 - 0.5 or t.x1 > c.x1 + 0.5 or t.y0 < c.y0 - 0.5
                                                   or t.y1 > c.y1 + 0.5):
                    bad.append(f"table cell {cell.get_text().get_text()!r}")
    for t in texts:
        e = t.get_window_extent(renderer)
        if t.get_text() and (e.x0 < page.x0 - 0.5 or e.x1 > page.x1 + 0.5 or e.y0 < page.y0 - 0.5
                             or e.y1 > page.y1 + 0.5):
            bad.append(f"text {t.get_text()[:60]!r}")
    return bad


def test_no_pdf_text_runs_off_its_page_or_cell(tmp_path, monkeypatch):
    """Every title, label, legend and note lies on its page, and every table cell holds its text (the aerodynamics
    page's title ran off both edges of the page)."""
    from matplotlib.backends.backend_pdf import PdfPages

    found = []
    save = PdfPages.savefig

    def checked_savefig(self, figure=None, **kw):
        figure.canvas.draw()
        found.extend(f"page {self.get_pagecount() + 1}: {b}" for b in _overflowing_texts(figure))
        return save(self, figure, **kw)

    monkeypatch.setattr(PdfPages, "savefig", checked_savefig)
    results = [example_result(jump="J1"), example_result(jump="J2", seed=1, n=44)]
    write_athlete_report(results, tmp_path / "A01.pdf",
                         failed=[{"jump": "J3", "stage": "triangulation", "error": "cam2 missing"}])
    assert found == []


def test_the_same_jumps_give_the_same_pdf_bytes(tmp_path):
    """No creation date in the report: a re-run's unchanged report is left alone (takeoff.fileio.atomic_path)."""
    results = [example_result(jump="J1")]
    a = write_athlete_report(results, tmp_path / "a.pdf").read_bytes()
    assert write_athlete_report(results, tmp_path / "b.pdf").read_bytes() == a


def test_the_torque_driven_coordinates_actuators_are_kept(tmp_path):
    """The arms' and neck's ideal torque actuators (not reserves) reach the result file, the CSV and the MCAP."""
    from dataclasses import replace

    from mcap.reader import make_reader

    from takeoff.outputs import load_result, save_result
    from takeoff.outputs.mcap_log import write_mcap
    from takeoff.outputs.report_csv import jump_timeseries
    from takeoff.results import NamedArray

    r = example_result(n=10)
    act = NamedArray(("arm_add_r", "elbow_flex_r"), np.column_stack([np.linspace(5, 9, 10), np.full(10, 2.0)]),
                     "N·m")
    r = replace(r, actuators=act)
    back = load_result(save_result(r, tmp_path / "j.result.npz"))
    np.testing.assert_allclose(back.actuators.values, act.values)
    assert back.actuators.names == act.names
    ts = jump_timeseries(back)
    np.testing.assert_allclose(ts["actuator_arm_add_r_Nm"], act.values[:, 0])
    with open(write_mcap(back, tmp_path / "j.mcap", images=False), "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert "/plot/actuators" in topics
    assert load_result(save_result(example_result(n=10), tmp_path / "none.result.npz")).actuators is None
