"""flatten.provenance: the commit, the dirty flag and the library versions every results.json
carries, and None (never a crash) for what cannot be found out."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from importlib.metadata import version

import numpy as np
from conftest import REPO, synthetic_run

from flatten.provenance import PACKAGES, git_state, provenance
from flatten.record import read_mcap


def test_in_this_checkout_the_commit_is_head_and_the_fields_are_typed():
    p = provenance()
    assert set(p) == {"commit", "dirty", "versions"}
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    assert isinstance(p["commit"], str) and re.fullmatch(r"[0-9a-f]{40}", p["commit"]) and p["commit"] == head
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO, capture_output=True,
                           text=True).stdout.strip() != ""
    assert isinstance(p["dirty"], bool) and p["dirty"] == dirty
    assert list(p["versions"]) == list(PACKAGES)
    assert p["versions"]["numpy"] == np.__version__ and p["versions"]["hydra-core"] == version("hydra-core")
    assert all(v is None or isinstance(v, str) for v in p["versions"].values())
    json.dumps(p)  # results.json takes it as it is


def test_a_package_outside_a_checkout_or_untracked_in_one_has_no_commit(tmp_path):
    plain = tmp_path / "site-packages" / "flatten"
    plain.mkdir(parents=True)
    (plain / "__init__.py").write_text("")
    assert git_state(plain) == (None, None)
    # an installed copy inside some other repository's tree (a .venv in a checkout) is not that commit
    repo = tmp_path / "other"
    (repo / "venv" / "flatten").mkdir(parents=True)
    (repo / "venv" / "flatten" / "__init__.py").write_text("")
    (repo / "README").write_text("x")
    git = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    subprocess.run([*git, "add", "README"], check=True)
    subprocess.run([*git, "commit", "-qm", "x"], check=True)
    assert git_state(repo / "venv" / "flatten") == (None, None)
    # tracked there: its commit, and dirty once a tracked file changes
    subprocess.run([*git, "add", "venv/flatten/__init__.py"], check=True)
    subprocess.run([*git, "commit", "-qm", "y"], check=True)
    (repo / "notes.txt").write_text("an untracked file does not make the tree dirty")
    commit, dirty = git_state(repo / "venv" / "flatten")
    assert commit is not None and len(commit) == 40 and dirty is False
    (repo / "README").write_text("changed")
    assert git_state(repo / "venv" / "flatten") == (commit, True)


def test_no_git_and_a_missing_package_are_none(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    assert shutil.which("git") is None
    monkeypatch.setattr("flatten.provenance.PACKAGES", ("numpy", "no-such-package-flatten"))
    p = provenance()
    assert p == {"commit": None, "dirty": None,
                 "versions": {"numpy": np.__version__, "no-such-package-flatten": None}}


def test_every_results_json_and_trial_mcap_carry_it(tmp_path):
    # run_job on the synthetic backend (milliseconds), so no simulator starts
    record = synthetic_run(tmp_path, "record.mcap=true")
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["provenance"] == record["provenance"]
    assert set(stored["provenance"]) == {"commit", "dirty", "versions"} and len(stored["provenance"]["commit"]) == 40
    assert json.loads(read_mcap(tmp_path / "trial.mcap").trial["provenance"]) == stored["provenance"]
