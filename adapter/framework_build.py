"""The framework policy's three registered factories (`mlp`, `mpc`, `mpc+finetune`) from config mappings."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from adapter.framework_config import FrameworkConfig
from adapter.framework_policy import FrameworkPolicy
from common.typed_config import from_mapping


def _build(raw: Mapping[str, Any], **defaults: Any) -> FrameworkPolicy:
    """A framework policy from a config mapping over the given defaults.

    An ``mpc`` section changes only the keys it names: the framework's own MPC bounds and rate
    limit stay unless it sets them (a bare ``MpcConfig`` would drop them).
    """
    raw = dict(raw)
    if isinstance(raw.get("mpc"), Mapping):
        raw["mpc"] = {**dataclasses.asdict(FrameworkConfig().mpc), **raw["mpc"]}
    base = from_mapping(FrameworkConfig, raw, source="adapter policy config")
    overrides = {key: value for key, value in defaults.items() if key not in raw}
    return FrameworkPolicy(dataclasses.replace(base, **overrides))


def build_mlp(raw: Mapping[str, Any]) -> FrameworkPolicy:
    """`mlp`: steady-state estimate and error only; zero tapes."""
    return _build(raw, use_mpc=False)


def build_mpc(raw: Mapping[str, Any]) -> FrameworkPolicy:
    """`mpc`: DMDc-MPC on the shipped models, no finetuning."""
    return _build(raw, use_mpc=True)


def build_mpc_finetune(raw: Mapping[str, Any]) -> FrameworkPolicy:
    """`mpc+finetune`: DMDc-MPC with both models finetuned online."""
    return _build(raw, use_mpc=True, mlp_finetune=True, dmdc_finetune=True)
