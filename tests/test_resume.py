"""Resumable sweeps: the same multirun command run again skips the trials whose
results.json is complete for the same config and redoes the rest."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO
from hydra import compose, initialize_config_dir

from flatten.config import CONF_DIR
from flatten.job import comparable_config, finished_record

FAST = ["protocol=quick", "protocol.max_steps=1", "operator=gentle", "backend.solver.resolution=20",
        "backend.scene.width=360", "backend.scene.height=360", "record.rerun=false"]


def compose_config(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def write_results(path, cfg, **changes):
    from omegaconf import OmegaConf

    path.mkdir(parents=True, exist_ok=True)
    record = {"method": "proposed", "steps": 1, "complete": True, "config": OmegaConf.to_container(cfg, resolve=True)}
    record.update(changes)
    (path / "results.json").write_text(json.dumps(record))


def test_a_finished_trial_is_recognised_only_for_the_same_config(tmp_path):
    cfg = compose_config(*FAST)
    write_results(tmp_path / "same", cfg)
    assert finished_record(tmp_path / "same", cfg) is not None
    # Volatile keys (recording, the strip, resume itself) do not make a trial different.
    assert finished_record(tmp_path / "same", compose_config(*FAST[:-1], "record.rerun=true", "strip=false")) is not None
    assert finished_record(tmp_path / "same", compose_config(*FAST, "protocol.max_steps=2")) is None
    assert finished_record(tmp_path / "same", compose_config(*FAST, "method=random")) is None
    write_results(tmp_path / "incomplete", cfg, complete=False)
    assert finished_record(tmp_path / "incomplete", cfg) is None
    write_results(tmp_path / "half", cfg)
    text = (tmp_path / "half" / "results.json").read_text()
    (tmp_path / "half" / "results.json").write_text(text[: len(text) // 2])
    assert finished_record(tmp_path / "half", cfg) is None
    assert finished_record(tmp_path / "none", cfg) is None
    assert "record" not in comparable_config(cfg) and "protocol" in comparable_config(cfg)


def mtimes(d):
    return {p.relative_to(d): p.stat().st_mtime_ns for p in d.rglob("*") if p.is_file() and ".hydra" not in p.parts}


def test_the_same_sweep_run_again_skips_finished_trials_and_redoes_the_rest(tmp_path):
    sweep = tmp_path / "sweep"
    command = [sys.executable, "-m", "flatten.run", "-m", *FAST, "trial=0,1", f"hydra.sweep.dir={sweep}"]
    first = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=400)
    assert first.returncode == 0, first.stderr[-2000:]
    t0, t1 = (sweep / "quick/sapien/proposed/gentle" / f"trial_{i}" for i in (0, 1))
    for t in (t0, t1):
        assert json.loads((t / "results.json").read_text())["complete"] is True
        assert (t / "trial.mcap").exists()
    before0 = mtimes(t0)
    # trial 1 was cut off while writing its results (or they belong to another config)
    text = (t1 / "results.json").read_text()
    (t1 / "results.json").write_text(text[: len(text) // 2])
    before1 = mtimes(t1)
    second = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=400)
    assert second.returncode == 0, second.stderr[-2000:]
    lines = [json.loads(line) for line in second.stdout.splitlines() if line.startswith("{")]
    assert [line.get("skipped") for line in sorted(lines, key=lambda r: r["trial"])] == ["complete", None]
    assert mtimes(t0) == before0  # untouched: results, steps.png and the recording
    after1 = mtimes(t1)
    assert after1[t1.relative_to(t1) / "results.json"] != before1[t1.relative_to(t1) / "results.json"]
    assert json.loads((t1 / "results.json").read_text())["complete"] is True
    assert after1[t1.relative_to(t1) / "trial.mcap"] != before1[t1.relative_to(t1) / "trial.mcap"]


def plugin(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


@pytest.mark.parametrize("preset, module, extra", [("slurm", "hydra_plugins.hydra_submitit_launcher", "slurm"),
                                                   ("ray_cluster", "hydra_plugins.hydra_ray_launcher", "ray")])
def test_launcher_presets_compose_or_name_their_extra(preset, module, extra):
    if plugin(module):
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose("config", overrides=[f"hydra/launcher={preset}"], return_hydra_config=True)
        launcher = cfg.hydra.launcher
        if preset == "slurm":
            assert launcher.cpus_per_task == 2 and launcher._target_.endswith("SlurmLauncher")
        else:
            assert launcher.ray.remote.num_cpus == 2 and launcher._target_.endswith("RayLauncher")
    else:
        done = subprocess.run([sys.executable, "-m", "flatten.run", "-m", f"hydra/launcher={preset}", "trial=0,1"],
                              cwd=REPO, capture_output=True, text=True, timeout=60)
        assert done.returncode == 2
        assert done.stderr.strip() == f"error: hydra/launcher={preset} needs its plugin: pip install -e '.[{extra}]'"
