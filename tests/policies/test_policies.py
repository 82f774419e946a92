from __future__ import annotations

import numpy as np
import pytest

from flatten.perception import NoClothError
from flatten.policies.base import Action, Observation
from flatten.policies.registry import make_policy, policy_names
from flatten.synthetic import SyntheticScene, Wrinkles, example_scene, render

SQUARE = ((180, 160), (560, 170), (550, 560), (170, 550))


def test_registry_lists_the_methods_and_refuses_unknown_ones():
    assert policy_names() == ["heuristic", "human", "learned", "oracle", "proposed", "random", "replay"]
    names = "heuristic, human, learned, oracle, proposed, random, replay"
    with pytest.raises(ValueError, match=f"unknown method 'nope'; choose one of: {names}"):
        make_policy("nope")
    with pytest.raises(ValueError, match="bad parameters for method 'random'"):
        make_policy("random", inset_px=3)


def test_proposed_picks_an_outward_neighbour_of_the_most_wrinkled_block(rng):
    policy = make_policy("proposed")
    for _ in range(12):
        theta = rng.uniform(0, np.pi)
        center = (rng.uniform(240, 480), rng.uniform(240, 480))
        scene = SyntheticScene(polygon=SQUARE, wrinkles=(Wrinkles(center=center, radius=90, direction=theta),))
        image = render(scene, rng)
        action = policy.act(Observation(rgb=image.rgb), rng)
        wm = action.info["wrinkle_map"]
        best, chosen = action.info["most_wrinkled"], action.info["chosen_block"]
        com = np.asarray(wm.com)
        if action.info["fallback"] is None:
            assert max(abs(best[0] - chosen[0]), abs(best[1] - chosen[1])) == 1  # a neighbour
            to_best = wm.block_centers[best] - com
            assert to_best @ (wm.block_centers[chosen] - wm.block_centers[best]) > 0  # outward
        u, v = action.pixel
        assert image.mask[int(v), int(u)]
        assert np.dot(action.direction, np.subtract(action.pixel, com)) > 0  # away from the CoM
        # the drag is along the block's stretching direction (an axis: either sign)
        d = wm.direction[best]
        assert abs(abs(np.dot(action.direction, (np.cos(d), np.sin(d)))) - 1) < 1e-9


def test_proposed_is_deterministic_for_a_seed(rng):
    image = render(example_scene(), rng)
    policy = make_policy("proposed")
    a = [policy.act(Observation(rgb=image.rgb), np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]


def test_proposed_goes_down_its_ranking_past_refused_points(rng):
    image = render(example_scene(), rng)
    policy = make_policy("proposed")
    first = policy.act(Observation(rgb=image.rgb), np.random.default_rng(7))
    wm = first.info["wrinkle_map"]
    assert wm.ranked_blocks()[0] == wm.most_wrinkled() == first.info["most_wrinkled"]
    # refuse every candidate of the most wrinkled block: the next most wrinkled block's turn
    refused = tuple(policy.act(Observation(rgb=image.rgb), np.random.default_rng(seed)).pixel for seed in range(40))
    assert len(set(refused)) == len(first.info["candidates"])
    after = policy.act(Observation(rgb=image.rgb, refused=refused), np.random.default_rng(7))
    assert after.pixel not in refused and after.info["most_wrinkled"] == wm.ranked_blocks()[1]
    # nothing refused: exactly the first answer (the same draws from the rng)
    assert policy.act(Observation(rgb=image.rgb, refused=()), np.random.default_rng(7)) == first


def test_proposed_falls_back_when_no_neighbour_is_outward(rng):
    # A thin cloth strip: the most wrinkled block sits at the strip's tip, so no cloth
    # block lies beyond it.
    strip = ((100, 330), (620, 330), (620, 390), (100, 390))
    scene = SyntheticScene(polygon=strip, wrinkles=(Wrinkles(center=(590, 360), radius=60, direction=0.0),))
    image = render(scene, rng)
    action = make_policy("proposed").act(Observation(rgb=image.rgb, mask=image.mask), rng)
    assert action.info["fallback"] == "no_outward_neighbour"
    assert action.info["chosen_block"] == action.info["most_wrinkled"]
    assert image.mask[int(action.pixel[1]), int(action.pixel[0])]


def test_randoms_lie_on_the_cloth_and_point_away_from_the_com(rng):
    image = render(example_scene(), rng)
    policy = make_policy("random")
    for _ in range(50):
        action = policy.act(Observation(rgb=image.rgb, mask=image.mask), rng)
        u, v = action.pixel
        assert image.mask[int(v), int(u)]
        com = action.info["com"]
        assert np.dot(action.direction, np.subtract(action.pixel, com)) > 0


def test_heuristic_points_lie_near_the_polygon_corners(rng):
    image = render(SyntheticScene(polygon=SQUARE), rng)
    policy = make_policy("heuristic")
    corners = np.array(SQUARE, float)
    seen = set()
    for _ in range(30):
        action = policy.act(Observation(rgb=image.rgb), rng)
        distances = np.hypot(*(corners - np.asarray(action.pixel)).T)
        assert distances.min() < 25, distances
        seen.add(int(np.argmin(distances)))
        u, v = action.pixel
        assert image.mask[int(v), int(u)]
    assert seen == {0, 1, 2, 3}


def test_heuristic_falls_back_to_the_farthest_point_when_no_corner_is_in_view(rng):
    """A towel filling the whole view has no outline, so Shi-Tomasi finds no corner: the
    press goes to the cloth pixel farthest from the centre of mass (an image corner), dragged
    outward."""
    mask = np.ones((300, 400), bool)
    rgb = np.broadcast_to(np.array([40, 90, 200], np.uint8), (300, 400, 3)).copy()
    action = make_policy("heuristic").act(Observation(rgb=rgb, mask=mask), rng)
    assert action.info["fallback"] == "farthest_point"
    u, v = action.pixel
    assert min(u, 399 - u) < 12 and min(v, 299 - v) < 12  # at a corner, but for the inset
    assert np.dot(action.direction, np.subtract(action.pixel, action.info["com"])) > 0


def test_heuristic_finds_corners_on_a_round_cloth_s_rasterised_outline(rng):
    """A disc has no corner, but its pixel staircase gives Shi-Tomasi some: the points lie
    on its outline (no fallback), which is what the heuristic does with a round towel."""
    h = w = 400
    vv, uu = np.mgrid[0:h, 0:w]
    disc = (uu - 200) ** 2 + (vv - 200) ** 2 < 120**2
    rgb = np.where(disc[..., None], np.array([40, 90, 200], np.uint8), np.array([150, 140, 120], np.uint8))
    action = make_policy("heuristic", quality=0.9).act(Observation(rgb=rgb.astype(np.uint8), mask=disc), rng)
    assert action.info["fallback"] is None
    r = np.hypot(action.pixel[0] - 200, action.pixel[1] - 200)
    assert 120 - 10 - 15 / 2 < r < 120  # inside by the inset, give or take half the window


@pytest.mark.parametrize("method", ["proposed", "random", "heuristic"])
def test_every_method_raises_no_cloth_error_on_an_empty_view(method, rng):
    rgb = np.full((240, 240, 3), (150, 140, 120), np.uint8)
    with pytest.raises(NoClothError, match="no cloth found"):
        make_policy(method).act(Observation(rgb=rgb), rng)


def test_action_normalises_and_refuses_a_zero_direction():
    a = Action(pixel=(1, 2), direction=(3.0, 4.0))
    assert a.direction == (0.6, 0.8)
    with pytest.raises(ValueError, match="non-zero"):
        Action(pixel=(1, 2), direction=(0.0, 0.0))


def test_observation_checks_its_image():
    with pytest.raises(ValueError, match="dtype uint8"):
        Observation(rgb=np.zeros((50, 50, 3), np.float64))


def test_heuristic_tries_the_corners_not_refused_yet(rng):
    image = render(SyntheticScene(polygon=SQUARE), rng)
    policy = make_policy("heuristic")
    obs = Observation(rgb=image.rgb, mask=image.mask)
    first = policy.act(obs, np.random.default_rng(3))
    corners = len(first.info["corners"])
    refused: list = []
    for _ in range(corners):
        action = policy.act(Observation(rgb=image.rgb, mask=image.mask, refused=tuple(refused)), np.random.default_rng(3))
        assert action.pixel not in refused
        refused.append(action.pixel)
    assert len(set(refused)) == corners  # every corner once, then (all refused) any of them again
    obs = Observation(rgb=image.rgb, mask=image.mask, refused=tuple(refused))
    assert policy.act(obs, np.random.default_rng(3)).pixel in refused
    assert policy.act(obs, np.random.default_rng(3)) == first  # nothing refused: the same draw
