"""Adapter-side safety checker: non-finite inputs and out-of-range values (Cheetah-Software SafetyChecker).

One check per named quantity against a table of limits, one reason per failure. A failure means:
zero tape this tick, learning frozen for the rest of the run, the reason reported. The checker
holds no state and knows nothing of LCM; `FrameworkPolicy` acts on its answer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from adapter.policy import StatusFlag


@dataclass(frozen=True)
class SafetyFault:
    """Why a tick failed a safety check, and the status flag that reports it."""

    reason: str
    flag: StatusFlag


class AdapterSafety:
    """Checks values by name against a table of limits on their largest magnitude."""

    def __init__(self, limits: Mapping[str, float]):
        for name, limit in limits.items():
            if not limit > 0.0:
                raise ValueError(f"safety limit {name!r} must be positive, got {limit}")
        self.limits = dict(limits)  # name -> largest |component| allowed, in the value's own unit

    def check(self, values: Mapping[str, np.ndarray]) -> SafetyFault | None:
        """The first failure among ``values`` (non-finite, then beyond its limit), or None."""
        if self._all_clear(values):
            return None
        for name, value in values.items():
            array = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(array)):
                return SafetyFault(f"non-finite {name}", StatusFlag.NAN_SEEN)
        for name, value in values.items():
            limit = self.limits.get(name)
            array = np.asarray(value, dtype=float)
            if limit is not None and array.size and np.max(np.abs(array)) > limit:
                return SafetyFault(f"{name} {np.round(array, 2).tolist()} beyond {limit}", StatusFlag.LEARNING_FROZEN)
        return None

    def _all_clear(self, values: Mapping[str, np.ndarray]) -> bool:
        """The common case in two numpy calls a value: all finite (a finite sum) and within limits.

        False only means "look closer": a sum can overflow, and ``check`` then names what failed, if anything.
        """
        for name, value in values.items():
            array = np.asarray(value, dtype=float)
            limit = self.limits.get(name)
            if limit is None:
                if not math.isfinite(array.sum()):
                    return False
            elif array.size and not np.abs(array).max() <= limit:  # NaN compares False
                return False
        return True
