"""The manuals say what is true now and point where they say they do.

- every `python -m flatten.NAME ...` (or `make run ARGS=...`) in README.md's code blocks
  passes its entry point's own checks: `flatten.run` with `--cfg job` (Hydra prints the config
  and runs nothing), a sweep (`-m`, which Hydra does not take with `--cfg`) through
  `flatten.cli.run.prevalidate`, the check the command makes of its first job before Hydra
  starts; the other entry points run their `main(argv)` in-process up to the first piece of
  work (building a workcell, reading an image, writing a report), which is replaced by a stub
  that stops there, so every argument check before it has passed;
- README.md, docs/*.md and experiments/*/README.md name no commit and no date (the history
  of a study is in its history.md);
- every relative link in them and in the studies' history.md points to a file or folder that
  exists;
- docs/perception.md's Python runs.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

MANUALS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")),
           *sorted((REPO / "experiments").glob("*/README.md"))]
HISTORIES = sorted((REPO / "experiments").glob("*/history.md"))  # commits and dates belong there

# A commit hash: 7-40 hex digits with at least one digit and one letter, a word of its own.
HASH = re.compile(r"\b(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def rel(path: Path) -> str:
    return str(path.relative_to(REPO))


def findings(pattern: re.Pattern[str], paths: list[Path]) -> list[str]:
    return [f"{rel(p)}:{n}: {m.group(0)}" for p in paths for n, line in enumerate(p.read_text().splitlines(), 1)
            for m in pattern.finditer(line)]


def test_the_manuals_name_no_commit():
    assert findings(HASH, MANUALS) == []


def test_the_manuals_name_no_date():
    assert findings(DATE, MANUALS) == []


def test_every_relative_link_in_the_manuals_points_to_a_file_that_exists():
    broken = []
    for path in MANUALS + HISTORIES:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for target in LINK.findall(line):
                if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                    continue  # a URL, mailto:, an anchor in the same page
                if not (path.parent / target.split("#", 1)[0]).exists():
                    broken.append(f"{rel(path)}:{n}: {target}")
    assert broken == []


def test_the_checks_see_a_commit_a_date_and_a_broken_link(tmp_path):
    """The patterns above find what they are for, and leave numbers and words alone."""
    text = "at 8ad7bb6 on 2026-12-24, see [x](missing.md); 0.9896 and 1/1200 s, a decade, 1234567, abcdefab"
    page = tmp_path / "page.md"
    page.write_text(text)
    assert [m.group(0) for m in HASH.finditer(text)] == ["8ad7bb6"]
    assert [m.group(0) for m in DATE.finditer(text)] == ["2026-12-24"]
    assert LINK.findall(text) == ["missing.md"]


# --- the commands of README.md ---------------------------------------------------------

ENTRY = re.compile(r"^(?:\S*python3?|\.venv/bin/python)\s+-m\s+(flatten\.\w+)(?:\s|$)")


def readme_commands() -> list[tuple[int, str, list[str]]]:
    """(line, entry point, argv) of every flatten command in README.md's fenced code blocks,
    continuation lines joined and comments dropped; `make run ARGS="..."` is flatten.run."""
    commands, block, pending, start = [], False, "", 0
    for n, line in enumerate((REPO / "README.md").read_text().splitlines(), 1):
        if line.lstrip().startswith("```"):
            block, pending = not block, ""
            continue
        if not block:
            continue
        if not pending:
            start = n
        pending += line.rstrip()
        if pending.endswith("\\"):
            pending = pending[:-1] + " "
            continue
        text, pending = pending.strip(), ""
        try:
            words = shlex.split(text, comments=True)
        except ValueError:
            continue  # not shell (the Python snippets' lines)
        if words[:2] == ["make", "run"]:
            argv = [w for a in words[2:] if a.startswith("ARGS=") for w in shlex.split(a[len("ARGS="):])]
            commands.append((start, "flatten.run", argv))
            continue
        match = ENTRY.match(" ".join(shlex.quote(w) for w in words))
        if match:
            commands.append((start, match.group(1), words[3:]))
    return commands


COMMANDS = readme_commands()


def test_the_readme_has_commands_of_every_entry_point():
    named = {entry for _, entry, _ in COMMANDS}
    assert {"flatten.run", "flatten.report", "flatten.export", "flatten.train", "flatten.perceive",
            "flatten.calibrate", "flatten.bench", "flatten.record"} <= named


class Reached(Exception):
    """The command got past its checks to its first piece of work."""


def stop(*args, **kwargs):
    raise Reached


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A folder to run the README's commands in, with what they read: a checkpoint's
    config.json where a command names one, the example image, empty folders for sweeps."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def substitute(argv: list[str], where: Path) -> list[str]:
    """The README's placeholders (IMAGE, DIR, PATH, FILE) as real paths under `where`, and
    what the command reads made there: a checkpoint's config.json, a folder of trials."""
    from flatten.learning.model import NetConfig

    image = REPO / "data" / "examples" / "wrinkled_cloth.jpg"
    out = []
    for arg in argv:
        arg = arg.replace("IMAGE", str(image))
        arg = re.sub(r"\bDIR\b", str(where / "dir"), arg)
        key, eq, value = arg.partition("=")
        if eq and key == "method.params.checkpoint":
            (where / value).mkdir(parents=True, exist_ok=True)
            (where / value / "config.json").write_text(json.dumps({"net": NetConfig().as_dict()}))
        if eq and key == "method.params.source" and value == "PATH":
            arg = f"{key}={where / 'actions.json'}"
            (where / "actions.json").write_text(json.dumps([{"pixel": [360, 300], "direction": [1, 0]}]))
        out.append(arg)
    (where / "dir").mkdir(exist_ok=True)
    return out


def make_positionals(entry: str, argv: list[str], where: Path) -> None:
    """The folders and files a command's positional arguments name (the outputs of the
    README's earlier commands), made empty: their contents are the work, not the arguments."""
    for arg in argv:
        if "=" in arg or arg.startswith("-") or (entry == "flatten.bench" and arg == argv[0]):
            continue
        path = where / arg if not Path(arg).is_absolute() else Path(arg)
        if path.exists():
            continue
        if path.suffix:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"")
        else:
            path.mkdir(parents=True)


@pytest.mark.parametrize("line,entry,argv", COMMANDS, ids=[f"README.md:{n}" for n, _, _ in COMMANDS])
def test_a_readme_command_passes_its_checks(line, entry, argv, workdir, monkeypatch):
    argv = substitute(argv, workdir)
    if entry == "flatten.run":
        if "-m" in argv or "--multirun" in argv:
            from flatten.cli.run import prevalidate

            prevalidate(argv)  # a UsageError fails the test with its one line
            return
        done = subprocess.run([sys.executable, "-m", "flatten.run", *argv, "--cfg", "job"], cwd=workdir,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        return
    make_positionals(entry, argv, workdir)
    import flatten.backends

    monkeypatch.setattr(flatten.backends, "make_workcell", stop)
    monkeypatch.setattr(flatten.backends, "bench_backend", stop)
    if entry == "flatten.perceive":
        from flatten.cli import perceive
        from flatten.policies.registry import check_policy

        def checked(name, **params):
            check_policy(name, params)
            raise Reached

        monkeypatch.setattr(perceive, "make_policy", checked)
        with pytest.raises(Reached):
            perceive.main(argv)
    elif entry == "flatten.calibrate":
        from flatten.cli import calibrate

        with pytest.raises(Reached):
            calibrate.main(argv)
    elif entry == "flatten.bench":
        import flatten.benchmarks.perception
        import flatten.job
        from flatten.cli import bench

        monkeypatch.setattr(bench, "pin_to_one_core", lambda: None)  # not this test process
        monkeypatch.setattr(flatten.benchmarks.perception, "bench_perception", stop)
        monkeypatch.setattr(flatten.job, "run_job", stop)
        with pytest.raises(Reached):
            next(iter(bench.main(argv)))
    elif entry == "flatten.report":
        from flatten.cli import report

        monkeypatch.setattr(report, "write_report", stop)
        with pytest.raises(Reached):
            report.main(argv)
    elif entry == "flatten.export":
        from flatten.cli import export

        monkeypatch.setattr(export, "find_logs", stop)
        with pytest.raises(Reached):
            export.main(argv)
    elif entry == "flatten.train":
        from flatten.cli import train

        train.parse(argv)  # its own checks; then it reads the datasets (the work)
    elif entry == "flatten.record":
        from flatten.cli import record

        monkeypatch.setattr(record, "read_mcap", stop)
        with pytest.raises(Reached):
            next(iter(record.main(argv)))
    else:
        pytest.fail(f"README.md:{line}: {entry} is not an entry point this test knows")


def test_the_python_of_docs_perception_runs_on_the_example_image():
    """docs/perception.md's snippet, with `rgb` the example image (its imports are the API's)."""
    import cv2

    text = (REPO / "docs" / "perception.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    rgb = cv2.imread(str(REPO / "data" / "examples" / "wrinkled_cloth.jpg"))[..., ::-1].copy()
    for block in blocks:
        exec(compile(block, "docs/perception.md", "exec"), {"rgb": rgb})
