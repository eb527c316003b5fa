"""Reading the scenario TOML of a run (the file the supervisor names in ``PUMA_SCENARIO``)."""

from __future__ import annotations

import math
import tomllib
from typing import Any, Optional, Sequence

from .messages import N_JOINTS

_MISSING = object()


def load_scenario(path: str) -> dict:
    """The scenario file at ``path``, parsed."""
    with open(path, "rb") as f:
        return tomllib.load(f)


def get(scenario: dict, dotted: str, default: Any = None) -> Any:
    """The value at ``dotted`` (e.g. ``"controller.pd.kp"``), ``default`` if any part is
    missing."""
    node: Any = scenario
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def joint_vector(
    scenario: dict, dotted: str, default: Optional[Sequence[float]] = None
) -> list:
    """Six finite floats at ``dotted`` (a number is repeated for every joint), or a copy of
    ``default`` when absent; ``ValueError`` for anything else."""
    v = get(scenario, dotted, _MISSING)
    if v is _MISSING:
        if default is None:
            raise ValueError(f"scenario: {dotted} is missing")
        return [float(x) for x in default]
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v] * N_JOINTS
    if (
        not isinstance(v, list)
        or len(v) != N_JOINTS
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
    ):
        raise ValueError(f"scenario: {dotted} must be {N_JOINTS} numbers, not {v!r}")
    out = [float(x) for x in v]
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"scenario: {dotted} must be finite, not {v!r}")
    return out


def dt_s(scenario: dict) -> float:
    """The control period, s (``dt_s``; 0.001 when absent)."""
    return float(scenario.get("dt_s", 0.001))
