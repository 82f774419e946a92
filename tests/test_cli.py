from __future__ import annotations

import json
import subprocess
import sys

import cv2

from conftest import REPO

EXAMPLE = REPO / "data" / "examples" / "wrinkled_cloth.jpg"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_perceive_prints_one_json_line_and_writes_the_overlay(tmp_path):
    out = tmp_path / "overlay.png"
    done = run("flatten.perceive", str(EXAMPLE), f"out={out}", "seed=3")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert set(result) >= {"coverage", "com", "pixel", "direction", "timing_ms"}
    assert 0.3 < result["coverage"] < 0.4
    overlay = cv2.imread(str(out))
    assert overlay is not None and overlay.shape == (720, 720, 3)
    original = cv2.imread(str(EXAMPLE))
    assert (overlay != original).any(axis=2).mean() > 0.1  # something was drawn


def test_perceive_bad_input_gives_one_line_errors(tmp_path):
    cases = [
        (["flatten.perceive", str(tmp_path / "missing.png")], "not found"),
        (["flatten.perceive", str(EXAMPLE), "method=nope"], "choose one of: heuristic, proposed, random"),
        (["flatten.perceive", str(EXAMPLE), "method=oracle"], "cannot decide from an image alone (it needs a trial"),
        (["flatten.perceive", str(EXAMPLE), "method=human"], "cannot decide from an image alone (it needs a trial"),
        (["flatten.perceive", str(EXAMPLE), "method=replay"], "cannot decide from an image alone (it needs a trial"),
        (["flatten.perceive", str(EXAMPLE), "gabor.n_orientations=1"], "gabor.n_orientations must be >= 2"),
        (["flatten.perceive", str(EXAMPLE), "gabor.colour=3"], "unknown key gabor.colour"),
        (["flatten.perceive"], "usage"),
    ]
    (tmp_path / "text.png").write_text("not an image")
    cases.append((["flatten.perceive", str(tmp_path / "text.png")], "cannot read"))
    for args, message in cases:
        done = run(*args)
        assert done.returncode == 2, (args, done.stderr)
        assert message in done.stderr
        assert "Traceback" not in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1


def test_bench_perception_prints_figures():
    done = run("flatten.bench", "perception", "frames=3")
    assert done.returncode == 0, done.stderr
    rows = [json.loads(line) for line in done.stdout.strip().splitlines()]
    paths = {row["path"] for row in rows}
    assert {"fast", "reference", "reference/fast"} <= paths
    ratio = next(row for row in rows if row["path"] == "reference/fast")["ratio"]
    assert ratio > 1.0
