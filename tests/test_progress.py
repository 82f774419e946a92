"""What a user sees on stderr while a trial runs: a line per stage, or none with verbose=false;
R printed so that it tells flat from not flat, and each change the difference of what is printed."""

from __future__ import annotations

import io
import json
import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
from conftest import synthetic_run

import flatten.cli.run
import flatten.job
from flatten.progress import ProgressLines, format_r
from flatten.trial import StepRecord

R = r"(\d\.\d{4,9})"
STEP = re.compile(rf"\[random moderate t0\] step (\d+)/(\d+): R {R} \(([+-]\d\.\d{{4,9}})\)( flat)?, "
                  r"pressed at \(-?\d\.\d{3}, -?\d\.\d{3}\) m towards (\d+) deg \(\d+\.\d s\)")


def test_a_trial_prints_a_line_per_stage_and_step(tmp_path, monkeypatch, capsys):
    record = synthetic_run(tmp_path)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("[random moderate t0] flat cloth in view: C 0.")
    wrinkled = re.fullmatch(rf"\[random moderate t0\] wrinkled: R {R} \(\d+\.\d s\)", lines[1])
    assert wrinkled, lines[1]
    steps = [STEP.fullmatch(line) for line in lines[2:]]
    assert all(steps) and len(steps) == record["steps"] > 0, lines
    r = record["relative_coverage"]
    printed = [wrinkled[1]] + [m[3] for m in steps]
    for k, match in enumerate(steps, start=1):
        assert (int(match[1]), int(match[2])) == (k, record["config"]["protocol"]["max_steps"])
        assert match[3] == format_r(r[k]) and float(match[3]) == pytest.approx(r[k], abs=5e-5)
        assert Decimal(match[4]) == Decimal(printed[k]) - Decimal(printed[k - 1])  # what is printed adds up
        assert bool(match[5]) == (r[k] > 0.99)
        assert 0 <= int(match[6]) < 360


def test_r_is_printed_on_its_side_of_the_threshold():
    """0.98999 is not flat (R > 0.99): printed 0.9900 it would read as 0.99."""
    assert format_r(0.98999) == "0.98999" and format_r(0.990004) == "0.990004"
    assert format_r(0.99) == "0.9900" and format_r(0.9933) == "0.9933" and format_r(0.5) == "0.5000"
    assert format_r(0.9449, threshold=0.945) == "0.9449" and format_r(0.94499, threshold=0.945) == "0.94499"


def step_record(k: int, r: float) -> StepRecord:
    return StepRecord(step=k, pixel=[0.0, 0.0], direction_px=[1.0, 0.0], start_base=[0.5, 0.0, 0.0],
                      direction_base=[1.0, 0.0, 0.0], coverage=r / 2, relative_coverage=r, max_normal_force=4.0)


def test_the_step_lines_near_the_threshold_say_what_the_record_says():
    """The lines of the issue: `R 0.990 (+0.001)` for 0.98999, then a delta that disagreed with
    the printed values."""
    out = io.StringIO()
    lines = ProgressLines("m o t0", 3, stream=out)
    flat = np.zeros((10, 10), bool)
    flat[:5] = True
    lines.on_frame(0, "flat", None, flat)
    wrinkled = flat.copy()
    wrinkled[:, :1] = False  # R 0.9
    lines.on_frame(0, "wrinkled", None, wrinkled)
    for k, r in enumerate((0.98849, 0.98999, 0.990004), start=1):
        lines.on_action(k, None, None, step_record(k, r))
    text = [re.sub(r" \(\d+\.\d s\)$", "", line.split("] ", 1)[1]).split(", pressed")[0]
            for line in out.getvalue().splitlines()]
    assert text[1:] == ["wrinkled: R 0.9000", "step 1/3: R 0.9885 (+0.0885)", "step 2/3: R 0.98999 (+0.00149)",
                        "step 3/3: R 0.990004 (+0.000014) flat"]


def test_the_final_json_line_tells_0_98999_from_0_99():
    record = {"backend": "synthetic", "method": "random", "operator": "moderate", "trial": 0, "steps": 3,
              "success": False, "stop_reason": "max_steps", "relative_coverage": [0.9, 0.95, 0.98, 0.98999],
              "cloth_relative_coverage": [0.9, 0.95, 0.98, 0.990004], "wall_time_s": 1.23}
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"protocol": {"flat_threshold": 0.99}})
    line = json.loads(json.dumps(flatten.cli.run.summary_line(record, cfg, Path("out"))))
    assert (line["final_R"], line["success"], line["final_cloth_R"]) == (0.98999, False, 0.990004)


def test_verbose_false_prints_nothing_but_the_record_is_the_same(tmp_path, monkeypatch, capsys):
    quiet = synthetic_run(tmp_path / "quiet", "verbose=false")
    assert capsys.readouterr().err == ""
    loud = synthetic_run(tmp_path / "loud")
    assert quiet["relative_coverage"] == loud["relative_coverage"] and quiet["actions"] == loud["actions"]
    stored = json.loads((tmp_path / "quiet" / "results.json").read_text())
    assert flatten.job.comparable_config(stored["config"]) == flatten.job.comparable_config(loud["config"])
