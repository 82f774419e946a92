from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
from conftest import REAL_CLOTH, REPO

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
        (["flatten.perceive", str(EXAMPLE), "method=nope"], "choose one of: heuristic, learned, proposed, random"),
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
    # the photographs of ../shared/real-cloth too, where they are (the bench skips them otherwise)
    photographs = {row["frame"] for row in rows} - {"synthetic"}
    assert photographs == ({"trtm/shirt_000000.real_color.png", "clopema/cloC01158.png"} if REAL_CLOTH.is_dir() else set())


def test_a_bench_stays_on_the_core_it_was_given_or_started_on():
    """A bench is pinned to the one CPU `taskset -c N` gave, and otherwise to the one it runs on
    (two benches side by side, as make test's workers start them, are not both put on CPU 0)."""
    from flatten.cli.bench import core_to_pin

    assert core_to_pin({0, 1}, 1) == 1 and core_to_pin({0, 1}, 0) == 0
    assert core_to_pin({1}, 0) == 1 and core_to_pin({2, 3}, None) == 2
    code = ("import os; from flatten.cli.bench import current_cpu, pin_to_one_core; before = current_cpu(); "
            "pin_to_one_core(); print(before, *sorted(os.sched_getaffinity(0)))")
    for cpu in sorted(os.sched_getaffinity(0)):
        done = subprocess.run(["taskset", "-c", str(cpu), sys.executable, "-c", code], cwd=REPO, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert done.stdout.split() == [str(cpu), str(cpu)]  # /proc/self/stat read right


def test_stage_clock_counts_each_second_once_in_the_innermost_stage():
    """Exclusive time: a stage entered inside another (the cloth stepped by the arm) counts
    for itself only, so the stages add up to the wall time; the cloth stepped while the
    operator wrinkles counts as wrinkling."""
    import time

    from flatten.benchmarks.stage_clock import StageClock
    from flatten.timing import ARM_FREE_SPACE, CLOTH_STEPS, RENDER, WRINKLING

    class Cloth:
        def __init__(self, timer):
            self.timer = timer

        def step(self):
            with self.timer.stage(CLOTH_STEPS):
                time.sleep(0.02)

    class Arm:
        def __init__(self, cloth, timer):
            self.cloth, self.timer = cloth, timer

        def move(self):
            with self.timer.stage(ARM_FREE_SPACE):
                time.sleep(0.01)
                self.cloth.step()
                self.cloth.step()

    clock = StageClock()
    cloth = Cloth(clock)
    arm = Arm(cloth, clock)
    t0 = time.perf_counter()
    with clock.stage(RENDER):
        time.sleep(0.01)
        arm.move()
    with clock.stage(WRINKLING):
        cloth.step()
    total = time.perf_counter() - t0
    s = clock.seconds
    assert clock.calls[CLOTH_STEPS] == 2 and 0.04 <= s[CLOTH_STEPS] < 0.06
    assert 0.01 <= s[ARM_FREE_SPACE] < 0.02 and 0.01 <= s[RENDER] < 0.02 and 0.02 <= s[WRINKLING] < 0.03
    rows = {r["stage"]: r for r in clock.table(total)}
    assert abs(sum(r["wall_s"] for r in rows.values()) - total) < 0.02


def checkout_head() -> str | None:
    """This checkout's HEAD, or None where flatten/ is not tracked by git (an installed copy)."""
    tracked = subprocess.run(["git", "ls-files", "--error-unmatch", "flatten/__init__.py"], cwd=REPO,
                             capture_output=True, text=True)
    if tracked.returncode != 0:
        return None
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_bench_trial_prints_where_the_time_went():
    head_before = checkout_head()
    done = subprocess.run([sys.executable, "-m", "flatten.bench", "trial", "protocol.max_steps=1", "record.rerun=false"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [json.loads(line) for line in done.stdout.strip().splitlines()]
    print("\n".join(map(json.dumps, rows)))
    stages, summary = rows[:-1], rows[-1]
    names = {r["stage"] for r in stages}
    assert {"setup", "render", "segmentation and policy", "wrinkling (operator)", "cloth steps",
            "arm physics, near or on the cloth", "recording"} <= names
    assert summary["steps"] <= 1 and summary["backend"] == "sapien"
    # the trial reads HEAD as it ends, and a commit may land while it runs
    assert summary["commit"] in {head_before, checkout_head()}
    assert abs(sum(r["wall_s"] for r in stages) - summary["wall_s"]) < 0.5
    assert next(r for r in stages if r["stage"] == "other")["share"] < 0.1  # the stages claim the trial
    bad = subprocess.run([sys.executable, "-m", "flatten.bench", "trial", "backend=nope"], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
