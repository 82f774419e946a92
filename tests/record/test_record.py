"""Recording: one Recorder, a Rerun and an MCAP sink; both files read back; a killed
trial's MCAP is salvaged up to its last finished step."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, synthetic_run
from hydra import compose, initialize_config_dir

from backends.synthetic.workcell import SyntheticWorkcell
from flatten.config import CONF_DIR
from flatten.perception.segmentation import SegmentParams
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.record import JsonDecoderFactory, RecordConfig, Recorder, decode_jpeg, read_mcap
from flatten.record.rrd import rrd_column, rrd_rows
from flatten.trial import ProtocolParams

FOXGLOVE = {
    "/camera/image": "foxglove.CompressedImage", "/camera/calibration": "foxglove.CameraCalibration",
    "/camera/mask": "foxglove.CompressedImage", "/overlay/image": "foxglove.CompressedImage",
    "/tf": "foxglove.FrameTransforms", "/tool/pose": "foxglove.PoseInFrame", "/scene": "foxglove.SceneUpdate",
}
# Small, fast sapien trials for the end-to-end checks.
FAST = ["protocol=quick", "operator=gentle", "backend.solver.resolution=20", "backend.scene.width=360",
        "backend.scene.height=360"]


def synthetic_trial(out: Path, steps: int = 3, config: RecordConfig | None = None, **cell_kwargs):
    cell = SyntheticWorkcell(**cell_kwargs)
    policy = make_policy("proposed", segment=SegmentParams())
    meta = {"backend": "synthetic", "method": "proposed", "operator": "test", "trial": 0, "seed": 1}
    with Recorder(out, config or RecordConfig(), workcell=cell, meta=meta, resolved_config={"trial": 0, "x": [1, 2]},
                  drag_distance_m=0.08) as rec:
        result = run_trial(cell, policy, ProtocolParams(max_steps=steps, flat_threshold=0.999), SegmentParams(),
                           np.random.default_rng(1), rec)
        rec.close(result.as_dict())
    return result, rec


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    result, rec = synthetic_trial(out)
    return out, result, rec


def test_mcap_reads_back_with_the_standard_reader_and_foxglove_schemas(synthetic):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out, result, _ = synthetic
    n_steps = result.steps
    assert n_steps == 3
    with open(out / "trial.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        for topic, name in FOXGLOVE.items():
            assert schemas[topic] == name, topic
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert encodings["/trial/action"] == "json" and encodings["/camera/image"] == "protobuf"
        by_topic: dict[str, list] = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(msg)
        attachments = {a.name: a for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert len(by_topic["/camera/image"]) == n_steps + 2  # flat, wrinkled, one per step
    assert len(by_topic["/overlay/image"]) == n_steps
    assert "config.yaml" in attachments and b"trial: 0" in attachments["config.yaml"].data
    assert metadata["trial"]["method"] == "proposed"
    frames = by_topic["/trial/frame"]
    assert [f["stage"] for f in frames] == ["flat", "wrinkled"] + ["after_drag"] * n_steps
    image = by_topic["/camera/image"][1]
    assert image.format == "jpeg" and image.frame_id == "camera"
    assert decode_jpeg(image.data).shape == (240, 240, 3)
    cal = by_topic["/camera/calibration"][0]
    assert (cal.width, cal.height) == (240, 240) and cal.K[0] == pytest.approx(1.1 * 240)
    pose = by_topic["/tool/pose"][0].pose.position
    assert (pose.x, pose.y, pose.z) == pytest.approx((0.5, 0.0, 0.55))
    tf = by_topic["/tf"][0].transforms
    assert [(t.parent_frame_id, t.child_frame_id) for t in tf] == [("base", "tool"), ("tool", "camera")]
    cloth = [e for u in by_topic["/scene"] for e in u.entities if e.id == "cloth"]
    assert cloth and len(cloth[0].triangles[0].points) == 36 and len(cloth[0].triangles[0].indices) == 3 * 50


def test_salvage_reader_matches_the_result_and_the_actions(synthetic):
    out, result, _ = synthetic
    log = read_mcap(out / "trial.mcap")
    assert log.complete and log.dropped == 0 and log.problem is None
    assert log.last_step == result.steps
    actions = log.topic("/trial/action")
    assert [a["step"] for a in actions] == [1, 2, 3]
    for a, rec in zip(actions, result.actions):
        assert a["pixel"] == list(rec.pixel) and a["start_base"] == rec.start_base
        assert a["relative_coverage"] == pytest.approx(rec.relative_coverage)
    assert log.result["relative_coverage"] == pytest.approx(result.relative_coverage)
    assert log.config == {"trial": 0, "x": [1, 2]}
    wm = log.topic("/perception/wrinkle_map")
    assert len(wm) == 3 and np.asarray(wm[0]["magnitude"]).shape == (wm[0]["rows"], wm[0]["cols"])


def test_rrd_reads_back_with_rerun_and_has_the_blueprint_entities(synthetic):
    out, result, _ = synthetic
    rows = rrd_rows(out / "trial.rrd")
    for entity in ("/world/camera/image", "/world/camera", "/world/tool", "/world/cloth", "/overlay", "/flat",
                   "/metrics/relative_coverage", "/world/camera/image/decision/point",
                   "/world/camera/image/decision/blocks", "/world/drag", "/log"):
        assert entity in rows, entity
    assert {"step", "time"} <= rows["/world/camera/image"]["timelines"]
    assert {"Pinhole:image_from_camera", "EncodedImage:blob"} <= rows["/world/camera/image"]["columns"]
    assert "Mesh3D:vertex_positions" in rows["/world/cloth"]["columns"]
    curve = rrd_column(out / "trial.rrd", "/metrics/relative_coverage", "Scalars:scalars")
    assert [t for t, _ in curve] == list(range(result.steps + 1))
    assert [v[0] for _, v in curve] == pytest.approx(result.relative_coverage)
    from rerun.chunk import RrdReader

    reader = RrdReader(str(out / "trial.rrd"))
    assert reader.recordings() and reader.blueprints()  # the default blueprint travels in the file


def test_recording_can_be_turned_off(tmp_path):
    _, rec = synthetic_trial(tmp_path / "off", steps=1, config=RecordConfig(rerun=False, mcap=False))
    assert not rec.enabled and not (tmp_path / "off").exists()
    _, rec = synthetic_trial(tmp_path / "mcap_only", steps=1, config=RecordConfig(rerun=False))
    assert sorted(p.name for p in (tmp_path / "mcap_only").iterdir()) == ["trial.mcap"]


def test_depth_is_recorded_when_asked(tmp_path):
    synthetic_trial(tmp_path, steps=1, config=RecordConfig(depth=True))
    log = read_mcap(tmp_path / "trial.mcap")
    depth = log.topic("/camera/depth")
    assert len(depth) == 3 and depth[0].encoding == "16UC1" and (depth[0].width, depth[0].height) == (240, 240)
    mm = np.frombuffer(depth[0].data, np.uint16)
    assert mm.min() == mm.max() == 550  # the synthetic camera sees the table 0.55 m below
    assert "DepthImage:buffer" in rrd_rows(tmp_path / "trial.rrd")["/world/camera/image/depth"]["columns"]


def test_record_config_errors_name_the_key():
    from flatten.errors import UsageError

    for values, message in (({"rerun": "yes"}, "record.rerun must be true or false"),
                            ({"jpeg_quality": 0}, "record.jpeg_quality"), ({"colour": 1}, "unknown key record.colour")):
        with pytest.raises(UsageError, match=message):
            RecordConfig.from_config(values)
    assert RecordConfig(rerun_connect="127.0.0.1:9877").rerun_url == "rerun+http://127.0.0.1:9877/proxy"
    assert RecordConfig(rerun_connect=True).rerun_url == "rerun+http://127.0.0.1:9876/proxy"


def test_every_truncation_reads_up_to_a_finished_step(synthetic, tmp_path):
    data = (synthetic[0] / "trial.mcap").read_bytes()
    cut_path = tmp_path / "cut.mcap"
    previous = -1
    for cut in np.linspace(8, len(data) - 1, 60).astype(int):
        cut_path.write_bytes(data[:cut])
        log = read_mcap(cut_path)
        assert not log.complete
        step = -1 if log.last_step is None else log.last_step
        assert step >= previous  # more bytes never lose a step
        previous = step
        if log.last_step is not None:
            topics = log.topics()
            assert topics.get("/trial/action", 0) == log.last_step
            assert topics["/camera/image"] == log.last_step + 2
            assert topics["/trial/frame"] == topics["/tool/pose"] == topics["/camera/image"]
    assert previous == 3


KILLED_CHILD = textwrap.dedent("""
    import sys, time, numpy as np
    from flatten.policies.base import PolicyBase
    from flatten.policies.registry import make_policy
    from flatten.procedure import run_trial
    from flatten.trial import ProtocolParams
    from flatten.record import RecordConfig, Recorder
    from backends.synthetic.workcell import SyntheticWorkcell
    from flatten.perception.segmentation import SegmentParams

    class Stalls(PolicyBase):  # decides normally, then hangs in the middle of step 3
        name = "stalls"
        def __init__(self):
            self.inner, self.n = make_policy("proposed", segment=SegmentParams()), 0
        def act(self, obs, rng):
            self.n += 1
            if self.n == 3:
                print("stalled", flush=True)
                time.sleep(600)
            return self.inner.act(obs, rng)

    cell = SyntheticWorkcell()
    rec = Recorder(sys.argv[1], RecordConfig(), workcell=cell, meta={"trial": 0})
    run_trial(cell, Stalls(), ProtocolParams(max_steps=5, flat_threshold=0.999), SegmentParams(),
              np.random.default_rng(0), rec)
""")


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_sigkill_mid_step_loses_only_the_step_in_flight(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(KILLED_CHILD)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "stalled"
        time.sleep(0.3)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    log = read_mcap(tmp_path / "trial.mcap")
    assert not log.complete and log.last_step == 2
    assert log.topics()["/trial/action"] == 2 and log.topics()["/camera/image"] == 4
    assert log.config is None and log.trial == {"trial": "0"}
    done = subprocess.run([sys.executable, "-m", "flatten.record", str(tmp_path / "trial.mcap")], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    summary = json.loads(done.stdout)
    assert done.returncode == 0 and (summary["complete"], summary["last_step"]) == (False, 2)
    rows = rrd_rows(tmp_path / "trial.rrd")  # Rerun's reader takes an .rrd without footer
    assert "/world/camera/image" in rows


def compose_config(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.fixture(scope="module")
def sapien_trial(tmp_path_factory):
    from flatten.job import run_job

    out = tmp_path_factory.mktemp("sapien")
    t0 = time.perf_counter()
    record = run_job(compose_config(*FAST, "protocol.max_steps=2"), out)
    return out, record, time.perf_counter() - t0


def test_a_sapien_trial_records_workcell_mesh_arm_and_images(sapien_trial):
    out, record, wall = sapien_trial
    assert record["recording"] == ["trial.mcap", "trial.rrd"]
    log = read_mcap(out / "trial.mcap")
    seconds = sum(float(v) for k, v in log.metadata["recording"].items() if k.endswith("_s"))
    assert log.complete and log.last_step == record["steps"]
    assert len(log.topic("/trial/action")) == record["steps"]
    assert log.config["backend"]["name"] == "sapien"
    joints = log.topic("/arm/joints")
    assert joints and len(joints[0].joints) == 7
    cloth = [e for u in log.topic("/scene") for e in u.entities if e.id == "cloth"]
    assert len(cloth[0].triangles[0].points) == 20 * 20
    assert decode_jpeg(log.topic("/camera/image")[1].data).shape == (360, 360, 3)
    rows = rrd_rows(out / "trial.rrd")
    assert {"/world/arm", "/world/cloth", "/world/tool", "/world/camera/image"} <= set(rows)
    steps = 2 + record["steps"]
    sizes = {p.name: p.stat().st_size for p in out.iterdir() if p.suffix in (".mcap", ".rrd")}
    print(f"sapien 360x360 trial, {record['steps']} steps, {wall:.1f} s: recording {seconds:.2f} s "
          f"({1e3 * seconds / steps:.0f} ms per capture); "
          + ", ".join(f"{k} {v / 1024:.0f} KiB ({v / 1024 / steps:.0f} KiB per capture)" for k, v in sizes.items()))


def test_the_run_cli_refuses_bad_record_values_in_one_line(tmp_path):
    for arg, message in (("record.jpeg_quality=500", "record.jpeg_quality must be an integer in [1, 100]"),
                         ("record.rerun=maybe", "record.rerun must be true or false"),
                         ("resume=2", "resume must be true or false"),
                         ("verbose=maybe", "verbose must be true or false")):
        done = subprocess.run([sys.executable, "-m", "flatten.run", arg, f"hydra.run.dir={tmp_path}/x"],
                              cwd=REPO, capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and message in done.stderr, (arg, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
    cfg = compose_config()
    assert cfg.record.rerun is True and cfg.record.mcap is True and cfg.resume is True


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_sapien_run_killed_mid_trial_leaves_a_salvageable_mcap(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "flatten.run", *FAST, "protocol.max_steps=3", f"hydra.run.dir={out}"],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "trial.mcap").exists() and (read_mcap(out / "trial.mcap").last_step or 0) >= 1:
                break
            time.sleep(0.25)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert not (out / "results.json").exists(), "the trial finished before it could be killed"
    log = read_mcap(out / "trial.mcap")
    assert not log.complete and log.last_step is not None and log.last_step >= 1
    topics = log.topics()
    assert topics["/trial/action"] == log.last_step
    assert topics["/camera/image"] == topics["/trial/frame"] == topics["/tf"] == log.last_step + 2
    assert log.config["protocol"]["max_steps"] == 3
    assert "/world/camera/image" in rrd_rows(out / "trial.rrd")


def test_streams_to_a_running_viewer_as_well_as_the_file(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rerun_cli = Path(sys.executable).with_name("rerun")
    if not rerun_cli.exists():
        pytest.skip("the rerun CLI is not next to this Python")
    # Its own session: the `rerun` script starts the viewer binary as a child; both must go.
    server = subprocess.Popen([str(rerun_cli), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        t0 = time.perf_counter()
        synthetic_trial(tmp_path, steps=1, config=RecordConfig(mcap=False, rerun_connect=f"127.0.0.1:{port}"))
        assert time.perf_counter() - t0 < 10  # an unreachable viewer would cost its connection timeouts
    finally:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait(timeout=10)
    assert "/world/camera/image" in rrd_rows(tmp_path / "trial.rrd")


def test_each_decision_s_overlay_is_drawn_once_for_the_strip_and_the_recorder(tmp_path, monkeypatch):
    import flatten.record.recorder as recorder

    drawn = []
    real = recorder.draw_overlay
    monkeypatch.setattr(recorder, "draw_overlay", lambda rgb, action: drawn.append(action) or real(rgb, action))
    record = synthetic_run(tmp_path, "record.mcap=true")
    assert record["steps"] > 1 and len(drawn) == record["steps"]  # not twice a step
    assert (tmp_path / "steps.png").exists()
    assert len(read_mcap(tmp_path / "trial.mcap").topic("/overlay/image")) == record["steps"]
