"""python -m flatten.report: the paper's table over a sweep, checked against numbers
computed by hand for a small fixture set."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import cv2
import pytest
from conftest import REPO

from flatten.report.figures import coverage_curves
from flatten.report.results import label_difficulty, load_all
from flatten.report.table import table
from flatten.report.write import write_report

# method, operator, trial, steps, success, stop_reason, relative coverage per step (step 0 first)
FIXTURE = [
    ("proposed", "gentle", 0, 2, True, "flat", [0.90, 0.95, 0.995]),
    ("proposed", "gentle", 1, 3, True, "flat", [0.88, 0.93, 0.97, 0.992]),
    ("proposed", "heavy", 0, 5, True, "flat", [0.60, 0.70, 0.80, 0.90, 0.95, 0.991]),
    ("proposed", "heavy", 1, 6, False, "max_steps", [0.62, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90]),
    ("random", "gentle", 0, 4, True, "flat", [0.90, 0.92, 0.95, 0.98, 0.993]),
    ("random", "gentle", 1, 6, False, "max_steps", [0.88, 0.89, 0.90, 0.91, 0.92, 0.93, 0.94]),
    ("random", "heavy", 0, 6, False, "max_steps", [0.60, 0.62, 0.64, 0.66, 0.68, 0.70, 0.72]),
    ("random", "heavy", 1, 2, False, "sim_unstable: cloth exploded", [0.62, 0.70, 0.10]),  # excluded
]


def make_sweep(root):
    for method, operator, trial, steps, success, stop, rc in FIXTURE:
        d = root / "sapien" / method / operator / f"trial_{trial}"
        d.mkdir(parents=True)
        (d / "results.json").write_text(json.dumps({
            "backend": "sapien", "method": method, "operator": operator, "trial": trial, "steps": steps,
            "success": success, "stop_reason": stop, "relative_coverage": rc, "initial_coverage": 0.3 * rc[0],
            "complete": True}))
    return root


@pytest.fixture
def sweep(tmp_path):
    return make_sweep(tmp_path / "sweep")


def row(rows, group, method, operator):
    return next(r for r in rows if r["group"] == group and r["method"] == method and r["operator"] == operator)


def test_the_table_matches_the_hand_computed_numbers(sweep):
    rows, bad = write_report([sweep], sweep)
    assert bad == []
    a = row(rows, "method", "proposed", "all")
    # easy: R0 in {0.88, 0.90}, hard: R0 in {0.60, 0.62} (2-means over the 7 kept trials)
    assert (a["trials"], a["easy"], a["hard"], a["excluded"]) == (4, 2, 2, 0)
    assert a["easy_steps_mean"] == pytest.approx(2.5) and a["easy_steps_std"] == pytest.approx(0.70710678)
    assert a["hard_steps_mean"] == pytest.approx(5.5) and a["hard_steps_std"] == pytest.approx(0.70710678)
    assert a["steps_mean"] == pytest.approx(4.0) and a["steps_std"] == pytest.approx((10 / 3) ** 0.5)
    # 95 % interval of the mean: t(0.975, n - 1) sd / sqrt(n); t(0.975, 3) = 3.1824
    assert a["steps_ci95"] == pytest.approx(3.182446 * (10 / 3) ** 0.5 / 2, rel=1e-5)
    assert a["success_rate"] == pytest.approx(0.75)
    assert a["final_R_mean"] == pytest.approx((0.995 + 0.992 + 0.991 + 0.90) / 4)
    b = row(rows, "method", "random", "all")
    assert (b["trials"], b["easy"], b["hard"], b["excluded"]) == (3, 2, 1, 1)
    assert b["easy_steps_mean"] == pytest.approx(5.0) and b["easy_steps_std"] == pytest.approx(2 ** 0.5)
    assert b["hard_steps_mean"] == pytest.approx(6.0) and b["hard_steps_std"] is None
    assert b["steps_mean"] == pytest.approx(16 / 3) and b["steps_std"] == pytest.approx((4 / 3) ** 0.5)
    assert b["success_rate"] == pytest.approx(1 / 3)
    g = row(rows, "operator", "all", "gentle")
    assert (g["trials"], g["easy"], g["hard"]) == (4, 4, 0)
    assert g["steps_mean"] == pytest.approx(3.75) and g["steps_std"] == pytest.approx((8.75 / 3) ** 0.5)
    h = row(rows, "operator", "all", "heavy")
    assert (h["trials"], h["easy"], h["hard"], h["excluded"]) == (3, 0, 3, 1)
    assert h["hard_steps_mean"] == pytest.approx(17 / 3) and h["success_rate"] == pytest.approx(1 / 3)
    ph = row(rows, "method+operator", "proposed", "heavy")
    assert (ph["trials"], ph["hard"], ph["hard_steps_mean"], ph["success_rate"]) == (2, 2, 5.5, 0.5)
    assert len([r for r in rows if r["group"] == "method+operator"]) == 4


def test_report_files_csv_markdown_and_plots(sweep):
    write_report([sweep], sweep)
    with open(sweep / "report.csv") as f:
        table = list(csv.DictReader(f))
    a = next(r for r in table if r["group"] == "method" and r["method"] == "proposed")
    got = (a["easy"], a["hard"], a["easy_steps_mean"], a["hard_steps_mean"], a["success_rate"])
    assert got == ("2", "2", "2.5", "5.5", "0.75")
    assert next(r for r in table if r["method"] == "random" and r["group"] == "method")["hard_steps_std"] == ""
    md = (sweep / "report.md").read_text()
    assert ("| proposed | 4 | 2 | 2 | 2.50 ± 6.35 | 5.50 ± 6.35 | 4.00 ± 2.91 | 1.83 | 75 % | 3.00 ± 3.90 | 75 % "
            "| 0.970 |") in md
    assert "1 excluded" in md and "easy when R0 > 0.7500" in md
    assert "| method | flat | max_steps | sim_unstable |" in md
    assert "| proposed | 3 | 1 | 0 |" in md and "| random | 1 | 2 | 1 |" in md
    for name in ("steps_histogram.png", "coverage_per_step.png"):
        image = cv2.imread(str(sweep / name))
        assert image is not None and image.shape[0] > 200 and image.std() > 10


def test_methods_are_compared_pair_by_pair_over_the_tasks_both_ran(sweep):
    write_report([sweep], sweep)
    with open(sweep / "paired.csv") as f:
        (pair,) = list(csv.DictReader(f))
    # random's heavy trial 1 is excluded, so 3 shared tasks: steps 2-4, 3-6, 5-6 (-2, -3, -1: sd 1),
    # final R 0.995-0.993, 0.992-0.94, 0.991-0.72; t(0.975, 2) = 4.303
    assert (pair["method_a"], pair["method_b"], pair["tasks"]) == ("proposed", "random", "3")
    assert float(pair["steps_diff_mean"]) == pytest.approx(-2.0)
    assert float(pair["steps_diff_ci95"]) == pytest.approx(4.3027 / 3 ** 0.5, rel=1e-4)
    assert float(pair["final_R_diff_mean"]) == pytest.approx((0.002 + 0.052 + 0.271) / 3, rel=1e-5)
    assert (pair["a_fewer_steps"], pair["b_fewer_steps"]) == ("3", "0")
    assert "| proposed | random | 3 | -2.00 ± 2.48 | 0.108 ± 0.355 | 3 | 0 |" in (sweep / "report.md").read_text()


def test_trials_pair_only_on_the_same_cloth(tmp_path):
    # the same operator and trial number on another backend (or with another seed) is another task
    for backend, method, seed in (("sapien", "proposed", 1), ("pybullet", "random", 1), ("sapien", "random", 2)):
        d = tmp_path / backend / method / str(seed)
        d.mkdir(parents=True)
        (d / "results.json").write_text(json.dumps({
            "backend": backend, "method": method, "operator": "gentle", "trial": 0, "seed": seed, "steps": 1,
            "success": True, "stop_reason": "flat", "relative_coverage": [0.9, 0.995], "complete": True}))
    trials, _ = load_all([tmp_path])
    from flatten.report.stats import paired_table

    assert paired_table(trials) == []


def test_coverage_curves_carry_the_last_value_forward(sweep):
    trials, _ = load_all([sweep])
    label_difficulty(trials)
    curves = coverage_curves(trials)
    assert curves["proposed"].shape == (4, 7) and curves["random"].shape == (3, 7)
    assert curves["proposed"][:, 1].mean() == pytest.approx((0.95 + 0.93 + 0.70 + 0.65) / 4)
    assert curves["proposed"][0, -1] == pytest.approx(0.995)


def run(*args):
    return subprocess.run([sys.executable, "-m", "flatten.report", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


def test_cli_bad_input_one_line_errors_and_warnings(sweep, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    done = run(empty)
    assert done.returncode == 2 and done.stderr.strip() == f"error: no results.json under {empty}"
    done = run(tmp_path / "missing")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "not found" in done.stderr
    corrupt = sweep / "sapien/proposed/gentle/trial_9/results.json"
    corrupt.parent.mkdir()
    corrupt.write_text('{"method": "proposed", "steps": ')
    out = tmp_path / "out"
    done = run(sweep, f"out={out}")
    assert done.returncode == 2
    warnings = done.stderr.strip().splitlines()
    assert len(warnings) == 1 and warnings[0].startswith(f"warning: {corrupt}: not valid JSON")
    assert "Traceback" not in done.stderr
    assert json.loads(done.stdout)["trials"] == 8 and (out / "report.md").exists()
    assert "1 file(s) left out" in (out / "report.md").read_text()
    good = run(make_sweep(tmp_path / "good"))
    assert good.returncode == 0 and good.stderr == ""


def test_a_trial_that_never_got_flat_counts_the_protocol_maximum(tmp_path):
    # one stopped early (the cloth pushed out of reach at step 4), one flat in 3; max 20
    for trial, steps, success, stop in ((0, 4, False, "unreachable: the drag's end is out of the arm's reach"),
                                        (1, 3, True, "flat")):
        d = tmp_path / f"trial_{trial}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({
            "backend": "sapien", "method": "heuristic", "operator": "gentle", "trial": trial, "steps": steps,
            "success": success, "stop_reason": stop, "relative_coverage": [0.9] * steps + [0.95 if not success else 0.995],
            "complete": True, "config": {"protocol": {"name": "paper", "max_steps": 20}}}))
    trials, bad = load_all([tmp_path])
    assert not bad and sorted(t.counted_steps for t in trials) == [3, 20]
    label_difficulty(trials)

    assert row(table(trials), "method", "heuristic", "all")["steps_mean"] == pytest.approx(11.5)


def test_an_interrupted_trial_is_counted_excluded_and_a_half_written_one_is_named(tmp_path):
    """A trial stopped by Ctrl-C or SIGTERM writes its results.json whole with complete: false
    (so a resumed sweep runs it again): the report counts it among the excluded; one without
    complete: true that was not interrupted is named and left out."""
    for trial, stop, complete in ((0, "flat", True), (1, "interrupted: SIGTERM", False), (2, "flat", False)):
        d = tmp_path / f"trial_{trial}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({
            "backend": "synthetic", "method": "random", "operator": "gentle", "trial": trial, "steps": 1,
            "success": stop == "flat", "stop_reason": stop, "relative_coverage": [0.9, 0.995],
            "complete": complete, "config": {"protocol": {"name": "paper", "max_steps": 20}}}))
    trials, bad = load_all([tmp_path])
    assert [(t.trial, t.excluded) for t in trials] == [(0, False), (1, True)]
    assert [p.parent.name for p, _ in bad] == ["trial_2"]


def test_steps_to_gym_cloths_092_beside_the_papers_099(sweep):
    trials, _ = load_all([sweep])
    by = {(t.method, t.operator, t.trial): t for t in trials}
    # the first step with R > 0.92; R = 0.92 itself is not above it (random gentle 0: 0.90, 0.92, 0.95)
    assert [by["proposed", "gentle", 0].counted_steps_92, by["proposed", "heavy", 0].counted_steps_92,
            by["random", "gentle", 0].counted_steps_92, by["random", "gentle", 1].counted_steps_92] == [1, 4, 2, 5]
    # never above 0.92 and no protocol maximum stored: its own steps, as counted_steps does
    assert by["proposed", "heavy", 1].counted_steps_92 == 6 and not by["proposed", "heavy", 1].success_92
    rows, _ = write_report([sweep], sweep)
    a = row(rows, "method", "proposed", "all")  # steps 1, 1, 4, 6
    assert a["steps_92_mean"] == pytest.approx(3.0) and a["steps_92_std"] == pytest.approx(6 ** 0.5)
    assert a["steps_92_ci95"] == pytest.approx(3.182446 * 6 ** 0.5 / 2, rel=1e-5)
    assert a["success_rate_92"] == pytest.approx(0.75)
    b = row(rows, "method", "random", "all")  # steps 2, 5, 6 (the excluded trial left out)
    assert b["steps_92_mean"] == pytest.approx(13 / 3) and b["steps_92_std"] == pytest.approx((13 / 3) ** 0.5)
    assert (b["success_rate"], b["success_rate_92"]) == (pytest.approx(1 / 3), pytest.approx(2 / 3))
    with open(sweep / "report.csv") as f:
        reader = csv.DictReader(f)
        table = list(reader)
    columns = reader.fieldnames
    assert columns.index("steps_92_mean") == columns.index("steps_ci95") + 1
    assert columns.index("success_rate_92") == columns.index("success_rate") + 1
    r = next(r for r in table if r["group"] == "method" and r["method"] == "random")
    assert (r["steps_92_mean"], r["steps_92_std"], r["success_rate_92"]) == ("4.33333", "2.08167", "0.666667")
    md = (sweep / "report.md").read_text()
    assert "| steps | steps sd | success | steps (R > 0.92) | success (R > 0.92) | final R |" in md
    assert "| random | gentle | 2 | 2 | 0 | 5.00 ± 12.71 | – | 5.00 ± 12.71 | 1.41 | 50 % | 3.50 ± 19.06 | 100 % |" in md


def test_a_trial_never_above_092_counts_the_protocol_maximum(tmp_path):
    for trial, rc in ((0, [0.80, 0.85, 0.90]), (1, [0.95, 0.995]), (2, [0.90, 0.93, 0.91])):
        d = tmp_path / f"trial_{trial}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({
            "backend": "sapien", "method": "random", "operator": "gentle", "trial": trial, "steps": len(rc) - 1,
            "success": rc[-1] > 0.99, "stop_reason": "flat" if rc[-1] > 0.99 else "unreachable: out of reach",
            "relative_coverage": rc, "complete": True, "config": {"protocol": {"name": "paper", "max_steps": 20}}}))
    trials, _ = load_all([tmp_path])
    trials.sort(key=lambda t: t.trial)
    assert [t.counted_steps_92 for t in trials] == [20, 0, 1]  # step 0 counts; above once is enough
    assert [t.success_92 for t in trials] == [False, True, True]


def test_the_camera_r_over_the_share_in_view(tmp_path):
    # trial 0: the camera never saw R > 0.99 because the cloth slid half out of view at
    # capture 2 (0.495 / 0.5 = 0.99 is not above; capture 3: 0.4975 / 0.5 = 0.995 is);
    # trial 1: flat at capture 1 in full view; trial 2: wrinkled to the end; trial 3: a real
    # cell's (no view data), left out of the section
    for trial, rc, in_view, whole in (
            (0, [0.90, 0.95, 0.495, 0.4975], [1.0, 1.0, 0.5, 0.5], [0.91, 0.96, 0.98, 0.985]),
            (1, [0.93, 0.995], [1.0, 1.0], [0.94, 0.986]), (2, [0.80, 0.85, 0.90], [1.0, 1.0, 0.98], [0.8, 0.85, 0.9]),
            (3, [0.90, 0.995], None, None)):
        d = tmp_path / f"trial_{trial}"
        d.mkdir()
        data = {"backend": "sapien", "method": "random", "operator": "gentle", "trial": trial, "steps": len(rc) - 1,
                "success": rc[-1] > 0.99, "stop_reason": "flat" if rc[-1] > 0.99 else "unreachable: out of reach",
                "relative_coverage": rc, "complete": True, "config": {"protocol": {"name": "paper", "max_steps": 20}}}
        if in_view is not None:
            data |= {"cloth_in_view": in_view, "cloth_relative_coverage": whole}
        (d / "results.json").write_text(json.dumps(data))
    trials, bad = load_all([tmp_path])
    assert not bad
    trials.sort(key=lambda t: t.trial)
    assert [t.flat_unbounded_at for t in trials] == [3, 1, None, None]
    assert [t.counted_steps_unbounded for t in trials[:3]] == [3, 1, 20]
    rows, _ = write_report([tmp_path], tmp_path)
    r = row(rows, "method", "random", "all")
    assert r["view_trials"] == 3 and r["success_rate_unbounded"] == pytest.approx(2 / 3)
    assert r["steps_unbounded_mean"] == pytest.approx(8.0)
    assert r["final_unbounded_R_mean"] == pytest.approx((0.995 + 0.995 + 0.90 / 0.98) / 3)
    assert r["final_in_view_mean"] == pytest.approx((0.5 + 1.0 + 0.98) / 3)
    assert r["final_cloth_R_mean"] == pytest.approx((0.985 + 0.986 + 0.9) / 3)
    md = (tmp_path / "report.md").read_text()
    assert "## The whole cloth (simulation)" in md
    assert "| random | 3 | 67 % | 2.00 ± 12.71 | 20.00 | 8.00 ± " in md  # easy: trials 0, 1; hard: 2
    # a malformed list is named, and the file left out; a capture that could not be measured
    # (NaN) leaves the trial in the tables, without its whole-cloth figures
    (tmp_path / "trial_2" / "results.json").write_text(json.dumps(
        json.loads((tmp_path / "trial_2" / "results.json").read_text()) | {"cloth_in_view": [0.9, None, 1.0]}))
    _, bad = load_all([tmp_path])
    assert [msg for _, msg in bad] == ["cloth_in_view is not a list of numbers"]
    (tmp_path / "trial_2" / "results.json").write_text(json.dumps(
        json.loads((tmp_path / "trial_2" / "results.json").read_text()) | {"cloth_in_view": [0.9, float("nan"), 1.0]}))
    trials, bad = load_all([tmp_path])
    assert not bad and len(trials) == 4
    assert row(table(trials), "method", "random", "all")["view_trials"] == 2


def test_a_capture_with_no_cloth_in_view_keeps_the_captures_in_step(tmp_path):
    # the towel wholly out of view at capture 1 (share 0): R / share is nan there, capture 2
    # is still capture 2; a trial ending so has no final R / share and is left out of it
    for trial, in_view in ((0, [1.0, 0.0, 0.5]), (1, [1.0, 0.5, 0.0])):
        d = tmp_path / f"trial_{trial}"
        d.mkdir()
        (d / "results.json").write_text(json.dumps({
            "backend": "sapien", "method": "random", "operator": "gentle", "trial": trial, "steps": 2,
            "success": False, "stop_reason": "max_steps", "relative_coverage": [0.9, 0.0, 0.4975],
            "cloth_in_view": in_view, "cloth_relative_coverage": [0.9, 0.98, 0.99], "complete": True}))
    trials, _ = load_all([tmp_path])
    trials.sort(key=lambda t: t.trial)
    assert trials[0].flat_unbounded_at == 2 and trials[1].flat_unbounded_at is None
    assert row(table(trials), "method", "random", "all")["view_trials"] == 1


def test_results_without_the_whole_cloth_have_no_such_section(sweep):
    write_report([sweep], sweep)
    assert "whole cloth" not in (sweep / "report.md").read_text()


def write_trial(d, trial, provenance=None, view=None):
    d.mkdir(parents=True)
    data = {"backend": "sapien", "method": "random", "operator": "gentle", "trial": trial, "steps": 1,
            "success": True, "stop_reason": "flat", "relative_coverage": [0.9, 0.995], "complete": True}
    if provenance is not None:
        data["provenance"] = provenance
    if view is not None:
        data["config"] = {"protocol": {"max_steps": 20, "view": view}}
    (d / "results.json").write_text(json.dumps(data))


def versions():
    return {"numpy": "2.4.6", "sapien": None}


def test_the_report_names_the_commits_and_warns_when_they_differ(tmp_path):
    a, b = "a" * 40, "b" * 40
    mixed = tmp_path / "mixed"
    write_trial(mixed / "0", 0, {"commit": a, "dirty": False, "versions": versions()})
    write_trial(mixed / "1", 1, {"commit": a, "dirty": False, "versions": versions()})
    write_trial(mixed / "2", 2, {"commit": b, "dirty": False, "versions": versions()})
    write_trial(mixed / "3", 3)  # an older results.json: no provenance
    write_trial(mixed / "4", 4, {"commit": None, "dirty": None, "versions": versions()})
    warnings: list[str] = []
    write_report([mixed], mixed, warn=warnings.append)
    md = (mixed / "report.md").read_text()
    assert "## Provenance" in md
    for line in ("| aaaaaaa | 2 |", "| bbbbbbb | 1 |", "| unknown (no provenance) | 1 |",
                 "| unknown (not a git checkout) | 1 |"):
        assert line in md
    (warning,) = warnings
    assert warning.startswith("warning: trials from 3 commits (aaaaaaa x2, bbbbbbb x1, unknown")
    assert f"**{warning}**" in md
    done = run(mixed, f"out={tmp_path / 'out'}")
    assert done.returncode == 0 and done.stderr.strip() == warning

    one = tmp_path / "one"
    write_trial(one / "0", 0, {"commit": a, "dirty": False, "versions": versions()})
    write_trial(one / "1", 1, {"commit": a, "dirty": False, "versions": versions()})
    warnings.clear()
    write_report([one], one, warn=warnings.append)
    assert warnings == [] and "| aaaaaaa | 2 |" in (one / "report.md").read_text()
    assert "warning" not in (one / "report.md").read_text()

    write_trial(one / "2", 2, {"commit": a, "dirty": True, "versions": versions()})
    write_report([one], one, warn=warnings.append)
    assert warnings == ["warning: trials 1 from a tree with uncommitted changes: they may not have run the same code"]
    assert "| aaaaaaa+dirty | 1 |" in (one / "report.md").read_text()


def test_the_report_says_which_camera_view_its_trials_ran_with_and_warns_when_they_differ(tmp_path):
    a = {"commit": "a" * 40, "dirty": False, "versions": versions()}
    mixed = tmp_path / "mixed"
    write_trial(mixed / "0", 0, a, view="follow")
    write_trial(mixed / "1", 1, a, view="follow")
    write_trial(mixed / "2", 2, a)  # older than protocol.view: a fixed view
    warnings: list[str] = []
    write_report([mixed], mixed, warn=warnings.append)
    md = (mixed / "report.md").read_text()
    assert "ran with a fixed one): fixed x1, follow x2." in md
    (warning,) = warnings
    assert warning.startswith("warning: trials with different camera views (fixed x1, follow x2)")
    assert f"**{warning}**" in md
    one = tmp_path / "one"
    write_trial(one / "0", 0, a, view="follow")
    warnings.clear()
    write_report([one], one, warn=warnings.append)
    assert warnings == [] and "follow x1." in (one / "report.md").read_text()


def test_results_without_or_with_a_malformed_provenance_still_load(tmp_path):
    write_trial(tmp_path / "0", 0)
    write_trial(tmp_path / "1", 1, "not an object")
    write_trial(tmp_path / "2", 2, {"commit": 7, "dirty": "yes"})
    trials, bad = load_all([tmp_path])
    assert bad == [] and len(trials) == 3
    assert sorted(t.origin for t in trials) == ["unknown (no provenance)"] * 2 + ["unknown (not a git checkout)"]
