"""A new user's first hour (issue 35): the run CLI keeps its word. Overrides are checked once
whatever their spelling; what it prints and draws tells the truth at a glance (steps.png,
trial.mp4); every entry point has a --help; a sweep ends with its table; a stopped trial
leaves whole files that say it is not complete. On the synthetic backend (no simulator)."""

from __future__ import annotations

import json
import os
import pty
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, synthetic_run

from flatten.progress import format_r
from flatten.record import decode_jpeg, read_mcap

SYNTHETIC = ["backend=synthetic", "method=random"]


def run(*args: str, timeout: float = 120, cwd: Path = REPO) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO), COLUMNS="120")  # (help fits its width)
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


def one_line(done: subprocess.CompletedProcess) -> str:
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


# --- 1. overrides checked once, whatever the spelling ---------------------------------------
@pytest.mark.parametrize("override", ["+protocl.max_steps=3", "protocl.max_steps=3"])
def test_a_misspelt_key_is_refused_with_or_without_plus_before_any_output(tmp_path, override):
    done = run("flatten.run", *SYNTHETIC, override, f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 2
    assert one_line(done) == "error: unknown key protocl.max_steps; did you mean protocol.max_steps?"
    assert not (tmp_path / "run").exists() and done.stdout == ""


def test_a_key_the_yaml_lacks_but_the_backend_takes_names_the_plus_fix(tmp_path):
    """backend.arm.observe_region_x (the README names it) is not in conf/backend/sapien.yaml:
    Hydra's 7 lines "Key ... is not in struct" and exit 1 become one line naming the fix."""
    done = run("flatten.run", "backend.arm.observe_region_x=[0.5,0.6]", f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 2
    assert one_line(done) == ("error: backend.arm.observe_region_x is not in conf/backend/sapien.yaml, so Hydra will "
                              "not set it: add it with +backend.arm.observe_region_x=[0.5,0.6]")
    fixed = run("flatten.run", "+backend.arm.observe_region_x=[0.5,0.6]", "--cfg", "job")
    assert fixed.returncode == 0, fixed.stderr
    assert "observe_region_x:\n    - 0.5\n    - 0.6" in fixed.stdout
    assert not (tmp_path / "run").exists()


def test_a_sweep_is_checked_for_each_choice_of_a_group_it_varies(tmp_path):
    done = run("flatten.run", "-m", "backend=sapien,synthetic", "backend.solver.resolution=20",
               f"hydra.sweep.dir={tmp_path / 'sweep'}")
    assert done.returncode == 2
    assert one_line(done).endswith("(in the sweep's jobs with backend=synthetic)")
    assert "unknown key backend.solver" in done.stderr and not (tmp_path / "sweep").exists()


@pytest.mark.parametrize("value, message", [
    ("9876", "a port alone? write record.rerun_connect=127.0.0.1:9876"),
    ("http://127.0.0.1:9876/proxy", "the scheme must be one of rerun://, rerun+http://, rerun+https://"),
    ("localhost:port", "record.rerun_connect must be host:port"),
])
def test_a_bad_rerun_connect_is_one_line_before_anything_runs(tmp_path, value, message):
    done = run("flatten.run", *SYNTHETIC, f"record.rerun_connect={value}", f"hydra.run.dir={tmp_path / 'run'}")
    assert done.returncode == 2 and message in one_line(done)
    assert not (tmp_path / "run").exists()


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_viewer_is_one_warning_and_the_trial_goes_on(tmp_path):
    port = closed_port()
    t0 = time.perf_counter()
    done = run("flatten.run", *SYNTHETIC, "protocol=quick", "verbose=false", f"record.rerun_connect=127.0.0.1:{port}",
               f"hydra.run.dir={tmp_path / 'run'}")
    wall = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr
    assert one_line(done).startswith(f"warning: no Rerun viewer at 127.0.0.1:{port} (")
    assert "ERROR" not in done.stderr and "\x1b[" not in done.stderr  # none of Rerun's own coloured lines
    assert wall < 5, wall  # no wait for a viewer at exit (Rerun's: 5 s)
    assert json.loads(done.stdout)["steps"] == 3 and (tmp_path / "run" / "trial.rrd").stat().st_size > 0


# --- 2. outputs that tell the truth at a glance ---------------------------------------------
@pytest.fixture
def strips(monkeypatch):
    """The StepStrip of every run_job, kept."""
    import flatten.job
    import flatten.record.pictures

    made = []

    class Kept(flatten.record.pictures.StepStrip):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(flatten.job, "StepStrip", Kept)
    return made


def tiles_of(image: np.ndarray, lengths: list[int]) -> list[np.ndarray]:
    width = image.shape[1]
    out, top = [], 0
    for n in lengths:
        height = round(width / n)
        for i in range(n):
            out.append(image[top: top + height, width * i // n: width * (i + 1) // n])
        top += height
    assert top == image.shape[0]
    return out


@pytest.mark.parametrize("overrides, lengths", [(("protocol=quick",), [5]),
                                                (("protocol.max_steps=20", "protocol.stop_at_flat=false"), [6, 6, 5, 5])])
def test_each_tile_is_the_image_decided_on_with_the_r_it_was_decided_at(tmp_path, strips, overrides, lengths):
    import cv2

    record = synthetic_run(tmp_path, "record.mcap=true", *overrides)
    r = record["relative_coverage"]
    labels = [label for _, label in strips[0].all_tiles()]
    assert labels[0].startswith("flat  C 0.")
    assert labels[1:-1] == [f"drag {k} at R {format_r(r[k - 1])}" + (" flat" if r[k - 1] > 0.99 else "")
                            for k in range(1, record["steps"] + 1)]
    assert labels[-1] == f"final R {format_r(r[-1])}" + (" flat" if r[-1] > 0.99 else "")
    image = cv2.imread(str(tmp_path / "steps.png"))[..., ::-1]
    assert image.shape[1] == max(lengths) * 360
    tiles = tiles_of(image, lengths)
    assert len(tiles) == 2 + record["steps"] and min(min(t.shape[:2]) for t in tiles) >= 360
    assert all((t == 255).all(axis=2).mean() < 0.5 for t in tiles)  # no empty (white) tile
    for t in tiles:  # the label: white text on a band darker than the light table
        band, below = t[4:24, 4:40], t[48:68, 4:40]
        assert np.median(band) < 0.6 * np.median(below) and band.max() > 200
    log = read_mcap(tmp_path / "trial.mcap")
    overlays = [decode_jpeg(m.data) for m in log.topic("/overlay/image")]
    captures = [decode_jpeg(m.data) for m in log.topic("/camera/image")]

    def distance(tile, rgb):
        body = tile[tile.shape[0] // 4: -4, 4: -4].astype(float)  # (below the label)
        ref = cv2.resize(rgb, tile.shape[1::-1], interpolation=cv2.INTER_LINEAR)[tile.shape[0] // 4: -4, 4: -4]
        return float(np.abs(body - ref).mean())

    for k in range(1, record["steps"] + 1):  # drag k's tile: its overlay, on the capture before it
        assert distance(tiles[k], overlays[k - 1]) < 4 < distance(tiles[k], captures[k + 1])
    assert distance(tiles[-1], captures[-1]) < 4  # the final towel


def test_the_trial_video_has_every_capture_with_the_decisions_drawn(tmp_path):
    import av

    record = synthetic_run(tmp_path, "record.mcap=true")
    with av.open(str(tmp_path / "trial.mp4")) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.pix_fmt, stream.average_rate) == ("h264", "yuv420p", 2)
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(frames) == 2 + record["steps"] == 1 + len(record["relative_coverage"])
    log = read_mcap(tmp_path / "trial.mcap")
    overlays = [decode_jpeg(m.data) for m in log.topic("/overlay/image")]
    captures = [decode_jpeg(m.data) for m in log.topic("/camera/image")]
    assert frames[0].shape == captures[0].shape

    def distance(a, b):
        return float(np.abs(a[60:].astype(float) - b[60:]).mean())  # (below the label)

    for k in range(1, record["steps"] + 1):  # capture k (0: flat) is the one drag k was decided on
        assert distance(frames[k], overlays[k - 1]) < distance(frames[k], captures[k])
    assert distance(frames[-1], captures[-1]) < 4
    synthetic_run(tmp_path / "none", "record.video=false")
    assert not (tmp_path / "none" / "trial.mp4").exists() and (tmp_path / "none" / "results.json").exists()


# --- 3. help, and the tables of a sweep ------------------------------------------------------
def test_run_help_is_ours_and_lists_what_a_trial_can_be(tmp_path):
    from flatten.backends import backend_specs
    from flatten.config import group_options

    done = run("flatten.run", "--help", cwd=tmp_path)
    assert done.returncode == 0 and done.stderr == ""
    text = done.stdout
    assert text.startswith("usage: python -m flatten.run") and "Powered by Hydra" not in text
    for group in ("method", "operator", "protocol", "cloth"):
        for option in group_options(group):
            assert f"\n  {option} " in text, (group, option)
    for name, spec in backend_specs().items():
        assert f"  {name}  " in text and spec.summary in text
    for key in ("trial=0", "protocol.max_steps=20", "record.rerun_connect=null", "record.video=true", "outputs:"):
        assert key in text
    assert len(text.splitlines()) < 100 and max(map(len, text.splitlines())) <= 120
    assert list(tmp_path.iterdir()) == []  # no outputs/ made
    assert run("flatten.run", "-h").stdout == text


@pytest.mark.parametrize("entry", ["report", "export", "train", "bench", "perceive", "calibrate", "record"])
def test_every_entry_point_prints_its_usage_on_help(entry):
    done = run(f"flatten.{entry}", "--help")
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert done.stdout.startswith(f"usage: python -m flatten.{entry}") and len(done.stdout.splitlines()) > 1


def read_pty(args: list[str]) -> tuple[int, str]:
    """Run `args` with stdout on a terminal (a pseudo-terminal); its exit code and output."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(args, cwd=REPO, stdout=slave, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, OMP_NUM_THREADS="1"))
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # (the terminal closed: the child is done)
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode().replace("\r\n", "\n")


def test_a_sweep_ends_with_its_table_and_the_report_prints_the_papers(tmp_path):
    sweep = tmp_path / "sweep"
    command = ["flatten.run", "-m", *SYNTHETIC[:1], "method=random,heuristic", "operator=gentle,heavy", "trial=0,1",
               "protocol=quick", "record.rerun=false", "record.mcap=false", "record.video=false", "strip=false",
               f"hydra.sweep.dir={sweep}"]
    done = run(*command, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    results = [json.loads(p.read_text()) for p in sorted(sweep.rglob("results.json"))]
    assert len(results) == 8
    table = [line for line in done.stdout.splitlines() if line.startswith("| ")]
    assert table, done.stdout[-2000:]
    assert table[0].split("|")[1:-1] == [" method    ", " operator ", " trials ", " flat ", " mean steps ",
                                         " final R (mean) "]
    for line in table[1:]:
        method, operator, trials, flat, steps, final = (c.strip() for c in line.split("|")[1:-1])
        mine = [r for r in results if (r["method"], r["operator"]) == (method, operator)]
        assert int(trials) == len(mine) == 2 and int(flat) == sum(r["success"] for r in mine)
        assert float(steps) == pytest.approx(np.mean([r["steps"] for r in mine]), abs=0.05)
        assert float(final) == pytest.approx(np.mean([r["relative_coverage"][-1] for r in mine]), abs=5e-5)
    assert len(table) == 1 + 4 and all(f"\n{line}\n" in (sweep / "summary.md").read_text() for line in table)
    assert (sweep / "summary.csv").read_text().splitlines()[0] == (
        "backend,protocol,method,operator,trials,flat,mean_steps,mean_final_R")
    again = run(*command, timeout=300)  # resumed: every job skipped, the table the same
    assert again.returncode == 0 and [line for line in again.stdout.splitlines() if line.startswith("| ")] == table
    code, shown = read_pty([sys.executable, "-m", "flatten.report", str(sweep), f"out={tmp_path / 'report'}"])
    assert code == 0
    lines = shown.splitlines()
    assert lines[0].startswith("| method "), shown
    assert lines[0].split("|")[1].strip() == "method" and "steps (easy)" in lines[0] and "steps (hard)" in lines[0]
    assert {line.split("|")[1].strip() for line in lines[2:4]} == {"random", "heuristic"}
    assert json.loads(lines[-1])["trials"] == 8
    piped = run("flatten.report", str(sweep), f"out={tmp_path / 'report'}")
    assert piped.returncode == 0 and json.loads(piped.stdout)["trials"] == 8  # a program reads one JSON line


# --- 4. nothing lost on a stop ----------------------------------------------------------------
@pytest.mark.parametrize("signum, code, reason", [(signal.SIGTERM, 143, "interrupted: SIGTERM"),
                                                   (signal.SIGINT, 130, "interrupted: Ctrl-C")])
@pytest.mark.parametrize("delay", [0.0, 0.03, 0.06, 0.09, 0.12])  # (spread over a step: a capture and its record)
def test_a_stopped_trial_writes_whole_files_that_say_it_is_not_complete(tmp_path, signum, code, reason, delay):
    from rerun.chunk import RrdReader

    from flatten.config import compose_config
    from flatten.job import finished_record

    out = tmp_path / "run"
    overrides = [*SYNTHETIC, "protocol.max_steps=200", "protocol.stop_at_flat=false"]
    proc = subprocess.Popen([sys.executable, "-m", "flatten.run", *overrides, f"hydra.run.dir={out}"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, OMP_NUM_THREADS="1"))
    try:
        for line in proc.stderr:
            if "step 4/200" in line:
                time.sleep(delay)
                proc.send_signal(signum)
                break
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith(f"interrupted ({reason.split(': ')[1]}) after ")
    record = json.loads((out / "results.json").read_text())
    assert (record["stop_reason"], record["complete"]) == (reason, False) and 4 <= record["steps"] < 200
    assert record["steps"] == len(record["actions"]) == len(record["relative_coverage"]) - 1  # no capture half-kept
    assert json.loads(stdout)["stop_reason"] == reason
    assert finished_record(out, compose_config(overrides)) is None  # the same command runs it again
    log = read_mcap(out / "trial.mcap")
    assert log.complete and log.problem is None and log.last_step == record["steps"]
    assert log.result["stop_reason"] == reason
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (Rerun warns of a file without its footer: one not closed)
        assert sum(1 for _ in RrdReader(str(out / "trial.rrd")).stream()) > 0
    import av

    with av.open(str(out / "trial.mp4")) as container:
        assert sum(1 for _ in container.decode(video=0)) == 1 + len(record["relative_coverage"])
    assert (out / "steps.png").stat().st_size > 0


def test_a_stop_signal_waits_until_a_recordings_write_is_done():
    """The recorder's writes hold SIGINT and SIGTERM (`uninterrupted`): the handler's
    KeyboardInterrupt comes after the write, never inside it (a half-written MCAP chunk)."""
    from flatten.stop_signals import uninterrupted

    def handler(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    done = []
    try:
        with pytest.raises(KeyboardInterrupt):
            with uninterrupted():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # (a handler not held would have run by now)
                done.append("the write")
        assert done == ["the write"] and signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, old)


@pytest.mark.parametrize("entry", ["run", "report"])
def test_help_to_a_reader_that_stops_early_is_no_error(entry):
    """`python -m flatten.X --help | head -1`: the reader has gone before the help is written
    (its pipe is closed here before the interpreter has started); no traceback, exit 0."""
    child = subprocess.Popen([sys.executable, "-m", f"flatten.{entry}", "--help"], cwd=REPO, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()
    err = child.stderr.read().decode()
    assert child.wait(timeout=120) == 0 and err == "", err
