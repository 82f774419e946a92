"""From the command line's overrides to a checked, typed TrialSpec, in one pass: compose the
config from conf/ (`compose_config`), then `TrialSpec.from_config`, the one place a user's
config mistake is found, as a one-line UsageError naming the key (the backend's own keys by
its config class, found through flatten/backends.py; the method's parameters by the method,
without building it)."""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from flatten.backends import backend_config, backend_spec, simulated_backends
from flatten.checked_dataclass import dataclass_from
from flatten.cloth import ClothSpec
from flatten.errors import UsageError
from flatten.operators import CrumpleStyle
from flatten.perception.gabor import GaborParams
from flatten.perception.segmentation import SegmentParams
from flatten.trial import ProtocolParams, trial_seed

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("backend", "cloth", "method", "operator", "protocol", "perception")


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def check_choice(group: str, choice: str) -> None:
    options = group_options(group)
    if choice not in options:
        raise UsageError(f"unknown {group} {choice!r}; choose one of: {', '.join(options)}")


def compose_config(overrides: list[str]) -> DictConfig:
    """conf/config.yaml with `overrides` (Hydra's syntax, no hydra.* keys), as a job would
    see it; a key the config does not know, an unknown group choice, or Hydra's own override
    error, is one line."""
    return compose_overrides(overrides)[0]


def compose_overrides(overrides: list[str]) -> tuple[DictConfig, list[str]]:
    """The composed config of `overrides`, and those of them that set a key a config group's
    YAML lacks (backend.arm.observe_region_x): composed as +KEY=VALUE, so that the group's
    typed check (TrialSpec.from_config) decides whether the key exists, where Hydra would
    refuse any key its YAML lacks. A key outside the groups (trial, record.*, a misspelt
    group) must be in conf/config.yaml: else one UsageError naming the nearest known key,
    with or without "+"."""
    from hydra import initialize_config_dir
    from hydra.core.override_parser.types import OverrideType

    parsed = parse_overrides(overrides)
    for o in parsed:
        if o.key_or_group in GROUPS and o.type != OverrideType.DEL and not o.is_sweep_override():
            check_choice(o.key_or_group, str(o.get_value_element_as_str()))
    choices = [o for o in parsed if is_group_override(o.key_or_group)]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        known = set(dotted_keys(_compose([str(o.input_line) for o in choices])))
        composed_as, added = [], []
        for o in parsed:
            key, line = o.key_or_group, str(o.input_line)
            if is_group_override(key) or key == "hydra" or key.startswith("hydra."):
                composed_as.append(line)
                continue
            in_group = key.split(".", 1)[0] in GROUPS and "." in key
            if o.type == OverrideType.ADD and key in known:
                raise UsageError(f"{key} is in the config already; set it without +: {line[1:]}")
            if key not in known and not in_group:
                raise UsageError(unknown_key_message(key, known))
            if key not in known and in_group and o.type == OverrideType.CHANGE:
                composed_as.append("+" + line)
                added.append(line)
                continue
            composed_as.append(line)
        return _compose(composed_as), added


def _compose(overrides: list[str]) -> DictConfig:
    from hydra import compose

    try:
        return compose("config", overrides=list(overrides))
    except Exception as err:  # Hydra's own words, in one line
        lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
        raise UsageError(" ".join(lines[:2])[:300]) from None


def parse_overrides(overrides: list[str]) -> list[Any]:
    """Hydra's parse of the command line's overrides (hydra.core.override_parser Override
    objects); its syntax error is one line."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        return list(OverridesParser.create().parse_overrides(list(overrides)))
    except Exception as err:
        raise UsageError(" ".join(str(err).split())[:300]) from None


def is_group_override(key: str) -> bool:
    """backend=..., +perception=..., hydra/launcher=...: a choice of a config group, not a key."""
    return key.lstrip("+~") in GROUPS or "/" in key


def dotted_keys(cfg: Any, prefix: str = "") -> list[str]:
    """Every key of a composed config as Hydra's overrides spell it (sections and list items too:
    record, record.rerun, backend.cloth_center_xy.0)."""
    node = OmegaConf.to_container(cfg, resolve=False) if OmegaConf.is_config(cfg) else cfg
    if isinstance(node, dict):
        items = [(str(k), v) for k, v in node.items()]
    elif isinstance(node, list):
        items = [(str(i), v) for i, v in enumerate(node)]
    else:
        return []
    keys: list[str] = []
    for name, value in items:
        keys.append(prefix + name)
        keys += dotted_keys(value, prefix + name + ".")
    return keys


def nearest_key(key: str, known: set[str] | list[str]) -> str | None:
    """The known key `key` most likely stands for: one ending in it (max_steps ->
    protocol.max_steps), else the closest spelling (protocl.max_steps -> protocol.max_steps)."""
    known = sorted(known)
    ending = [k for k in known if k.endswith("." + key)]
    if ending:
        return min(ending, key=len)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    return close[0] if close else None


def unknown_key_message(key: str, known: set[str]) -> str:
    near = nearest_key(key, known)
    if near:
        return f"unknown key {key}; did you mean {near}?"
    return f"unknown key {key}; the config has no such key (python -m flatten.run --cfg job prints them all)"


UNKNOWN_KEY = re.compile(r"unknown key (?P<key>\S+); (?P<lead>(?:\S+ )?takes: )(?P<names>.*)")


def with_nearest_name(message: str) -> str:
    """A typed check's "unknown key K; ... takes: a, b, c", with the name K most likely stands
    for put first ("did you mean ...?"); any other message as it is."""
    m = UNKNOWN_KEY.fullmatch(message)
    if m is None:
        return message
    key = m["key"]
    prefix, _, name = key.rpartition(".")
    close = difflib.get_close_matches(name, m["names"].split(", "), n=1, cutoff=0.6)
    if not close:
        return message
    return f"unknown key {key}; did you mean {prefix + '.' if prefix else ''}{close[0]}? {m['lead']}{m['names']}"


def compose_trial(overrides: list[str]) -> tuple[DictConfig, TrialSpec]:
    """The composed config and its checked TrialSpec: the one config pass of every entry point."""
    cfg = compose_config(overrides)
    return cfg, TrialSpec.from_config(cfg)


@dataclass(frozen=True)
class TrialSpec:
    backend: str
    # the backend's typed config (its config class, e.g. backends/sapien/config.py SapienConfig):
    # what its workcell is made of
    backend_config: Any
    cloth: ClothSpec  # the cloth a simulated workcell lays on its table
    method: str
    method_params: dict[str, Any]
    operator: CrumpleStyle
    protocol: ProtocolParams
    segment: SegmentParams
    gabor: GaborParams
    trial: int
    seed: int
    calibration: str = "ground_truth"
    # the measured hand-eye mounting of calibration=file:PATH (None: the workcell's own)
    hand_eye: np.ndarray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_config(cls, cfg: DictConfig) -> TrialSpec:
        try:
            return cls._from_config(cfg)
        except UsageError as err:
            raise UsageError(with_nearest_name(str(err))) from None

    @classmethod
    def _from_config(cls, cfg: DictConfig) -> TrialSpec:
        raw = OmegaConf.to_container(cfg, resolve=True)
        assert isinstance(raw, dict)
        for group in GROUPS:
            if not isinstance(raw.get(group), dict) or "name" not in raw[group] and group != "perception":
                raise UsageError(f"config group {group} is missing or has no name; pick one with {group}=...")
        trial = raw.get("trial", 0)
        if not isinstance(trial, int) or isinstance(trial, bool) or trial < 0:
            raise UsageError(f"trial must be a non-negative integer, got {trial!r}")
        operator_values = dict(raw["operator"])
        gestures = {k: tuple(v) if isinstance(v, list) else v for k, v in operator_values.items()}
        operator = dataclass_from(CrumpleStyle, gestures, "operator")
        protocol_values = {k: v for k, v in raw["protocol"].items() if k != "name"}
        protocol = dataclass_from(ProtocolParams, protocol_values, "protocol")
        perception = raw["perception"]
        unknown = sorted(set(perception) - {"segment", "gabor"})
        if unknown:
            raise UsageError(f"unknown key perception.{unknown[0]}; perception takes: gabor, segment")
        segment = dataclass_from(SegmentParams, dict(perception.get("segment") or {}), "perception.segment")
        gabor = dataclass_from(GaborParams, dict(perception.get("gabor") or {}), "perception.gabor")
        seed = raw.get("seed")
        if seed is None:
            seed = trial_seed(operator.name, trial)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise UsageError(f"seed must be a non-negative integer or null, got {seed!r}")
        method = raw["method"]
        cloth = dataclass_from(ClothSpec, dict(raw["cloth"]), "cloth")
        calibration = str(raw.get("calibration", "ground_truth"))
        hand_eye = None
        if calibration != "ground_truth":
            if not calibration.startswith("file:"):
                raise UsageError(f"calibration must be ground_truth or file:PATH, got {calibration!r}")
            from flatten.calibration import load_hand_eye

            try:
                hand_eye = load_hand_eye(Path(calibration[len("file:"):]))
            except ValueError as err:
                raise UsageError(str(err)) from None
        backend = str(raw["backend"]["name"])
        backend_values = {k: v for k, v in raw["backend"].items() if k != "name"}
        spec = cls(
            backend=backend,
            backend_config=backend_config(backend, backend_values, cloth),
            cloth=cloth,
            method=str(method["name"]),
            method_params=dict(method.get("params") or {}),
            operator=operator,
            protocol=protocol,
            segment=segment,
            gabor=gabor,
            trial=trial,
            seed=seed,
            calibration=calibration,
            hand_eye=hand_eye,
        )
        spec.check_method(simulated=backend_spec(backend).simulated)
        return spec

    def check_method(self, simulated: bool) -> None:
        """The method's parameters (by the method's own checks; nothing starts) and whether
        it can run on this backend (a privileged method needs a simulator's ground truth)."""
        from flatten.policies.registry import check_policy, policy_class

        cls = policy_class(self.method)
        if cls is not None and cls.needs_ground_truth and not simulated:
            raise UsageError(f"method={self.method} needs a simulator's ground truth; use backend="
                             + " or backend=".join(simulated_backends()))
        try:
            check_policy(self.method, self.policy_params())
        except ValueError as err:
            raise UsageError(str(err)) from None

    def policy_params(self) -> dict[str, Any]:
        from flatten.policies.registry import policy_fields

        params = dict(self.method_params) | {"segment": self.segment}
        takes = policy_fields(self.method)
        if "gabor" in takes:  # the perception's own settings, where a method uses them
            params["gabor"] = self.gabor
        if "drag_distance_m" in takes:  # a method that plans the drag needs its length
            params["drag_distance_m"] = self.protocol.drag_distance_m
        return params
