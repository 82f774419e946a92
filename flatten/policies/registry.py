"""The methods by name: `make_policy(name, **params)` -> an object with `act(obs, rng) -> Action`;
`check_policy` checks the parameters without building it."""

from __future__ import annotations

from dataclasses import fields, is_dataclass
from typing import Any

from flatten.policies.base import Policy, PolicyBase
from flatten.policies.heuristic import HeuristicPolicy
from flatten.policies.human import HumanPolicy
from flatten.policies.learned import LearnedPolicy
from flatten.policies.oracle import OraclePolicy
from flatten.policies.proposed import ProposedPolicy
from flatten.policies.random import RandomPolicy
from flatten.policies.replay import ReplayPolicy

__all__ = ["check_policy", "image_policy_names", "make_policy", "policy_class", "policy_fields", "policy_names"]


def _registry() -> dict[str, type[Policy]]:
    return {"proposed": ProposedPolicy, "random": RandomPolicy, "heuristic": HeuristicPolicy,
            "oracle": OraclePolicy, "human": HumanPolicy, "replay": ReplayPolicy,
            "learned": LearnedPolicy}


def policy_names() -> list[str]:
    return sorted(_registry())


def image_policy_names() -> list[str]:
    """The methods that decide from one image alone (`image_only`; the others need a
    simulator, a person's browser or a recording)."""
    return sorted(name for name, cls in _registry().items() if cls.image_only)


def policy_class(name: str) -> type[Policy] | None:
    return _registry().get(name)


def policy_fields(name: str) -> set[str]:
    """The parameters the policy called `name` takes (empty for an unknown name)."""
    cls = _registry().get(name)
    if cls is None or not is_dataclass(cls):  # every method is a dataclass
        return set()
    return {f.name for f in fields(cls) if f.init and f.name != "name"}


def check_policy(name: str, params: dict[str, Any]) -> None:
    """The parameters of the policy called `name`, checked without building it (the same
    one-line ValueErrors as `make_policy`)."""
    registry = _registry()
    if name not in registry:
        raise ValueError(f"unknown method {name!r}; choose one of: {', '.join(sorted(registry))}")
    cls = registry[name]
    try:
        assert issubclass(cls, PolicyBase)  # (every method is one)
        cls.check_params(params)
    except TypeError as err:
        takes = ", ".join(sorted(policy_fields(name)))
        raise ValueError(f"bad parameters for method {name!r} ({err}); it takes: {takes}") from None


def make_policy(name: str, **params: Any) -> Policy:
    """Build the policy called `name`; unknown names and parameters fail with a one-line
    ValueError listing what exists."""
    registry = _registry()
    if name not in registry:
        raise ValueError(f"unknown method {name!r}; choose one of: {', '.join(sorted(registry))}")
    cls = registry[name]
    try:
        return cls(**params)
    except TypeError as err:
        takes = ", ".join(sorted(policy_fields(name)))
        raise ValueError(f"bad parameters for method {name!r} ({err}); it takes: {takes}") from None
