"""What a user sees on stderr while a trial runs: a line per stage, or none with verbose=false."""

from __future__ import annotations

import json
import re

import pytest
from conftest import synthetic_run

import flatten.cli.run

STEP = re.compile(r"\[random moderate t0\] step (\d+)/(\d+): R (\d\.\d{3}) \(([+-]\d\.\d{3})\), "
                  r"pressed at \(-?\d\.\d{3}, -?\d\.\d{3}\) m towards (\d+) deg \(\d+\.\d s\)")


def test_a_trial_prints_a_line_per_stage_and_step(tmp_path, monkeypatch, capsys):
    record = synthetic_run(tmp_path)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("[random moderate t0] flat cloth in view: C 0.")
    assert lines[1].startswith("[random moderate t0] wrinkled: R ")
    steps = [STEP.fullmatch(line) for line in lines[2:]]
    assert all(steps) and len(steps) == record["steps"] > 0, lines
    r = record["relative_coverage"]
    for k, match in enumerate(steps, start=1):
        assert (int(match[1]), int(match[2])) == (k, record["config"]["protocol"]["max_steps"])
        assert float(match[3]) == pytest.approx(r[k], abs=5e-4)
        assert float(match[4]) == pytest.approx(r[k] - r[k - 1], abs=1e-3)
        assert 0 <= int(match[5]) < 360


def test_verbose_false_prints_nothing_but_the_record_is_the_same(tmp_path, monkeypatch, capsys):
    quiet = synthetic_run(tmp_path / "quiet", "verbose=false")
    assert capsys.readouterr().err == ""
    loud = synthetic_run(tmp_path / "loud")
    assert quiet["relative_coverage"] == loud["relative_coverage"] and quiet["actions"] == loud["actions"]
    stored = json.loads((tmp_path / "quiet" / "results.json").read_text())
    assert flatten.cli.run.comparable_config(stored["config"]) == flatten.cli.run.comparable_config(loud["config"])
