"""method=replay: recorded actions from a JSON list, a results.json or an exported dataset
(robomimic HDF5, LeRobot v3.0) come back exactly, step by step; bad sources are refused in
one line; a recorded SAPIEN trial replays to the same actions."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO
from hydra import compose, initialize_config_dir

from backends.synthetic.workcell import SyntheticWorkcell
from flatten.cli import export
from flatten.config import CONF_DIR
from flatten.job import run_job
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Observation, TrialStop
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.record import RecordConfig, Recorder
from flatten.trial import ProtocolParams

PROTOCOL = ProtocolParams(max_steps=4, flat_threshold=0.999)
RGB = np.zeros((240, 240, 3), np.uint8)


def replay_all(policy, n: int):
    obs = Observation(rgb=RGB)
    actions = [policy.act(obs, np.random.default_rng(0)) for _ in range(n)]
    with pytest.raises(TrialStop) as stop:
        policy.act(obs, np.random.default_rng(0))
    assert stop.value.kind == "replay_end" and str(stop.value) == f"all {n} recorded actions replayed"
    return actions


def recorded_trial(out, seed: int = 0, steps: int = 3):
    """A random-policy trial on the synthetic cell, with its results.json and trial.mcap."""
    out.mkdir(parents=True, exist_ok=True)
    cell = SyntheticWorkcell(seed=seed)
    with Recorder(out, RecordConfig(rerun=False), workcell=cell, meta={"method": "random", "trial": seed}) as rec:
        result = run_trial(cell, make_policy("random"), ProtocolParams(max_steps=steps, flat_threshold=0.999),
                           SegmentParams(), np.random.default_rng(seed), rec)
        rec.close(result.as_dict())
    (out / "results.json").write_text(json.dumps(result.as_dict()))
    return result


def pairs(actions):
    return [(list(a.pixel), list(a.direction)) for a in actions]


def test_a_json_list_replays_exactly_in_order(tmp_path, monkeypatch):
    rng = np.random.default_rng(5)
    recorded = []
    for _ in range(4):
        v = rng.normal(size=2)
        recorded.append({"pixel": rng.uniform(0, 240, 2).tolist(), "direction": (v / np.hypot(*v)).tolist()})
    recorded[2] = {"pixel": recorded[2]["pixel"], "direction_px": recorded[2]["direction"]}  # the results.json key
    recorded.append({"pixel": [10, 20], "direction": [3, -4]})  # not unit: normalised
    (tmp_path / "moves.json").write_text(json.dumps(recorded))
    monkeypatch.chdir(tmp_path)  # a relative source is read from the current directory
    policy = make_policy("replay", source="moves.json", segment=SegmentParams())
    actions = replay_all(policy, 5)
    for action, want in zip(actions[:4], recorded):
        assert list(action.pixel) == want["pixel"]
        assert list(action.direction) == want.get("direction", want.get("direction_px"))  # bit for bit
    assert actions[4].pixel == (10.0, 20.0) and np.allclose(actions[4].direction, (0.6, -0.8))
    assert [a.info for a in actions] == [{"source": "replay", "index": k} for k in range(5)]
    policy.begin_trial(None)  # a new trial starts from the first action again
    assert policy.act(Observation(rgb=RGB), np.random.default_rng(0)).info["index"] == 0


def test_a_trial_replayed_from_its_results_json_repeats_its_actions(tmp_path):
    original = recorded_trial(tmp_path / "a")
    assert original.steps == 3
    policy = make_policy("replay", source=str(tmp_path / "a" / "results.json"))
    replayed = run_trial(SyntheticWorkcell(seed=0), policy, ProtocolParams(max_steps=3, flat_threshold=0.999),
                         SegmentParams(), np.random.default_rng(0))
    assert [(a.pixel, a.direction_px) for a in replayed.actions] == [(a.pixel, a.direction_px) for a in original.actions]
    # a longer protocol runs out of recorded actions: the trial ends there, its steps kept
    longer = run_trial(SyntheticWorkcell(seed=0), policy, PROTOCOL, SegmentParams(), np.random.default_rng(0))
    assert longer.steps == 3 and longer.stop_reason == "replay_end: all 3 recorded actions replayed"


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Two synthetic trials exported as robomimic HDF5 and as a LeRobot v3.0 dataset."""
    root = tmp_path_factory.mktemp("replay_export")
    results = [recorded_trial(root / "trials" / name, seed=seed, steps=steps)
               for name, seed, steps in (("a", 0, 3), ("b", 1, 2))]
    export.main([str(root / "trials"), f"out={root / 'demos.hdf5'}", "format=hdf5"])
    export.main([str(root / "trials"), f"out={root / 'lerobot'}", "fps=5"])
    return root, results


@pytest.mark.parametrize("dataset", ["demos.hdf5", "lerobot"])
def test_an_exported_dataset_replays_the_chosen_episode(exported, dataset):
    root, results = exported
    for episode, result in enumerate(results):
        policy = make_policy("replay", source=str(root / dataset), episode=episode)
        actions = replay_all(policy, result.steps)
        for action, want in zip(actions, result.actions):  # the export keeps float32
            assert np.allclose(action.pixel, want.pixel, atol=1e-4)
            assert np.allclose(action.direction, want.direction_px, atol=1e-6)


def test_bad_sources_are_one_line_errors_naming_the_file(tmp_path, exported):
    root, _ = exported
    files = {
        "broken.json": "{not json",
        "object.json": json.dumps({"steps": 3}),
        "number.json": "3",
        "empty.json": "[]",
        "no_direction.json": json.dumps([{"pixel": [1, 2]}]),
        "zero.json": json.dumps([{"pixel": [1, 2], "direction": [0, 0]}]),
        "text_pixel.json": json.dumps([{"pixel": ["a", 2], "direction": [1, 0]}]),
        "not_an_object.json": json.dumps([[1, 2]]),
        "fake.hdf5": "not HDF5 at all",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "cut.h5").write_bytes(b"\x89HDF\r\n\x1a\n and then nothing")
    (tmp_path / "plain_dir").mkdir()
    cases = [
        ({"source": ""}, "method.params.source is required"),
        ({"source": str(tmp_path / "missing.json")}, "missing.json: not found"),
        ({"source": str(tmp_path / "broken.json")}, "broken.json: not JSON"),
        ({"source": str(tmp_path / "object.json")}, "object.json: a JSON object without an 'actions' list"),
        ({"source": str(tmp_path / "number.json")}, "number.json: expected a list of actions"),
        ({"source": str(tmp_path / "empty.json")}, "empty.json: holds no action"),
        ({"source": str(tmp_path / "no_direction.json")}, "no_direction.json: action 0 has no valid direction"),
        ({"source": str(tmp_path / "zero.json")}, "zero.json: action 0 has a zero direction"),
        ({"source": str(tmp_path / "text_pixel.json")}, "text_pixel.json: action 0 has no valid pixel"),
        ({"source": str(tmp_path / "not_an_object.json")}, "not_an_object.json: action 0 is not an object"),
        ({"source": str(tmp_path / "fake.hdf5")}, "fake.hdf5: not a readable HDF5 file"),
        ({"source": str(tmp_path / "cut.h5")}, "cut.h5: not a readable HDF5 file"),
        ({"source": str(tmp_path / "plain_dir")}, "plain_dir: a directory without meta/info.json"),
        ({"source": str(root / "demos.hdf5"), "episode": 7}, "demos.hdf5: no episode 7 (method.params.episode); it holds 2"),
        ({"source": str(root / "lerobot"), "episode": 7}, "lerobot: no episode 7 (method.params.episode); it holds 2"),
        ({"source": str(tmp_path / "zero.json"), "episode": 1}, "episode applies to exported datasets only"),
        ({"source": str(root / "demos.hdf5"), "episode": -1}, "method.params.episode must be a non-negative integer"),
    ]
    for params, message in cases:
        with pytest.raises(ValueError) as err:
            make_policy("replay", **params)
        assert message in str(err.value) and "\n" not in str(err.value), (params, str(err.value))
        if params["source"] and params.get("episode", 0) >= 0:
            assert str(err.value).startswith("method.params.source: ")
    done = subprocess.run([sys.executable, "-m", "flatten.run", "method=replay", "method.params.source=missing.json"],
                          check=False, cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["error: method.params.source: missing.json: not found"]
    assert not (tmp_path / "outputs").exists()


# --- end to end on SAPIEN: a recorded trial, its replay, and its export --------------------------------------------
FAST = ["backend=sapien", "protocol=quick", "operator=moderate", "trial=1", "backend.solver.resolution=20",
        "backend.scene.width=360", "backend.scene.height=360", "record.rerun=false", "strip=false"]


def compose_config(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def test_end_to_end_a_recorded_sapien_trial_replays_to_the_same_actions(tmp_path):
    original = run_job(compose_config(*FAST, "method=random"), tmp_path / "random")
    assert original["actions"], original["stop_reason"]
    source = tmp_path / "random" / "results.json"
    replayed = run_job(compose_config(*FAST, "method=replay", f"method.params.source={source}", "record.mcap=false"),
                       tmp_path / "replay")
    saved = json.loads((tmp_path / "replay" / "results.json").read_text())
    for key in ("pixel", "direction_px"):
        assert [a[key] for a in saved["actions"]] == [a[key] for a in original["actions"]], key
    assert replayed["coverage"] == original["coverage"]  # the same drags on the same cloth
    assert replayed["stop_reason"] == original["stop_reason"] or replayed["stop_reason"].startswith("replay_end")
    # the trial's log exported to HDF5 gives the same actions back (to float32)
    export.main([str(tmp_path / "random" / "trial.mcap"), f"out={tmp_path / 'demo.hdf5'}", "format=hdf5"])
    actions = make_policy("replay", source=str(tmp_path / "demo.hdf5")).actions
    assert np.allclose([p for p, _ in actions], [a["pixel"] for a in original["actions"]], atol=1e-3)
    assert np.allclose([d for _, d in actions], [a["direction_px"] for a in original["actions"]], atol=1e-6)
