"""On real photographs (../shared/real-cloth, not part of the repo): the untuned `auto`
segmentation finds the cloth and the proposed point lies on it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from conftest import REAL_CLOTH

from flatten.perception.segmentation import segment_cloth
from flatten.policies.base import Observation
from flatten.policies.registry import make_policy

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not REAL_CLOTH.is_dir(), reason=f"{REAL_CLOTH} is absent"),
]


def photos(folder: str, pattern: str) -> list[Path]:
    return sorted((REAL_CLOTH / folder).glob(pattern)) if REAL_CLOTH.is_dir() else []


def read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, f"cannot read {path}"
    return np.ascontiguousarray(bgr[..., ::-1])


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def assert_point_on(mask: np.ndarray, rgb: np.ndarray) -> None:
    action = make_policy("proposed").act(Observation(rgb=rgb, mask=mask), np.random.default_rng(0))
    u, v = (int(round(c)) for c in action.pixel)
    assert mask[v, u]


@pytest.mark.parametrize("path", photos("trtm", "*.png"), ids=lambda p: p.name)
def test_trtm_cloth_on_masked_background(path):
    rgb = read_rgb(path)
    truth = rgb.max(axis=2) > 0  # the source masked the background to black
    mask = segment_cloth(rgb)
    assert iou(mask, truth) > 0.97
    assert_point_on(mask, rgb)


@pytest.mark.parametrize("path", photos("clopema", "cloC*.png"), ids=lambda p: p.name)
def test_clopema_garment_on_wooden_floor(path):
    rgb = read_rgb(path)
    annotation = yaml.safe_load(path.with_name(path.name.replace("cloC", "cloA").replace(".png", ".yaml")).read_text())
    truth = np.zeros(rgb.shape[:2], np.uint8)
    cv2.fillPoly(truth, [np.round(np.array(annotation["poly_c"])).astype(np.int32)], 1)
    mask = segment_cloth(rgb)
    # The annotated outlines are coarse polygons (7 to 13 corners), hence the bound.
    assert iou(mask, truth.astype(bool)) > 0.55
    assert_point_on(mask, rgb)
    # The garments are darker than the floor: hardly any floor is taken for cloth.
    brightness = rgb.sum(axis=2)
    assert (brightness[mask] < np.median(brightness[~mask])).mean() > 0.9


@pytest.mark.parametrize("path", photos("towel-on-table", "*_rgb.png"), ids=lambda p: p.name)
def test_pink_towel_on_green_table(path):
    rgb = read_rgb(path)
    mask = segment_cloth(rgb)
    assert 0.03 < mask.mean() < 0.6
    # The towel is pink (red above green) and the table green: the mask must be the towel.
    r, g = rgb[..., 0].astype(int), rgb[..., 1].astype(int)
    assert (r[mask] > g[mask]).mean() > 0.9
    assert (r[~mask] > g[~mask]).mean() < 0.1
    assert_point_on(mask, rgb)
