"""The composed config: each backend's camera brings its own perception settings."""

from __future__ import annotations

import pytest
import yaml
from hydra import compose, initialize_config_dir

from flatten.config import CONF_DIR, TrialSpec


def spec_for(*overrides: str) -> TrialSpec:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return TrialSpec.from_config(compose("config", overrides=list(overrides)))


def gabor_file(name: str) -> dict:
    return yaml.safe_load((CONF_DIR / "perception" / f"{name}.yaml").read_text())["gabor"]


@pytest.mark.parametrize("backend", ["sapien", "pybullet"])
def test_a_simulated_backend_uses_its_tuned_perception(backend):
    tuned = gabor_file(backend)
    gabor = spec_for(f"backend={backend}").gabor
    assert (gabor.wavelength, gabor.aspect_ratio, gabor.block_size) == (
        tuned["wavelength"], tuned["aspect_ratio"], tuned["block_size"])
    assert tuned != gabor_file("default")  # (so the check above can tell them apart)


def test_the_real_camera_starts_from_the_default_perception_and_perception_overrides_win():
    default = gabor_file("default")
    real = spec_for("backend=real").gabor
    assert (real.wavelength, real.aspect_ratio) == (default["wavelength"], default["aspect_ratio"])
    chosen = spec_for("backend=sapien", "perception=default", "perception.gabor.wavelength=20").gabor
    assert (chosen.wavelength, chosen.aspect_ratio) == (20, default["aspect_ratio"])
