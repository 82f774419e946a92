"""From a composed Hydra config to validated dataclasses: every user mistake becomes a
one-line UsageError naming the key."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from flatten.cli import UsageError, dataclass_from
from flatten.cloth import ClothSpec
from flatten.gabor import GaborParams
from flatten.operators import CrumpleStyle
from flatten.segmentation import SegmentParams
from flatten.trial import ProtocolParams

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
GROUPS = ("backend", "cloth", "method", "operator", "protocol", "perception")


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def check_choice(group: str, choice: str) -> None:
    options = group_options(group)
    if choice not in options:
        raise UsageError(f"unknown {group} {choice!r}; choose one of: {', '.join(options)}")


@dataclass(frozen=True)
class TrialSpec:
    backend: str
    backend_config: dict[str, Any]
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
        if calibration != "ground_truth":
            if not calibration.startswith("file:"):
                raise UsageError(f"calibration must be ground_truth or file:PATH, got {calibration!r}")
            from flatten.calibration import load_hand_eye

            try:
                load_hand_eye(Path(calibration[len("file:"):]))
            except ValueError as err:
                raise UsageError(str(err)) from None
        return cls(
            backend=str(raw["backend"]["name"]),
            backend_config={k: v for k, v in raw["backend"].items() if k != "name"},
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
        )

    def tool_T_cam(self):
        """The measured mounting to use, or None to keep the workcell's own."""
        if self.calibration == "ground_truth":
            return None
        from flatten.calibration import load_hand_eye

        return load_hand_eye(Path(self.calibration[len("file:"):]))

    def policy_params(self) -> dict[str, Any]:
        from flatten.policies import policy_fields

        params = dict(self.method_params) | {"segment": self.segment}
        takes = policy_fields(self.method)
        if "gabor" in takes:  # the perception's own settings, where a method uses them
            params["gabor"] = self.gabor
        if "drag_distance_m" in takes:  # a method that plans the drag needs its length
            params["drag_distance_m"] = self.protocol.drag_distance_m
        return params
