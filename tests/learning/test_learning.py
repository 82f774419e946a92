"""Learning from demonstration: python -m flatten.train on datasets of flatten.export, and
method=learned acting from the checkpoint (tiny networks, a few steps, on the CPU)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from conftest import REPO  # noqa: E402

from backends.synthetic.workcell import SyntheticWorkcell  # noqa: E402
from flatten.cli import train  # noqa: E402
from flatten.export.episodes import Episode  # noqa: E402
from flatten.export.lerobot import write_lerobot  # noqa: E402
from flatten.export.robomimic import write_hdf5  # noqa: E402
from flatten.learning.data import load_samples  # noqa: E402
from flatten.learning.model import NetConfig, RotatedFCN, cell_centre, rotate, rotate_points, to_tensors  # noqa: E402
from flatten.learning.training import CLOTH_CELL, augment  # noqa: E402
from flatten.perception import center_of_mass  # noqa: E402
from flatten.perception.segmentation import SegmentParams, segment_cloth  # noqa: E402
from flatten.policies.base import Observation  # noqa: E402
from flatten.policies.registry import make_policy  # noqa: E402
from flatten.procedure import run_trial  # noqa: E402
from flatten.record import RecordConfig, Recorder, decode_jpeg, read_mcap  # noqa: E402
from flatten.trial import ProtocolParams  # noqa: E402

TINY = ["size=16", "directions=4", "width=4", "batch=4", "eval_every=2", "save_every=2"]


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # (a core is left to the other worker)
    yield
    torch.set_num_threads(before)


def disc_frame(rng: np.random.Generator, size: int = 64) -> tuple[np.ndarray, tuple[float, float, float],
                                                                  tuple[float, float], float]:
    """A cloth disc (centre u, v and radius) with a dark spot (u, v) towards angle phi from its centre."""
    vv, uu = np.mgrid[0:size, 0:size]
    cu, cv, r = rng.uniform(0.4 * size, 0.6 * size), rng.uniform(0.4 * size, 0.6 * size), rng.uniform(0.25, 0.32) * size
    phi = rng.uniform(0, 2 * np.pi)
    su, sv = cu + 0.6 * r * np.cos(phi), cv + 0.6 * r * np.sin(phi)
    rgb = np.where(((uu - cu) ** 2 + (vv - cv) ** 2 <= r * r)[..., None], (40, 90, 200), (150, 140, 120))
    rgb = np.where(((uu - su) ** 2 + (vv - sv) ** 2 <= 16)[..., None], (10, 20, 60), rgb).astype(np.float64)
    return np.clip(rgb + rng.normal(0, 2, rgb.shape), 0, 255).astype(np.uint8), (cu, cv, r), (su, sv), phi


def disc_episode(rng: np.random.Generator, n: int, size: int = 64, index: int = 0) -> Episode:
    """Frames of a cloth disc with a dark spot; the demonstrator presses the spot and drags
    away from the disc's centre, so the label follows from the image (and turns with it)."""
    images, actions = [], []
    for _ in range(n):
        rgb, _, (su, sv), phi = disc_frame(rng, size)
        images.append(rgb)
        actions.append([su, sv, 0, 0, 0, np.cos(phi), np.sin(phi), 1.0, 0.0, 0.0])
    return Episode(source=f"disc{index}", images=images, state=np.zeros((n, 9), np.float32),
                   action=np.array(actions, np.float32), reward=rng.uniform(0, 0.1, n).astype(np.float32),
                   meta={"backend": "synthetic", "method": "disc", "operator": "test", "trial": index, "seed": 0})


@pytest.fixture(scope="module")
def discs(tmp_path_factory):
    root = tmp_path_factory.mktemp("discs")
    rng = np.random.default_rng(0)
    episodes = [disc_episode(rng, 6, index=i) for i in range(5)]
    write_lerobot(episodes, root / "lerobot", fps=5)
    write_hdf5(episodes, root / "discs.hdf5")
    return root, episodes


def run_train(*args) -> dict:
    return train.main([str(a) for a in args])


def weights(out) -> dict:
    return torch.load(out / "model.pt", weights_only=True)["model"]


@pytest.fixture(scope="module")
def trained(discs, tmp_path_factory):
    root, _ = discs
    out = tmp_path_factory.mktemp("ckpt") / "net"
    summary = run_train(root / "lerobot", f"out={out}", "steps=4", *TINY)
    return out, summary


def test_training_writes_a_checkpoint_with_its_config_data_and_figures(trained, discs):
    out, summary = trained
    for name in ("config.json", "datasets.json", "model.pt", "last.pt", "curve.csv", "curve.png", "metrics.json",
                 "val/choices.png"):
        assert (out / name).is_file(), name
    config = json.loads((out / "config.json").read_text())
    assert config["net"] == {"size": 16, "directions": 4, "width": 4, "arch": "rotated-fcn-v1"}
    assert config["train"]["steps"] == 4 and config["provenance"]["versions"]
    seen = json.loads((out / "datasets.json").read_text())
    assert [d["path"] for d in seen["datasets"]] == [str(discs[0] / "lerobot")] and len(seen["datasets"][0]["id"]) == 16
    splits = [ep["split"] for ep in seen["episodes"]]
    assert len(splits) == 5 and splits.count("val") == 1  # whole episodes held out
    assert summary["step"] == 4 and summary["train_frames"] == 24 and summary["val_frames"] == 6
    curve = (out / "curve.csv").read_text().splitlines()
    assert curve[0].startswith("step,train_loss,val_loss") and len(curve) == 1 + 2


def test_lerobot_and_hdf5_give_the_same_samples(discs):
    root, episodes = discs
    a, b = load_samples([root / "lerobot"], 32), load_samples([root / "discs.hdf5"], 32)
    assert len(a) == len(b) == 30
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.directions, b.directions)
    np.testing.assert_array_equal(a.episode, b.episode)
    assert np.abs(a.images.astype(int) - b.images.astype(int)).mean() < 3  # (the video is lossy)
    # the press point in the network's frame is the demonstrated pixel: u = ((x + 1) * 64 - 1) / 2
    u, v = episodes[0].action[0, :2]
    np.testing.assert_allclose(((a.points[0] + 1) * 64 - 1) / 2, (u, v), atol=1e-4)


def test_rotations_and_flips_turn_the_action_with_the_image():
    size = 48
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.5, 0.5, (6, 2)).astype(np.float32)
    angles = rng.uniform(0, 2 * np.pi, 6)
    directions = np.stack([np.cos(angles), np.sin(angles)], 1).astype(np.float32)
    images = np.zeros((6, size, size, 3), np.uint8)
    cloth = np.zeros((6, size, size), np.uint8)
    for i, (p, d) in enumerate(zip(points, directions)):  # a red dot on the press, a green one along the drag
        for xy, ch in ((p, 0), (p + 0.3 * d, 1)):
            c, r = ((xy + 1) / 2 * size).astype(int)
            images[i, r - 1 : r + 2, c - 1 : c + 2, ch] = 255
    rgb, share = to_tensors(images, cloth)
    rgb2, _, p2, d2 = augment(rgb, share, points, directions, np.random.default_rng(5))
    assert not np.allclose(p2, points)
    for i in range(6):
        for xy, ch in ((p2[i], 0), (p2[i] + 0.3 * d2[i], 1)):
            img = rgb2[i, ch].numpy()
            r, c = np.unravel_index(img.argmax(), img.shape)
            found = np.array([(2 * c + 1) / size - 1, (2 * r + 1) / size - 1])
            assert np.hypot(*(found - xy)) < 2.5 * 2 / size, (i, ch)
    np.testing.assert_allclose(np.hypot(d2[:, 0], d2[:, 1]), 1, atol=1e-5)


def test_the_network_turns_its_scores_with_the_image():
    """Rotating the input by a quarter turn moves each score to the rotated cell and to the
    direction a quarter turn on (the image is rotated, not the kernels)."""
    cfg = NetConfig(size=16, directions=4, width=4)
    net = RotatedFCN(cfg)
    net.init_weights(torch.Generator().manual_seed(0))
    rgb = torch.rand(1, 3, 16, 16, generator=torch.Generator().manual_seed(1))
    cloth = torch.ones(1, 1, 16, 16)
    quarter = torch.tensor([np.pi / 2], dtype=torch.float32)
    with torch.no_grad():
        a = net(rgb, cloth)[0]
        b = net(rotate(rgb, quarter), cloth)[0]
    # direction k of the original is direction k+1 of the turned image, at the turned cell
    turned = rotate(a[None], quarter)[0].roll(1, 0)
    inner = (slice(None), slice(4, 12), slice(4, 12))  # (the corners meet the zero padding)
    torch.testing.assert_close(b[inner], turned[inner], atol=1e-4, rtol=1e-4)
    np.testing.assert_allclose(rotate_points(np.array([1.0, 0.0]), np.pi / 2), (0, 1), atol=1e-12)


def test_training_is_reproducible_and_resumes_where_it_stopped(trained, discs, tmp_path):
    out, _ = trained
    again = tmp_path / "again"
    run_train(discs[0] / "lerobot", f"out={again}", "steps=4", *TINY)
    for k, v in weights(out).items():
        assert torch.equal(v, weights(again)[k]), k
    half = tmp_path / "half"
    run_train(discs[0] / "lerobot", f"out={half}", "steps=2", *TINY)
    summary = run_train(discs[0] / "lerobot", f"out={half}", "steps=4")  # the stored settings, 2 more steps
    assert summary["step"] == 4
    for k, v in weights(out).items():
        assert torch.equal(v, weights(half)[k]), k
    assert (half / "curve.csv").read_text() == (out / "curve.csv").read_text()
    config = json.loads((half / "config.json").read_text())
    assert [r["from_step"] for r in config["resumed"]] == [2] and config["train"]["steps"] == 4
    before = {p.name: p.stat().st_mtime_ns for p in half.iterdir()}
    assert run_train(discs[0] / "lerobot", f"out={half}", "steps=4")["skipped"] == "complete"
    assert {p.name: p.stat().st_mtime_ns for p in half.iterdir()} == before  # a finished training is left as it is
    other = tmp_path / "other"
    run_train(discs[0] / "lerobot", f"out={other}", "steps=4", "seed=1", *TINY)
    assert not torch.equal(weights(out)["head.weight"], weights(other)["head.weight"])


def test_a_short_training_learns_the_demonstrator(discs, tmp_path):
    """Pressing a disc's spot and dragging away from its centre is learnt within 150 steps: the
    held-out press lands within a few pixels (a random cloth cell: ~25 px off), and the drag
    is the nearest of the 4 directions to the demonstrated one (22.5 deg off on average)."""
    out = tmp_path / "learn"
    summary = run_train(discs[0] / "lerobot", f"out={out}", "steps=150", "size=16", "directions=4", "width=6",
                        "batch=8", "eval_every=50", "save_every=150", "lr=0.003")
    assert summary["val_press_error_px"] < 0.2 * summary["val_random_press_error_px"], summary
    assert summary["val_direction_error_deg"] < 35, summary


def random_drag_episode(rng: np.random.Generator, n: int, size: int = 64, index: int = 0) -> Episode:
    """Random drags on disc frames, each with the change of R it "brought": 0.1 x cos(the drag's
    angle to the spot's outward direction) x a Gaussian of the press's distance to the spot
    (sigma a quarter of the image). The best drag presses the spot and drags outward."""
    images, actions, rewards = [], [], []
    for _ in range(n):
        rgb, (cu, cv, r), (su, sv), phi = disc_frame(rng, size)
        rho, a, theta = r * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi)
        u, v = cu + rho * np.cos(a), cv + rho * np.sin(a)
        images.append(rgb)
        actions.append([u, v, 0, 0, 0, np.cos(theta), np.sin(theta), 1.0, 0.0, 0.0])
        rewards.append(0.1 * np.exp(-(np.hypot(u - su, v - sv) / (0.25 * size)) ** 2) * np.cos(theta - phi))
    return Episode(source=f"random{index}", images=images, state=np.zeros((n, 9), np.float32),
                   action=np.array(actions, np.float32), reward=np.array(rewards, np.float32),
                   meta={"backend": "synthetic", "method": "random", "operator": "test", "trial": index, "seed": 0})


def test_a_value_training_on_random_drags_finds_the_best_drag(tmp_path):
    """objective=value regresses each drag's change of R, so random drags teach it too: after
    1000 steps on 200 random drags its predictions follow the held-out drags' changes
    (correlation > 0.6), and the greedy policy presses the spot (within 8 px of a 64 px image;
    a cloth cell drawn at random: ~20 px) and drags outward (within 45 deg on average; random:
    90). With behaviour cloning these random drags would teach nothing."""
    rng = np.random.default_rng(0)
    write_lerobot([random_drag_episode(rng, 20, index=i) for i in range(10)], tmp_path / "random", fps=5)
    out = tmp_path / "value"
    summary = run_train(tmp_path / "random", f"out={out}", "steps=1000", "size=16", "directions=4", "width=6",
                        "batch=8", "eval_every=250", "save_every=1000", "lr=0.003", "objective=value")
    assert summary["val_value_corr"] > 0.6, summary
    assert (out / "curve.csv").read_text().splitlines()[0] == "step,train_loss,val_loss,val_value_corr"
    policy = make_policy("learned", checkpoint=str(out))
    test = np.random.default_rng(99)
    press, angle = [], []
    for _ in range(20):
        rgb, _, spot, phi = disc_frame(test)
        a = policy.act(Observation(rgb=rgb, mask=segment_cloth(rgb, SegmentParams())), np.random.default_rng(0))
        press.append(np.hypot(*np.subtract(a.pixel, spot)))
        angle.append(abs(np.degrees(np.angle(np.exp(1j * (np.arctan2(a.direction[1], a.direction[0]) - phi))))))
        assert np.isfinite(a.info["predicted_change"]) and "probability" not in a.info
    print(f"\nvalue training: correlation {summary['val_value_corr']:.2f}; greedy press {np.mean(press):.1f} px from the "
          f"spot, drag {np.mean(angle):.0f} deg from outward")
    assert np.mean(press) < 8 and np.mean(angle) < 45


def test_value_training_learns_the_change_of_r_it_is_told(tmp_path):
    """reward=cloth regresses each frame's next.cloth_reward (the whole cloth's change of R, which
    an export of simulated trials carries) where reward=camera regresses next.reward, from either
    format; the run's config keeps which, resuming with the other is refused, and so is
    reward=cloth on a dataset without the column (a real cell's), in one line."""
    rng = np.random.default_rng(3)
    episodes = [disc_episode(rng, 4, index=i) for i in range(3)]
    for ep in episodes:
        ep.cloth_reward = rng.uniform(-0.1, 0.1, len(ep)).astype(np.float32)
    write_lerobot(episodes, tmp_path / "lerobot", fps=5)
    write_hdf5(episodes, tmp_path / "demos.hdf5")
    for path in (tmp_path / "lerobot", tmp_path / "demos.hdf5"):
        np.testing.assert_allclose(load_samples([path], 16).rewards, np.concatenate([ep.reward for ep in episodes]),
                                   atol=1e-6)
        np.testing.assert_allclose(load_samples([path], 16, reward="cloth").rewards,
                                   np.concatenate([ep.cloth_reward for ep in episodes]), atol=1e-6)
    out = tmp_path / "value"
    run_train(tmp_path / "lerobot", f"out={out}", "steps=2", *TINY, "objective=value", "reward=cloth")
    assert json.loads((out / "config.json").read_text())["train"]["reward"] == "cloth"
    with pytest.raises(ValueError, match="was trained with reward=cloth, not camera"):
        run_train(tmp_path / "lerobot", f"out={out}", "steps=4", *TINY, "objective=value", "reward=camera")
    with pytest.raises(ValueError, match="^reward must be one of camera, cloth, got 'q'$"):
        run_train(tmp_path / "lerobot", f"out={tmp_path / 'q'}", *TINY, "objective=value", "reward=q")
    write_lerobot([disc_episode(rng, 4, index=9)], tmp_path / "camera_only", fps=5)
    with pytest.raises(ValueError, match="^4 of 4 frames have no next.cloth_reward .*reward=cloth learns from.*real cell"):
        run_train(tmp_path / "camera_only", f"out={tmp_path / 'w'}", *TINY, "objective=value", "reward=cloth")


def test_the_learned_policy_acts_on_an_image_and_skips_refused_points(trained):
    out, _ = trained
    cell = SyntheticWorkcell(size=240, seed=0)
    cell.operator_steps.make_wrinkles(np.random.default_rng(0))
    rgb = cell.observe().rgb
    mask = segment_cloth(rgb, SegmentParams())
    policy = make_policy("learned", checkpoint=str(out))
    a = policy.act(Observation(rgb=rgb, mask=mask), np.random.default_rng(0))
    u, v = (int(round(x)) for x in a.pixel)
    assert mask[v, u]
    assert any(np.allclose(a.direction, (np.cos(t), np.sin(t)), atol=1e-9) for t in np.arange(4) * np.pi / 2)
    score = a.info["score_map"]
    assert score.shape == rgb.shape[:2] and 0.99 < score.max() <= 1.0 + 1e-6
    b = policy.act(Observation(rgb=rgb, mask=mask, refused=(a.pixel,)), np.random.default_rng(0))
    assert b.info["fallback"] is None
    assert np.hypot(*np.subtract(b.pixel, a.pixel)) >= 3 * 240 / 16  # (cells near a refused point are out too)
    assert policy.act(Observation(rgb=rgb, mask=mask), np.random.default_rng(7)).pixel == a.pixel  # deterministic


def test_the_learned_policy_drags_away_from_the_cloths_centre_unless_told_otherwise(trained):
    """Its data drag outward (the random baseline's straight out from the centre of mass, most of
    the oracle's), so by default only directions less than 90 deg from straight out are open to
    it: a network that scores an inward drag from a cell right of the centre highest is
    overruled; within 45 deg the drag is nearer straight out still; with max_angle_deg=180 that
    inward drag is what it makes."""
    out, _ = trained
    cell = SyntheticWorkcell(size=240, seed=0)
    cell.operator_steps.make_wrinkles(np.random.default_rng(0))
    rgb = cell.observe().rgb
    mask = segment_cloth(rgb, SegmentParams())
    com = np.asarray(center_of_mass(mask))
    for max_angle in (90, 45, 180):
        policy = make_policy("learned", checkpoint=str(out), max_angle_deg=max_angle)
        logits, cloth, frame = policy.scores(rgb, mask)
        k, size, _ = logits.shape
        centres = frame.to_pixel(cell_centre(*np.meshgrid(np.arange(size), np.arange(size), indexing="ij"), size))
        right = (cloth >= CLOTH_CELL) & (centres[..., 0] > com[0] + 20)
        r, c = (int(i[0]) for i in np.nonzero(right))
        rigged = np.zeros_like(logits)
        rigged[k // 2, r, c] = 10.0  # direction k/2: theta = pi, towards -u, back over the centre
        policy.scores = lambda *_, fixed=(rigged, cloth, frame): fixed
        a = policy.act(Observation(rgb=rgb, mask=mask), np.random.default_rng(0))
        away = np.subtract(a.pixel, com)
        angle = np.degrees(np.arccos(np.clip(np.dot(a.direction, away) / np.linalg.norm(away), -1, 1)))
        print(f"max_angle_deg={max_angle}: pressed at {a.pixel}, direction {a.direction}, centre {com.round(1)}: "
              f"{angle:.0f} deg from straight out")
        if max_angle < 180:
            assert angle < max_angle
        else:
            assert angle > 90 and np.allclose(a.direction, (-1.0, 0.0), atol=1e-9)
    for bad in ("wide", 0, 181):
        with pytest.raises(ValueError, match=rf"^method.params.max_angle_deg must be a number in \(0, 180\], got {bad!r}$"):
            make_policy("learned", checkpoint=str(out), max_angle_deg=bad)


def test_a_trial_with_the_learned_policy_records_its_score_overlay(trained, tmp_path):
    out, _ = trained
    cell = SyntheticWorkcell(size=240, seed=1)
    policy = make_policy("learned", checkpoint=str(out))
    meta = {"backend": "synthetic", "method": "learned", "operator": "test", "trial": 0, "seed": 1}
    with Recorder(tmp_path, RecordConfig(rerun=False), workcell=cell, meta=meta, resolved_config={},
                  drag_distance_m=0.08) as rec:
        result = run_trial(cell, policy, ProtocolParams(max_steps=2, flat_threshold=0.999), SegmentParams(),
                           np.random.default_rng(1), rec)
        rec.close(result.as_dict())
    assert result.steps == 2
    log = read_mcap(tmp_path / "trial.mcap")
    overlays = log.topic("/overlay/image")
    actions = log.topic("/trial/action")
    assert len(overlays) == 2 and actions[0]["info"]["direction_bin"] in range(4)
    image = log.topic("/camera/image")[actions[0]["decided_on_frame"]]
    drawn, plain = decode_jpeg(overlays[0].data).astype(int), decode_jpeg(image.data).astype(int)
    mask = segment_cloth(decode_jpeg(image.data), SegmentParams())
    # the heatmap covers the cloth (the outline and the arrow alone change a few % of it)
    changed = np.abs(drawn - plain).max(-1) > 30
    assert changed[mask].mean() > 0.5 and changed[~mask].mean() < 0.1


def cli(module: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=REPO, capture_output=True, text=True,
                          timeout=120)


def test_perceive_runs_the_learned_policy_on_a_photograph(trained, tmp_path):
    out, _ = trained
    done = cli("flatten.perceive", "data/examples/wrinkled_cloth.jpg", "method=learned",
               f"method.params.checkpoint={out}", f"out={tmp_path / 'o.png'}")
    assert done.returncode == 0, done.stderr
    line = json.loads(done.stdout)
    assert line["method"] == "learned" and (tmp_path / "o.png").is_file()
    done = cli("flatten.perceive", "data/examples/wrinkled_cloth.jpg", "method=learned")
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        "error: method.params.checkpoint is required: the out= directory of python -m flatten.train"]


def test_bad_inputs_are_one_line(trained, discs, tmp_path):
    out, _ = trained
    done = cli("flatten.train", tmp_path / "nowhere", f"out={tmp_path / 'x'}")
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        f"error: dataset {tmp_path / 'nowhere'} not found; "
        "give a LeRobot directory or an HDF5 file from python -m flatten.export"]
    (tmp_path / "empty").mkdir()
    done = cli("flatten.train", tmp_path / "empty", f"out={tmp_path / 'x'}")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "no meta/info.json" in done.stderr
    import h5py

    with h5py.File(tmp_path / "none.hdf5", "w") as f:
        f.create_group("data")
    with pytest.raises(ValueError, match="holds no demonstration"):
        run_train(tmp_path / "none.hdf5", f"out={tmp_path / 'y'}")
    # a checkpoint of another architecture, or whose weights do not fit its config
    other = tmp_path / "other"
    other.mkdir()
    config = json.loads((out / "config.json").read_text())
    (other / "config.json").write_text(json.dumps(config | {"net": config["net"] | {"arch": "mlp-v0"}}))
    with pytest.raises(ValueError, match="^method.params.checkpoint: .* architecture 'mlp-v0'; this version reads"):
        make_policy("learned", checkpoint=str(other))
    (other / "config.json").write_text(json.dumps(config | {"net": config["net"] | {"width": 8}}))
    (other / "model.pt").write_bytes((out / "model.pt").read_bytes())
    with pytest.raises(ValueError, match="weights do not fit"):
        make_policy("learned", checkpoint=str(other))
    with pytest.raises(ValueError, match="holds a training of another network"):
        run_train(discs[0] / "lerobot", f"out={out}", "steps=6", "size=32")
    with pytest.raises(ValueError, match="was trained with objective=bc, not value"):
        run_train(discs[0] / "lerobot", f"out={out}", "steps=6", "objective=value")
    with pytest.raises(ValueError, match="^objective must be one of bc, value, got 'q'$"):
        run_train(discs[0] / "lerobot", f"out={tmp_path / 'q'}", "objective=q")
    unmeasured = tmp_path / "no_rewards.hdf5"
    unmeasured.write_bytes((discs[0] / "discs.hdf5").read_bytes())
    with h5py.File(unmeasured, "a") as f:
        for demo in f["data"].values():
            del demo["rewards"]
    with pytest.raises(ValueError, match="^30 of 30 frames have no next.reward .*reward=camera learns from"):
        run_train(unmeasured, f"out={tmp_path / 'v'}", "objective=value")
    done = cli("flatten.run", "backend=sapien", "method=learned", f"method.params.checkpoint={tmp_path / 'missing'}")
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        f"error: method.params.checkpoint: {tmp_path / 'missing'}: not found; give the out= directory of python -m flatten.train"]


def test_one_run_builds_its_method_once_and_reads_the_checkpoint_once(trained, tmp_path, monkeypatch):
    """`python -m flatten.run method=learned` checks the method's parameters before Hydra makes
    a directory and again in the job, but builds the policy, and so reads its weights, once."""
    import flatten.cli.run
    import flatten.learning.checkpoint as checkpoint
    from flatten.policies.learned import LearnedPolicy

    out, _ = trained
    counts = {"built": 0, "loaded": 0}
    build, load = LearnedPolicy.__post_init__, checkpoint.load_network

    def counted_build(self):
        counts["built"] += 1
        build(self)

    def counted_load(path):
        counts["loaded"] += 1
        return load(path)

    monkeypatch.setattr(LearnedPolicy, "__post_init__", counted_build)
    monkeypatch.setattr(checkpoint, "load_network", counted_load)
    monkeypatch.setattr(sys, "argv", ["flatten.run", "backend=synthetic", "method=learned",
                                      f"method.params.checkpoint={out}", "protocol=quick", "record.rerun=false",
                                      f"hydra.run.dir={tmp_path}"])
    flatten.cli.run.main()
    assert json.loads((tmp_path / "results.json").read_text())["method"] == "learned"
    assert counts == {"built": 1, "loaded": 1}
