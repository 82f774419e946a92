"""method=human: the local page (driven with Playwright on Debian's chromium), its token,
the conversion of clicks to image pixels, the timeout, and one SAPIEN trial end to end
(replayed with method=replay)."""

from __future__ import annotations

import json
import math
import os
import queue
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from backends.synthetic.workcell import SyntheticWorkcell
from flatten.perception.segmentation import SegmentParams
from flatten.policies.base import Observation, TrialStop
from flatten.policies.human import HumanPolicy
from flatten.policies.registry import make_policy
from flatten.procedure import run_trial
from flatten.synthetic import example_scene, render
from flatten.trial import ProtocolParams

CHROMIUM = Path("/usr/bin/chromium")
needs_browser = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed (scripts/setup.sh)")
# Small, fast SAPIEN trials (as in test_record.py).
FAST = ["protocol=quick", "operator=gentle", "trial=0", "backend.solver.resolution=20", "backend.scene.width=360",
        "backend.scene.height=360", "record.rerun=false", "strip=false"]


@pytest.fixture(scope="module")
def scene():
    return render(example_scene(), np.random.default_rng(0))


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed (scripts/setup.sh)")
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True)
        yield b
        b.close()


class Acting:
    """`policy.act` in a thread, as the procedure calls it."""

    def __init__(self, policy: HumanPolicy, obs: Observation) -> None:
        self.result: object = None
        self.thread = threading.Thread(target=self._run, args=(policy, obs))
        self.thread.start()

    def _run(self, policy: HumanPolicy, obs: Observation) -> None:
        try:
            self.result = policy.act(obs, np.random.default_rng(0))
        except Exception as err:  # noqa: BLE001 (handed to the test)
            self.result = err

    def join(self, timeout: float = 20.0):
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "act did not return"
        return self.result


@pytest.fixture
def human():
    policy = HumanPolicy(timeout_s=30)
    policy.begin_trial(None)
    yield policy
    policy.end_trial()


def open_page(browser, url: str, step: int = 1, viewport=(620, 520)):
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.goto(url)
    page.wait_for_selector(f'#frame[data-loaded="{step}"]', timeout=120_000)
    return page


def to_image(page, css: tuple[float, float]) -> tuple[float, float]:
    """The image pixel under a click at `css` (CSS pixels from the image's corner)."""
    box = page.locator("#frame").bounding_box()
    w, h = page.eval_on_selector("#frame", "e => [e.naturalWidth, e.naturalHeight]")
    return css[0] * w / box["width"], css[1] * h / box["height"]


def click(page, css: tuple[float, float]) -> None:
    page.locator("#frame").click(position={"x": css[0], "y": css[1]})


def angle_deg(a, b) -> float:
    return math.degrees(abs(math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])))


def get(url: str, data: bytes | None = None) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, data=data), timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


@needs_browser
def test_before_the_first_image_the_page_says_what_the_run_is_doing(browser, human):
    page = browser.new_page(viewport={"width": 620, "height": 520})
    page.goto(human.url)
    page.wait_for_function("document.getElementById('status').textContent.includes('wrinkling')", timeout=30_000)
    assert "laying the cloth flat and wrinkling it" in page.inner_text("#status")
    assert not page.is_visible("#frame")  # no broken-image box while there is no image yet
    page.close()


@needs_browser
def test_two_clicks_and_confirm_give_the_action_in_image_pixels(browser, human, scene):
    acting = Acting(human, Observation(rgb=scene.rgb, mask=scene.mask))
    page = open_page(browser, human.url)
    box = page.locator("#frame").bounding_box()
    w, h = page.eval_on_selector("#frame", "e => [e.naturalWidth, e.naturalHeight]")
    assert (w, h) == (720, 720) and box["width"] < 600  # shown scaled down: the conversion matters
    assert page.inner_text("#step") == "1"
    assert page.is_disabled("#confirm") and page.is_disabled("#undo")
    click(page, (50, 60))  # a first point, taken back
    assert page.is_enabled("#undo") and page.is_disabled("#confirm")
    page.click("#undo")
    assert page.is_disabled("#undo")
    assert page.get_attribute("#point", "visibility") == "hidden"
    first, second = (150.0, 170.0), (260.0, 95.0)
    click(page, first)
    assert "direction" in page.inner_text("#status") or "drag" in page.inner_text("#status")
    click(page, second)
    assert page.get_attribute("#arrow", "visibility") == "visible"
    assert page.is_enabled("#confirm")
    page.check("#overlay")  # the proposed method's wrinkle map, same pixels
    page.wait_for_selector('#frame[data-loaded="1"]')
    assert "/overlay.jpg" in page.get_attribute("#frame", "src")
    page.click("#confirm")
    action = acting.join()
    expected, target = to_image(page, first), to_image(page, second)
    assert abs(action.pixel[0] - expected[0]) <= 1 and abs(action.pixel[1] - expected[1]) <= 1, (action.pixel, expected)
    want = np.subtract(target, expected)
    assert angle_deg(action.direction, want / np.hypot(*want)) < 1.0
    assert math.isclose(np.hypot(*action.direction), 1.0)
    assert action.info["source"] == "human"
    page.wait_for_function("document.querySelector('#status').textContent.includes('moving')")
    assert page.is_disabled("#confirm")
    page.close()


@needs_browser
def test_both_clicks_on_one_pixel_are_refused_with_a_message(browser, human, scene):
    acting = Acting(human, Observation(rgb=scene.rgb))
    page = open_page(browser, human.url)
    click(page, (200, 200))
    click(page, (200, 200))
    page.click("#confirm")
    page.wait_for_selector("#status.error")
    assert "same pixel" in page.inner_text("#status")
    assert acting.thread.is_alive()  # still waiting for a decision
    page.click("#undo")
    click(page, (200, 120))
    page.click("#confirm")
    action = acting.join()
    assert action.direction[1] < -0.99  # straight up the image
    page.close()


def test_server_refuses_requests_without_the_token_and_checks_decisions(human, scene):
    base = human.url.split("?")[0]
    token = human.url.split("token=")[1]
    for path in ("", "state", "image.jpg", "overlay.jpg"):
        assert get(base + path)[0] == 403
        assert get(f"{base}{path}?token=wrong")[0] == 403
        assert get(f"{base}{path}?token={token[:-1]}")[0] == 403
    assert get(f"{base}decision?token=nope", data=b'{"step": 1}')[0] == 403
    status, body = get(human.url)
    assert status == 200 and b'id="frame"' in body
    assert json.loads(get(f"{base}state?token={token}")[1])["step"] == 0
    acting = Acting(human, Observation(rgb=scene.rgb))
    state = json.loads(get(f"{base}state?token={token}&since=0")[1])  # long-poll: returns on the new step
    assert state["step"] == 1 and state["waiting"] and (state["width"], state["height"]) == (720, 720)
    status, jpeg = get(f"{base}image.jpg?token={token}")
    assert status == 200 and jpeg[:2] == b"\xff\xd8"
    decision = f"{base}decision?token={token}"
    for body, code, message in [
        ({"step": 1, "pixel": [10, 10], "toward": [10, 10]}, 400, "same pixel"),
        ({"step": 1, "pixel": [900, 10], "toward": [10, 10]}, 400, "outside"),
        ({"step": 2, "pixel": [10, 10], "toward": [20, 10]}, 409, "not waiting"),
        ({"step": 1, "pixel": "x"}, 400, "image pixels"),
    ]:
        status, answer = get(decision, json.dumps(body).encode())
        assert status == code and message in json.loads(answer)["message"], (body, answer)
    assert get(decision, json.dumps({"step": 1, "pixel": [300, 400], "toward": [300, 460]}).encode())[0] == 200
    action = acting.join()
    assert action.pixel == (300.0, 400.0) and action.direction == (0.0, 1.0)
    assert get(decision, json.dumps({"step": 1, "pixel": [300, 400], "toward": [300, 460]}).encode())[0] == 409


def test_no_decision_in_time_is_a_timeout_and_end_trial_frees_everything(scene, capfd):
    before = set(threading.enumerate())
    policy = HumanPolicy(timeout_s=1)
    t0 = time.perf_counter()
    with pytest.raises(TrialStop) as stop:
        policy.act(Observation(rgb=scene.rgb), np.random.default_rng(0))  # starts the page lazily
    assert 0.9 < time.perf_counter() - t0 < 5
    assert stop.value.kind == "timeout" and str(stop.value) == "no decision from the operator within 1 s"
    url = policy.url
    assert capfd.readouterr().err.count(url) == 1  # the URL, printed once
    base, token = url.split("?")[0], url.split("token=")[1]
    port = int(base.rsplit(":", 1)[1].strip("/"))
    version = json.loads(get(f"{base}state?token={token}")[1])["version"]
    polled: queue.Queue = queue.Queue()
    poller = threading.Thread(target=lambda: polled.put(get(f"{base}state?token={token}&since={version}")))
    poller.start()
    time.sleep(0.3)  # the long-poll is held open ...
    t0 = time.perf_counter()
    policy.end_trial()  # ... and answered at once when the trial ends
    assert time.perf_counter() - t0 < 3
    poller.join(5)
    status, body = polled.get_nowait()
    assert status == 200 and json.loads(body)["closed"]
    assert policy.url is None
    assert set(threading.enumerate()) <= before  # no thread left running
    again = HumanPolicy(port=port)  # the port is free again
    again.begin_trial(None)
    assert f":{port}/" in again.url
    again.end_trial()
    policy.end_trial()  # twice is harmless


def test_a_timeout_through_run_trial_keeps_the_earlier_steps():
    policy = HumanPolicy(timeout_s=1.5)
    decided = threading.Event()

    def operator() -> None:  # plays the page for step 1, then leaves
        while policy.url is None:
            time.sleep(0.02)
        base, token = policy.url.split("?")[0], policy.url.split("token=")[1]
        state = json.loads(get(f"{base}state?token={token}")[1])
        while state["step"] != 1 or not state["waiting"]:
            state = json.loads(get(f"{base}state?token={token}&since={state['version']}")[1])
        get(f"{base}decision?token={token}", json.dumps({"step": 1, "pixel": [120, 120], "toward": [160, 90]}).encode())
        decided.set()

    helper = threading.Thread(target=operator)
    helper.start()
    result = run_trial(SyntheticWorkcell(), policy, ProtocolParams(max_steps=5, flat_threshold=0.999), SegmentParams(),
                       np.random.default_rng(3))
    helper.join(5)
    assert decided.is_set()
    assert result.stop_reason == "timeout: no decision from the operator within 1.5 s"
    assert result.steps == 1 and len(result.coverage) == 2
    assert result.actions[0].pixel == [120.0, 120.0] and result.actions[0].direction_px == [0.8, -0.6]
    assert policy.url is None  # end_trial ran


def test_bad_parameters_are_one_line_errors(tmp_path):
    for params, message in [
        ({"port": -1}, "method.params.port must be an integer in [0, 65535]"),
        ({"port": 70000}, "method.params.port"),
        ({"port": True}, "method.params.port"),
        ({"timeout_s": 0}, "method.params.timeout_s must be a positive number"),
        ({"timeout_s": float("nan")}, "method.params.timeout_s"),
        ({"host": "0.0.0.0"}, "allow_remote=true"),
        ({"host": "robot-lab.example"}, "allow_remote=true"),
        ({"allow_remote": "yes"}, "method.params.allow_remote must be true or false"),
    ]:
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(".", r"\.")) as err:
            make_policy("human", **params)
        assert "\n" not in str(err.value)
    for host in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        assert make_policy("human", host=host).url is None  # nothing is served before a trial
    assert make_policy("human", host="0.0.0.0", allow_remote=True).url is None
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    done = subprocess.run([sys.executable, "-m", "flatten.run", "method=human", "method.params.port=-1"], check=False,
                          cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: method.params.port must be an integer in [0, 65535] (0: a free one), got -1"]
    assert not (tmp_path / "outputs").exists()


def test_a_port_in_use_is_a_one_line_error(scene):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        policy = HumanPolicy(port=s.getsockname()[1])
        with pytest.raises(ValueError, match="cannot serve its page on 127.0.0.1") as err:
            policy.begin_trial(None)
        assert "\n" not in str(err.value) and policy.url is None


# --- end to end: python -m flatten.run method=human on SAPIEN, then its replay ---------------------------------
@pytest.fixture(scope="module")
def human_trial(browser, tmp_path_factory):
    """Step 1 confirmed through the page, step 2 left to time out."""
    out = tmp_path_factory.mktemp("human") / "run"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "flatten.run", "backend=sapien", "method=human", *FAST,
                             "method.params.timeout_s=10", "protocol.flat_threshold=1.0", f"hydra.run.dir={out}"],
                            cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in proc.stderr], daemon=True).start()
    said: list[str] = []  # the run's stderr, for a failure's message
    try:
        url, deadline = None, time.monotonic() + 180
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                said.append(lines.get(timeout=1))
            except queue.Empty:
                continue
            if "method=human: open http" in said[-1]:
                url = said[-1].split("open ")[1].split()[0]
        assert url is not None, f"no URL printed: {''.join(said)[-2000:]}"
        page = open_page(browser, url, viewport=(500, 460))  # waits for the sim to reach step 1
        # on the cloth's upper right, dragged towards its middle: a push that cannot flatten it
        first, second = (250.0, 130.0), (200.0, 180.0)
        click(page, first)
        click(page, second)
        clicked = to_image(page, first), to_image(page, second)
        page.click("#confirm")
        page.wait_for_function("document.querySelector('#status').textContent.includes('moving')", timeout=5000)
        proc.wait(timeout=240)  # step 2: nobody clicks
        stdout = proc.stdout.read()  # one summary line: it cannot fill the pipe
        while not lines.empty():
            said.append(lines.get())
        page.wait_for_function("document.querySelector('#step').textContent === '2'", timeout=5000)
        page.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, "".join(said)[-2000:]
    assert proc.returncode == 0
    return out, json.loads(stdout.strip().splitlines()[-1]), clicked


@needs_browser
def test_end_to_end_a_person_confirms_step_1_and_step_2_times_out(human_trial):
    out, summary, (first, second) = human_trial
    saved = json.loads((out / "results.json").read_text())
    assert summary["stop_reason"] == saved["stop_reason"] == "timeout: no decision from the operator within 10 s"
    assert saved["method"] == "human" and saved["steps"] == 1 and len(saved["coverage"]) == 2
    (action,) = saved["actions"]
    assert np.allclose(action["pixel"], first, atol=1.0)
    want = np.subtract(second, first)
    assert angle_deg(action["direction_px"], want / np.hypot(*want)) < 1.0
    from flatten.record import read_mcap

    (logged,) = read_mcap(out / "trial.mcap").topic("/trial/action")
    assert logged["info"]["source"] == "human"


@needs_browser
def test_end_to_end_the_human_trial_replays_exactly(human_trial, tmp_path):
    out, _, _ = human_trial
    env = dict(os.environ, PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "flatten.run", "backend=sapien", "method=replay", *FAST,
                           f"method.params.source={out / 'results.json'}", "protocol.flat_threshold=1.0", "record.mcap=false",
                           f"hydra.run.dir={tmp_path}"], check=False, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    original = json.loads((out / "results.json").read_text())
    replayed = json.loads((tmp_path / "results.json").read_text())
    assert replayed["stop_reason"] == "replay_end: all 1 recorded actions replayed"
    for key in ("pixel", "direction_px", "start_base", "direction_base"):
        assert [a[key] for a in replayed["actions"]] == [a[key] for a in original["actions"]], key
    assert replayed["coverage"] == original["coverage"]
