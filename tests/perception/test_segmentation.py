"""The `auto` segmentation's fast path against the implementation it replaced, and the
caches behind the one-off perception calls (results only: speed belongs in the bench)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import REAL_CLOTH

from flatten.perception import WrinkleDetector, prepare_gray, segmentation, wrinkle_map
from flatten.perception.gabor import BlockGrid, FastGaborBank, GaborParams, fast_bank
from flatten.perception.segmentation import SegmentParams, segment_cloth
from flatten.synthetic import SyntheticScene, Wrinkles, example_scene, render


def previous_auto_mask(rgb: np.ndarray, params: SegmentParams) -> np.ndarray:
    """The `auto` raw decision without the coarse-to-fine pass, the reference the fast path is
    held to: every pixel's features, the border fit with lstsq and np.cov, the field
    interpolated from every 8th pixel."""
    x = rgb.astype(np.float32)
    total = cv2.transform(x, np.ones((1, 3), np.float32)) + np.float32(30.0)
    scale = np.float32(255.0) / total
    features = cv2.merge([np.float32(30.0) * cv2.log(total), x[..., 0] * scale, x[..., 1] * scale])
    h, w = features.shape[:2]
    b = max(1, int(round(params.border_fraction * min(h, w))))
    rows, cols = np.arange(0, h, 4), np.arange(0, w, 4)
    edge_rows, edge_cols = rows[(rows < b) | (rows >= h - b)], cols[(cols < b) | (cols >= w - b)]
    mid_rows = rows[(rows >= b) & (rows < h - b)]
    vv = np.concatenate([np.repeat(edge_rows, len(cols)), np.repeat(mid_rows, len(edge_cols))])
    uu = np.concatenate([np.tile(cols, len(edge_rows)), np.tile(edge_cols, len(mid_rows))])

    def design(uu, vv):
        xx = (2.0 * uu.ravel() / max(w - 1, 1)) - 1.0
        yy = (2.0 * vv.ravel() / max(h - 1, 1)) - 1.0
        return np.stack([np.ones_like(xx), xx, yy, xx * xx, xx * yy, yy * yy], axis=1)

    colours = features[vv, uu].astype(np.float64)
    terms = design(uu, vv) if params.illumination_field else design(uu, vv)[:, :1]
    floor = np.eye(3) * params.min_table_std**2
    coef = np.zeros((terms.shape[1], 3))
    coef[0] = np.median(colours, axis=0)
    residual = colours - terms @ coef
    inv_cov = np.linalg.inv(np.diag((1.4826 * np.median(np.abs(residual), axis=0)) ** 2) + floor)
    for _ in range(3):
        whitened = residual @ np.linalg.cholesky(inv_cov)
        keep = (whitened * whitened).sum(axis=1) <= 16.0
        coef, *_ = np.linalg.lstsq(terms[keep], colours[keep], rcond=None)
        residual = colours - terms @ coef
        inv_cov = np.linalg.inv(np.cov(residual[keep], rowvar=False) + floor)
    if not params.illumination_field:
        coef = np.vstack([coef, np.zeros((5, 3))])
    gv, gu = np.mgrid[0:h:8, 0:w:8]
    coarse = (design(gu, gv) @ coef).reshape(gu.shape + (3,)).astype(np.float32)
    field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    chol_t = np.linalg.cholesky(inv_cov).T.astype(np.float32)
    whitened = cv2.transform(features - field, chol_t)
    d2 = cv2.transform(cv2.multiply(whitened, whitened), np.ones((1, 3), np.float32))
    return d2 > params.auto_threshold**2


def previous_segment_cloth(rgb: np.ndarray, params: SegmentParams | None = None) -> np.ndarray:
    params = params or SegmentParams()
    return segmentation._clean(previous_auto_mask(rgb, params), params)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def pixel_by_pixel(rgb: np.ndarray, params: SegmentParams | None = None) -> np.ndarray:
    """segment_cloth with every pixel decided (the fast path's fallback, forced)."""
    saved = segmentation.MAX_BAND_SHARE
    segmentation.MAX_BAND_SHARE = -1.0
    try:
        return segment_cloth(rgb, params)
    finally:
        segmentation.MAX_BAND_SHARE = saved


SCENES = {
    "example": example_scene(),
    "noisy": SyntheticScene(noise=8.0),
    "red_on_grey": SyntheticScene(cloth_rgb=(200, 30, 40), table_rgb=(120, 120, 120)),
    "dark": SyntheticScene(cloth_rgb=(20, 20, 25), table_rgb=(60, 55, 50)),
    # Yellowish-brown on beige, about 4 deviations out: the threshold cuts through the cloth.
    "marginal": SyntheticScene(cloth_rgb=(150, 140, 78), noise=3.0),
    "odd_size": SyntheticScene(size=(301, 413), polygon=((60, 50), (350, 60), (340, 250), (70, 240)),
                               wrinkles=(Wrinkles(center=(200, 150), radius=80, direction=2.0, wavelength=16),)),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_auto_mask_agrees_with_the_previous_implementation_on_synthetic_scenes(name):
    rgb = render(SCENES[name], np.random.default_rng(7)).rgb
    new, old = segment_cloth(rgb), previous_segment_cloth(rgb)
    assert new.dtype == bool and new.shape == rgb.shape[:2]
    # Found: 1.0 on all but "marginal" (0.9987).
    assert iou(new, old) >= 0.998
    if name != "marginal":
        # The coarse pass changes nothing against deciding every pixel.
        assert np.array_equal(new, pixel_by_pixel(rgb))
    else:
        # Where the threshold cuts through the cloth, the mask is noise-bound: the
        # previous implementation's masks of two noise draws agree to about 0.994. The
        # change is a small fraction of that.
        other = previous_segment_cloth(render(SCENES[name], np.random.default_rng(8)).rgb)
        assert 1.0 - iou(new, old) < 0.25 * (1.0 - iou(old, other))


@pytest.mark.parametrize("params", [SegmentParams(fill_holes=False), SegmentParams(open_radius=4),
                                    SegmentParams(illumination_field=False), SegmentParams(open_radius=1)],
                         ids=["holes_kept", "open_4", "one_colour", "open_1"])
def test_auto_mask_agrees_with_the_previous_implementation_for_other_parameters(params):
    rng = np.random.default_rng(3)
    for scene in (example_scene(), SCENES["odd_size"]):
        image = render(scene, rng)
        rgb = image.rgb.copy()
        rgb[340:350, 300:310] = (150, 140, 120)  # a table-coloured hole in the cloth
        new = segment_cloth(rgb, params)
        assert iou(new, previous_segment_cloth(rgb, params)) >= 0.999
        assert (new != pixel_by_pixel(rgb, params)).sum() <= 10


def real_photos() -> list[Path]:
    if not REAL_CLOTH.is_dir():
        return []
    return sorted(p for p in REAL_CLOTH.glob("*/*.png") if not p.name.endswith("_action_image.png"))


@pytest.mark.realdata
@pytest.mark.skipif(not REAL_CLOTH.is_dir(), reason=f"{REAL_CLOTH} is absent")
def test_auto_mask_agrees_with_the_previous_implementation_on_real_photographs():
    """Found: IoU >= 0.9983 on all 58. The lowest is the polo shirt on the wooden floor
    (cloC01158: 493 of 1.3 M pixels, where the shirt's shadowed edge is within a few tenths
    of a deviation of the threshold; the previous field was interpolated from every 8th
    pixel, this one is exact). Against deciding every pixel: identical on 57, and 2 pixels
    apart on cloC01158."""
    photos = real_photos()
    assert photos
    for path in photos:
        rgb = np.ascontiguousarray(cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1])
        new = segment_cloth(rgb)
        assert iou(new, previous_segment_cloth(rgb)) >= 0.995, path.name
        assert iou(new, pixel_by_pixel(rgb)) >= 0.9999, path.name


@pytest.mark.parametrize("side", [32, 48, 64, 87])
def test_small_frames_sample_every_side_of_the_border(side):
    """Below 88 px a side the border strip (4 % of it) is narrower than the fit's 4-pixel sample
    step: the strip is sampled at its own width, so the table's colour field is fitted on all
    four sides, and a cloth in the middle of a small frame (the learned policy's training frames
    are 64 x 64) is segmented as it is at 720 x 720."""
    s = side / 720
    scene = SyntheticScene(size=(side, side), polygon=tuple((s * u, s * v) for u, v in example_scene().polygon))
    image = render(scene, np.random.default_rng(side))
    vv, uu = segmentation._strip_layout(side, side, segmentation._strip_width(SegmentParams(), side, side), True)[:2]
    edge = max(1, round(0.04 * side))
    for near in (vv < edge, vv >= side - edge, uu < edge, uu >= side - edge):
        assert near.sum() >= 4
    assert iou(segment_cloth(image.rgb), image.mask) > 0.97


def test_strip_cache_serves_each_image_size_its_own_layout():
    rng = np.random.default_rng(5)
    images = [render(SCENES["example"], rng).rgb, render(SCENES["odd_size"], rng).rgb,
              render(SyntheticScene(size=(240, 320), polygon=((40, 40), (280, 50), (270, 200), (50, 190))), rng).rgb]
    params = [SegmentParams(), SegmentParams(border_fraction=0.08), SegmentParams(illumination_field=False)]
    cached = [segment_cloth(rgb, p) for rgb in images for p in params]
    again = [segment_cloth(rgb, p) for rgb in reversed(images) for p in reversed(params)][::-1]
    segmentation._strip_layout.cache_clear()
    fresh = []
    for rgb in images:
        for p in params:
            fresh.append(segment_cloth(rgb, p))
            segmentation._strip_layout.cache_clear()
    for a, b, c in zip(cached, again, fresh):
        assert np.array_equal(a, c) and np.array_equal(b, c)
    assert segmentation._strip_layout.cache_info().maxsize is not None  # bounded


def test_filter_bank_cache_gives_what_a_fresh_bank_gives():
    """Two parameter sets and two image sizes in turn, through the one-off call: each map's
    responses are those of a bank built from scratch for that pair."""
    rng = np.random.default_rng(11)
    big = render(SyntheticScene(wrinkles=(Wrinkles(center=(300, 330), radius=120, direction=0.6),)), rng)
    small = render(SCENES["odd_size"], rng)
    first, second = GaborParams(), GaborParams(n_orientations=6, wavelength=16, block_size=50)
    for image, params in [(big, first), (big, second), (small, second), (small, first), (big, first)]:
        shape = image.rgb.shape[:2]
        wm = wrinkle_map(image.rgb, params, mask=image.mask)
        grid = BlockGrid.for_image(shape, params.block_size)
        fresh = FastGaborBank(params, shape, grid).block_responses(prepare_gray(image.rgb, image.mask), image.mask)
        np.testing.assert_array_equal(wm.responses, fresh)
        np.testing.assert_array_equal(wm.grid.v_edges, grid.v_edges)
        np.testing.assert_array_equal(wm.grid.u_edges, grid.u_edges)
        assert wm.responses.shape[-1] == params.n_orientations
        # A kept detector gives the same numbers.
        kept = WrinkleDetector(params)(image.rgb, image.mask)
        np.testing.assert_array_equal(kept.responses, wm.responses)
    assert fast_bank.cache_info().maxsize is not None  # bounded


def test_cached_bank_and_grid_are_read_only():
    grid, bank = fast_bank(GaborParams(), (720, 720))
    assert fast_bank(GaborParams(), (720, 720))[1] is bank
    with pytest.raises(ValueError):
        grid.v_edges[0] = 5
    with pytest.raises(ValueError):
        bank._transfers[0, 0, 0] = 0
    wm = wrinkle_map(render(example_scene(), np.random.default_rng(0)).rgb)
    with pytest.raises(ValueError):
        wm.grid.u_edges[1] += 1


# --- the cloth's own colour, learnt from the flat capture -----------------------------------

def _scene_with_intruders(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The example's wrinkled cloth, then what the table model alone calls cloth too: a white
    and grey robot base at the image's edge and the cloth's cast shadow on the table (the
    table's colour at 80 % of its brightness). Returns the image and the true cloth mask."""
    image = render(example_scene(), rng)
    rgb = image.rgb.copy()
    shadow = np.zeros(image.mask.shape, np.uint8)
    cv2.fillPoly(shadow, [np.array([(560, 600), (600, 610), (610, 200), (590, 160)], np.int32)], 1)
    shadow = shadow.astype(bool) & ~image.mask
    rgb[shadow] = (0.8 * rgb[shadow]).astype(np.uint8)
    cv2.circle(rgb, (360, 740), 110, (215, 215, 212), -1)  # the base's white dome
    cv2.rectangle(rgb, (230, 690), (490, 719), (112, 112, 118), -1)  # and its grey plate
    return rgb, image.mask


def test_the_cloth_colour_keeps_the_cloth_and_drops_a_robot_base_and_a_shadow(rng):
    flat = render(example_scene(), rng)
    colour = segmentation.fit_cloth_colour(flat.rgb, segment_cloth(flat.rgb))
    assert colour is not None
    np.testing.assert_array_equal(segment_cloth(flat.rgb, cloth_colour=colour), segment_cloth(flat.rgb))
    rgb, truth = _scene_with_intruders(rng)
    table_only, gated = segment_cloth(rgb), segment_cloth(rgb, cloth_colour=colour)
    intruders = table_only & ~truth
    print(f"\nnot cloth, called cloth: {int(intruders.sum())} px by the table model, {int((gated & ~truth).sum())} "
          f"with the cloth's colour; cloth missed {int((truth & ~gated).sum())} of {int(truth.sum())}")
    assert intruders.sum() > 10000  # the base and the shadow, without the cloth's colour
    assert (gated & ~truth).sum() < 0.002 * truth.sum()
    assert (truth & ~gated).sum() < 0.002 * truth.sum()
    off = SegmentParams(cloth_colour_threshold=None)
    np.testing.assert_array_equal(segment_cloth(rgb, off, colour), table_only)
    assert segmentation.fit_cloth_colour(flat.rgb, segment_cloth(flat.rgb), off) is None


def test_a_cloth_of_several_colours_loses_none_of_them(rng):
    """Blue and white stripes (a third white): one Gaussian spans both, so the striped cloth's
    mask is the table model's. A small white patch (1 %) lies beyond the threshold of a
    Gaussian the blue dominates: then there is no colour model, rather than one that drops
    the patch; nor is there one for an empty mask."""
    image = render(example_scene(), rng)
    white = (235, 235, 230)
    striped = image.rgb.copy()
    stripes = image.mask & ((np.arange(720)[None, :] // 40) % 3 == 0)
    striped[stripes] = white
    colour = segmentation.fit_cloth_colour(striped, segment_cloth(striped))
    assert colour is not None
    np.testing.assert_array_equal(segment_cloth(striped, cloth_colour=colour), segment_cloth(striped))
    patched = image.rgb.copy()
    patched[300:343, 300:343] = white  # 1849 px, 1.0 % of the cloth
    assert segmentation.fit_cloth_colour(patched, segment_cloth(patched)) is None
    assert segmentation.fit_cloth_colour(patched, np.zeros_like(image.mask)) is None
