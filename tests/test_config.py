"""The composed config: each backend's camera brings its own perception settings; a bad key is one line."""

from __future__ import annotations

import pytest
import yaml
from hydra import compose, initialize_config_dir

from flatten.cli.run import first_job, hydra_overrides, prevalidate
from flatten.config import CONF_DIR, TrialSpec
from flatten.errors import UsageError


def spec_for(*overrides: str) -> TrialSpec:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return TrialSpec.from_config(compose("config", overrides=list(overrides)))


@pytest.mark.parametrize("overrides, substep_dt", [
    ((), 1.0 / 2400.0), (("backend.solver.bending=springs",), 1.0 / 1200.0),
    (("backend.solver.substep_dt=0.0005",), 0.0005)])
def test_the_warp_cloth_steps_at_its_bending_models_substep_unless_told(overrides, substep_dt):
    """backend.solver.substep_dt is listed (null) in the SAPIEN config, so the run's command line
    sets it as it is; left null, the hinges (the default) step at 1/2400 s and the springs at
    1/1200 s."""
    spec = spec_for(*overrides)
    assert spec.backend_config.cloth.substep_dt == pytest.approx(substep_dt)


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


@pytest.mark.parametrize("override, message", [
    ("backend.solver.mass_kg=0.2", "backend.solver.mass_kg follows from the cloth: set cloth.areal_density_kg_m2 instead"),
    ("backend.solver.bending=hinge", "backend.solver.bending must be one of springs, hinges, got 'hinge'"),
    ("backend.solver.dahl_ratio=0", "backend.solver.dahl_ratio must be > 0, got 0"),
    ("backend.solver.resolution=abc", "backend.solver.resolution must be an integer, got 'abc'"),
    ("backend=pybullet backend.solver.resolution=15.5", "backend.solver.resolution must be an integer, got 15.5"),
    ("backend.solver.dahl_ratio=stiff", "backend.solver.dahl_ratio must be a number, got 'stiff'"),
    ("backend.press.touch_gap=-1", "backend.press.touch_gap must be >= 0, got -1"),
    ("backend.solver.bend_friction_n=0.1", "backend.solver.bend_friction_n follows from the cloth: set "
                                           "cloth.bending_hysteresis_per_m instead"),
    ("backend.cloth.resolution=20", "backend.cloth is gone: the cloth's physics is cloth.*"),
    ("cloth.friction_table=5", "cloth.friction_table = 5 is outside what real cloth is"),
    ("cloth.nope=1", "unknown key cloth.nope; cloth takes: "),
    ("protocol.nope=1", "unknown key protocol.nope; protocol takes: "),
])
def test_a_key_the_yaml_lacks_gets_our_one_line_error_not_hydras_append_hint(override, message):
    """Hydra refuses a key its YAML lacks with "use +KEY to append"; inside a config group the
    project's own checks know the key and say what to set instead."""
    with pytest.raises(UsageError) as err:
        prevalidate(override.split())
    assert str(err.value).startswith(message) and "\n" not in str(err.value) and "+" not in str(err.value)[:20]


@pytest.mark.parametrize("argv", [["-m", "cloth.nope=1", "trial=range(3)"],
                                  ["--multirun", "method=random,heuristic", "protocol.nope=1"],
                                  ["-m", "perception.gabor.wavelength=1,24"]])
def test_a_sweep_gets_the_one_line_error_of_its_first_job(argv):
    """A sweep's mistake is refused before any job starts, in the line a single run gets (not
    Hydra's five lines from each job)."""
    with pytest.raises(UsageError) as err:
        prevalidate(argv)
    assert "\n" not in str(err.value)
    assert any(word in str(err.value) for word in ("cloth.nope", "protocol.nope", "wavelength must be > 2"))


def test_hydra_s_flags_and_their_values_are_not_overrides():
    assert hydra_overrides(["--cfg", "job", "-c", "hydra", "-cn", "config", "--info", "defaults", "-m",
                            "trial=range(2)", "--info"]) == ["trial=range(2)"]
    prevalidate(["--cfg", "job", "method=random"])  # `job` was taken for an override
    assert first_job(["trial=range(2, 6)", "method=random,heuristic", "~seed", "+x=1,2"]) == [
        "trial=2", "method=random", "~seed", "+x=1"]
    assert first_job(["method=glob(*)"]) is None  # listed by Hydra's own loader: it checks those


@pytest.mark.parametrize("override, message", [
    ("+protocl.max_steps=3", "unknown key protocl.max_steps; did you mean protocol.max_steps?"),
    ("protocl.max_steps=3", "unknown key protocl.max_steps; did you mean protocol.max_steps?"),
    ("max_steps=3", "unknown key max_steps; did you mean protocol.max_steps?"),
    ("tria=3", "unknown key tria; did you mean trial?"),
    ("~sed", "unknown key sed; did you mean seed?"),
    ("record.rerun_conect=true", "unknown key record.rerun_conect; did you mean record.rerun_connect?"),
    ("+trial=3", "trial is in the config already; set it without +: trial=3"),
    ("protocol.max_stepz=3", "unknown key protocol.max_stepz; did you mean protocol.max_steps? protocol takes: "),
    ("backend.arm.observe_regionx=[0.5,0.6]", "unknown key backend.arm.observe_regionx; did you mean "
                                              "backend.arm.observe_region_x? it takes: "),
    ("perception.gabor.wavelenth=20", "unknown key perception.gabor.wavelenth; did you mean "
                                      "perception.gabor.wavelength? perception.gabor takes: "),
    ("backend.arm.observe_region_x=[0.5,0.6]", "backend.arm.observe_region_x is not in conf/backend/sapien.yaml, so "
                                               "Hydra will not set it: add it with +backend.arm.observe_region_x=[0.5,0.6]"),
    ("record.rerun_connect=9876", "record.rerun_connect must be host:port (127.0.0.1:9876), a rerun+http://HOST:PORT"
                                  "/proxy URL, or true (this machine's default viewer), got 9876: a port alone? "),
])
def test_a_key_the_config_does_not_know_is_one_line_naming_the_nearest(override, message):
    """Whatever the spelling (with "+", Hydra's own hint, too): the composed config's dotted keys,
    or the typed check's list, give the key meant; nothing runs."""
    with pytest.raises(UsageError) as err:
        prevalidate([override])
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize("argv", [["+backend.arm.observe_region_x=[0.5,0.6]"], ["backend.solver.resolution=20"],
                                  ["backend.cloth_center_xy.0=0.45"], ["++trial=2"],
                                  ["-m", "backend=synthetic", "method=random,heuristic", "trial=0,1"],
                                  ["record.rerun_connect=rerun+http://10.0.0.2:9877/proxy"],
                                  ["record.rerun_connect=viewer.lan:9876"], ["record.rerun_connect=true"]])
def test_what_hydra_sets_passes(argv):
    prevalidate(argv)
