"""From the command line's overrides to a checked, typed TrialSpec, in one pass: compose the
config from conf/ (`compose_config`), then `TrialSpec.from_config`, the one place a user's
config mistake is found, as a one-line UsageError naming the key (the backend's own keys by
its config class, found through flatten/backends.py; the method's parameters by the method,
without building it)."""

from __future__ import annotations

import zlib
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
from flatten.trial import ProtocolParams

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
    see it; an unknown group choice, or Hydra's own override error, is one line."""
    from hydra import compose, initialize_config_dir

    for arg in overrides:
        key, _, value = arg.partition("=")
        if key.lstrip("+~") in GROUPS:
            check_choice(key.lstrip("+~"), value)

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        try:
            return compose("config", overrides=list(overrides))
        except Exception as err:
            # A key the YAML lacks inside a config group (backend.solver.mass_kg, an old
            # backend.cloth.*): composed with "+" so that our own checks name it and what to
            # set instead, where Hydra would only suggest appending it.
            grouped = [a if a.startswith(("+", "~")) or a.split(".", 1)[0] not in GROUPS else "+" + a for a in overrides]
            try:
                return compose("config", overrides=grouped)
            except Exception:
                lines = [line.strip() for line in str(err).strip().splitlines() if line.strip()]
                raise UsageError(" ".join(lines[:2])[:300]) from None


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
            seed = zlib.crc32(f"{operator.name}:{trial}".encode())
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
