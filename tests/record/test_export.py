"""python -m flatten.export: a LeRobot v3.0 dataset (and robomimic HDF5) built from the
trials' MCAP logs; read back with pyarrow and PyAV and checked against the MCAP."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import REPO
from test_record import synthetic_trial

from flatten.record import RecordConfig, decode_jpeg, read_mcap

FPS = 5


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    root = tmp_path_factory.mktemp("trials")
    config = RecordConfig(rerun=False)
    synthetic_trial(root / "a", steps=3, config=config, seed=0)
    synthetic_trial(root / "b", steps=2, config=config, seed=1, gain=0.3)
    # c: a trial killed after its first step (the MCAP cut short, no footer)
    synthetic_trial(root / "full_c", steps=3, config=config, seed=2)
    data = (root / "full_c" / "trial.mcap").read_bytes()
    cut = next(n for n in range(len(data) // 3, len(data), 500)
               if read_mcap_bytes(root, data[:n]).last_step == 1)
    (root / "c").mkdir()
    (root / "c" / "trial.mcap").write_bytes(data[:cut])
    (root / "full_c" / "trial.mcap").unlink()
    return root


def read_mcap_bytes(root, data):
    path = root / "probe.mcap"
    path.write_bytes(data)
    return read_mcap(path)


def export(*args):
    return subprocess.run([sys.executable, "-m", "flatten.export", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def dataset(trials, tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "ds"
    done = export(trials / "a", trials / "b", trials / "c", f"out={out}", f"fps={FPS}", "min_frames=1")
    assert done.returncode == 0, done.stderr
    return out, done


def expected(trials):
    """What the MCAP logs say, per episode: images, states and actions."""
    episodes = []
    for name in ("a", "b", "c"):
        log = read_mcap(trials / name / "trial.mcap")
        frames, images, poses = log.topic("/trial/frame"), log.topic("/camera/image"), log.topic("/tool/pose")
        rows = []
        for a in log.topic("/trial/action"):
            i = a["decided_on_frame"]
            p = poses[i].pose
            rows.append({"image": decode_jpeg(images[i].data),
                         "state": [p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                                   p.orientation.z, p.orientation.w, frames[i]["coverage"], frames[i]["relative_coverage"]],
                         "action": [*a["pixel"], *a["start_base"], *a["direction_px"], *a["direction_base"][:2]],
                         "reward": a["relative_coverage"] - frames[i]["relative_coverage"]})
        episodes.append(rows)
    return episodes


def test_the_cli_warns_about_the_truncated_log_and_prints_one_line(dataset, trials):
    _, done = dataset
    assert json.loads(done.stdout) == {"format": "lerobot", "out": str(dataset[0]), "episodes": 3, "frames": 3 + 2 + 1}
    warning = done.stderr.strip().splitlines()
    assert len(warning) == 1 and str(trials / "c" / "trial.mcap") in warning[0] and "1 finished step" in warning[0]


def test_lerobot_layout_and_parquet_round_trip(dataset, trials):
    import pyarrow.parquet as pq

    out, _ = dataset
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == FPS
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (3, 6, 1)
    assert info["features"]["observation.image"]["dtype"] == "video"
    assert info["features"]["observation.image"]["shape"] == [240, 240, 3]
    assert info["features"]["action"]["shape"] == [9] and info["features"]["observation.state"]["shape"] == [9]
    assert info["features"]["action"]["names"][-2:] == ["dx", "dy"]  # the drag is horizontal: no dz
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pydict()
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column("task_index").to_pylist() == [0] and b"pandas" in tasks.schema.metadata
    assert episodes["length"] == [3, 2, 1] and episodes["dataset_from_index"] == [0, 3, 5]
    assert episodes["videos/observation.image/from_timestamp"] == pytest.approx([0.0, 3 / FPS, 5 / FPS])
    assert data["index"] == list(range(6)) and data["episode_index"] == [0, 0, 0, 1, 1, 2]
    assert data["frame_index"] == [0, 1, 2, 0, 1, 0]
    assert data["timestamp"] == pytest.approx([0, 0.2, 0.4, 0, 0.2, 0])
    assert data["next.done"] == [False, False, True, False, True, True]
    flat = [row for ep in expected(trials) for row in ep]
    np.testing.assert_allclose(np.array(data["observation.state"]), [r["state"] for r in flat], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.array(data["action"]), [r["action"] for r in flat], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(data["next.reward"], [r["reward"] for r in flat], atol=1e-6)
    stats = json.loads((out / "meta/stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["mean"], np.mean([r["action"] for r in flat], 0), rtol=1e-5, atol=1e-6)
    assert stats["action"]["count"] == [6] and np.array(stats["observation.image"]["mean"]).shape == (3, 1, 1)


def test_video_frames_match_the_mcap_images(dataset, trials):
    import av

    out, _ = dataset
    with av.open(str(out / "videos/observation.image/chunk-000/file-000.mp4")) as container:
        stream = container.streams.video[0]
        frames = [(float(f.pts * f.time_base), f.to_ndarray(format="rgb24")) for f in container.decode(stream)]
    flat = [row for ep in expected(trials) for row in ep]
    assert len(frames) == len(flat) == 6
    assert [t for t, _ in frames] == pytest.approx([i / FPS for i in range(6)])
    for (_, got), want in zip(frames, flat):
        assert got.shape == want["image"].shape
        assert np.abs(got.astype(int) - want["image"].astype(int)).mean() < 4.0  # x264 crf 18 on top of JPEG


def test_hdf5_robomimic_layout(trials, tmp_path):
    h5py = pytest.importorskip("h5py")
    out = tmp_path / "demos.hdf5"
    done = export(trials / "a", trials / "b", f"out={out}", "format=hdf5")
    assert done.returncode == 0, done.stderr
    flat = expected(trials)
    with h5py.File(out) as f:
        assert f["data"].attrs["total"] == 5 and sorted(f["data"]) == ["demo_0", "demo_1"]
        demo = f["data/demo_0"]
        assert demo.attrs["num_samples"] == 3 and demo["obs/image"].shape == (3, 240, 240, 3)
        np.testing.assert_array_equal(demo["obs/image"][1], flat[0][1]["image"])
        np.testing.assert_allclose(demo["actions"][:], [r["action"] for r in flat[0]], rtol=1e-6, atol=1e-6)
        assert list(demo["dones"][:]) == [0, 0, 1]
        assert json.loads(f["data"].attrs["env_args"])["env_name"] == "flatten"


def test_export_bad_input_one_line_errors(trials, tmp_path):
    for args, message in ((["out=" + str(tmp_path / "x")], "usage"), ([trials / "a"], "usage"),
                          ([tmp_path / "missing", f"out={tmp_path / 'x'}"], "not found"),
                          ([tmp_path, f"out={tmp_path / 'x'}", "format=zip"], "format must be lerobot or hdf5"),
                          ([tmp_path / "nothing_here"], "usage")):
        done = export(*args)
        assert done.returncode == 2 and message in done.stderr, (args, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1
    (tmp_path / "empty").mkdir()
    done = export(tmp_path / "empty", f"out={tmp_path / 'x'}")
    assert done.returncode == 2 and "no trial.mcap under" in done.stderr


def test_single_decision_trials_are_left_out_by_default(trials, tmp_path):
    """A one-frame episode has no per-episode statistics (lerobot-doctor fails it): the
    default min_frames=2 leaves it out, naming it; min_frames=1 keeps it (the fixture)."""
    done = export(trials / "a", trials / "b", trials / "c", f"out={tmp_path / 'ds'}")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["episodes"] == 2
    left_out = [line for line in done.stderr.splitlines() if "min_frames" in line]
    assert left_out == [f"warning: {trials / 'c' / 'trial.mcap'}: 1 decision(s), fewer than min_frames=2; left out"]
    done = export(trials / "a", f"out={tmp_path / 'x'}", "min_frames=0")
    assert done.returncode == 2 and "min_frames must be a positive integer" in done.stderr


# The LeRobot ecosystem's own tools, in the environment scripts/setup.sh makes for them
# (.venv-lerobot: lerobot-dataset pins av < 16 and opencv-python-headless, which the
# project's own environment cannot share).
LEROBOT_PYTHON = REPO / ".venv-lerobot" / "bin" / "python"


def lerobot_env():
    if not LEROBOT_PYTHON.exists():
        pytest.skip("no .venv-lerobot (bash scripts/setup.sh makes it)")
    return LEROBOT_PYTHON


@pytest.mark.lerobot
def test_lerobot_itself_loads_the_dataset(dataset, trials, tmp_path):
    """PyPI's standalone LeRobotDataset (module ledataset) reads the export with torchcodec:
    the frames, their images, actions and task."""
    python = lerobot_env()
    out, _ = dataset
    code = textwrap.dedent("""
        import json, sys
        import numpy as np
        from ledataset.datasets.lerobot_dataset import LeRobotDataset
        ds = LeRobotDataset("local/flatten", root=sys.argv[1], video_backend="torchcodec")
        items = [ds[i] for i in range(len(ds))]
        np.save(sys.argv[2], np.stack([it["observation.image"].numpy() for it in items]))
        np.save(sys.argv[3], np.stack([it["action"].numpy() for it in items]))
        print(json.dumps({"frames": len(ds), "episodes": ds.num_episodes, "task": items[4]["task"],
                          "episode_index": [int(it["episode_index"]) for it in items]}))
    """)
    done = subprocess.run([str(python), "-c", code, str(out), str(tmp_path / "im.npy"), str(tmp_path / "act.npy")],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["frames"] == 6 and got["episodes"] == 3 and got["task"].startswith("Flatten the cloth")
    assert got["episode_index"] == [0, 0, 0, 1, 1, 2]
    flat = [row for ep in expected(trials) for row in ep]
    images = np.load(tmp_path / "im.npy")
    assert images.shape == (6, 3, 240, 240)
    for got_image, want in zip(images, flat):  # (C, H, W) in [0, 1]
        assert np.abs(got_image.transpose(1, 2, 0) * 255 - want["image"]).mean() < 4.0
    np.testing.assert_allclose(np.load(tmp_path / "act.npy"), [r["action"] for r in flat], rtol=1e-6, atol=1e-6)


@pytest.mark.lerobot
def test_lerobot_doctor_finds_no_failure(trials, tmp_path):
    """`lerobot-doctor check` (the ecosystem's dataset checker) on a default export: no check
    fails. (Its warnings on these synthetic trials name columns the synthetic arm keeps
    constant; on SAPIEN's export no action column is constant: experiments/learning/README.md.)"""
    python = lerobot_env()
    done = export(trials / "a", trials / "b", trials / "c", f"out={tmp_path / 'ds'}")
    assert done.returncode == 0, done.stderr
    check = subprocess.run([str(python.parent / "lerobot-doctor"), "check", str(tmp_path / "ds"), "--json"],
                           capture_output=True, text=True, timeout=300)
    report = json.loads(check.stdout)
    failed = {c["name"]: [m["message"] for m in c["messages"] if m["severity"] == "FAIL"]
              for c in report["checks"] if c["severity"] == "FAIL"}
    assert report["overall_severity"] != "FAIL" and not failed, failed
    assert report["total_episodes"] == 2


def test_the_whole_cloths_change_of_r_comes_from_the_results_beside_each_log(tmp_path):
    """A simulated trial's results.json holds the whole cloth's R at each capture after the flat
    one (cloth_relative_coverage); the export turns it into each frame's next.cloth_reward, the
    change over its drag, in both formats. A results.json that does not line up with its log
    (its camera R differ: another trial's), or an episode without one, leaves the column out,
    since a column holds a value for every frame."""
    h5py = pytest.importorskip("h5py")
    import pyarrow.parquet as pq

    config = RecordConfig(rerun=False)
    result, _ = synthetic_trial(tmp_path / "a", steps=3, config=config, seed=0)
    record = result.as_dict()
    whole = [0.60, 0.72, 0.70, 0.95][:len(record["relative_coverage"])]  # wrinkled, then after each drag
    assert len(whole) == len(record["relative_coverage"]) == 4
    (tmp_path / "a" / "results.json").write_text(json.dumps(record | {"cloth_relative_coverage": whole}))
    done = export(tmp_path / "a", f"out={tmp_path / 'ds'}")
    assert done.returncode == 0, done.stderr
    data = pq.read_table(tmp_path / "ds/data/chunk-000/file-000.parquet").to_pydict()
    assert data["next.cloth_reward"] == pytest.approx([0.12, -0.02, 0.25], abs=1e-6)
    stats = json.loads((tmp_path / "ds/meta/stats.json").read_text())
    assert stats["next.cloth_reward"]["max"] == pytest.approx([0.25], abs=1e-6)
    done = export(tmp_path / "a", f"out={tmp_path / 'demos.hdf5'}", "format=hdf5")
    assert done.returncode == 0, done.stderr
    with h5py.File(tmp_path / "demos.hdf5") as f:
        np.testing.assert_allclose(f["data/demo_0/cloth_rewards"][:], [0.12, -0.02, 0.25], atol=1e-6)

    synthetic_trial(tmp_path / "b", steps=2, config=config, seed=1, gain=0.3)  # no results.json
    done = export(tmp_path / "a", tmp_path / "b", f"out={tmp_path / 'mixed'}")
    assert done.returncode == 0, done.stderr
    assert "next.cloth_reward" not in json.loads((tmp_path / "mixed/meta/info.json").read_text())["features"]
    other = record | {"relative_coverage": [r + 0.01 for r in record["relative_coverage"]],
                      "cloth_relative_coverage": whole}
    (tmp_path / "a" / "results.json").write_text(json.dumps(other))
    done = export(tmp_path / "a", f"out={tmp_path / 'other'}")
    assert done.returncode == 0, done.stderr
    assert "next.cloth_reward" not in pq.read_table(tmp_path / "other/data/chunk-000/file-000.parquet").column_names


def readme_snippet(name: str) -> str:
    """The Python block after `<!-- snippet: NAME -->` in README.md."""
    text = (REPO / "README.md").read_text()
    after = text.split(f"<!-- snippet: {name} -->", 1)[1]
    return after.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_readmes_snippet_loads_an_export_with_the_projects_reader(dataset):
    """The README's snippet, on an export (the path its one change): named arrays, a row a
    decision, as the export wrote them."""
    out, _ = dataset
    code = readme_snippet("export-flatten").replace('"datasets/flatten"', repr(str(out)))
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    demos = scope["demos"]
    assert len(demos) == len(demos.pixels) == len(demos.rewards) > 0 and demos.format == "lerobot"
    assert scope["image"].dtype == np.uint8 and scope["image"].ndim == 3
    assert np.allclose(np.hypot(*scope["drag"]), 1.0, atol=1e-3)  # a unit drag direction in the image


@pytest.mark.lerobot
def test_the_readmes_snippet_loads_an_export_with_lerobots_own_dataset(dataset):
    python = lerobot_env()
    out, _ = dataset
    code = readme_snippet("export-lerobot").replace('"datasets/flatten"', repr(str(out)))
    code += "\nimport json; print(json.dumps([list(image.shape), list(action.shape), float(gain)]))\n"
    done = subprocess.run([str(python), "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    image_shape, action_shape, _ = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(image_shape) == 3 and image_shape[0] == 3 and action_shape[0] >= 4
