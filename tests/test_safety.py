"""The adapter's safety checker: one named reason per failure, from a table of limits."""

import numpy as np
import pytest

from adapter.policy import StatusFlag
from adapter.safety import AdapterSafety


def test_finite_values_within_limits_pass():
    assert AdapterSafety({"error": 3.0}).check({"error": np.array([0.1, -2.9, 0.0]), "velocity": np.ones(3)}) is None


def test_non_finite_value_is_named_and_flagged():
    fault = AdapterSafety({"error": 3.0}).check({"velocity": np.array([0.0, np.nan, 0.0])})
    assert fault.reason == "non-finite velocity" and fault.flag == StatusFlag.NAN_SEEN


def test_value_beyond_its_limit_is_named_with_the_limit():
    fault = AdapterSafety({"error": 3.0}).check({"error": np.array([0.0, 3.5, 0.0])})
    assert "error" in fault.reason and "3.0" in fault.reason and fault.flag == StatusFlag.LEARNING_FROZEN


def test_non_finite_is_reported_before_a_limit():
    fault = AdapterSafety({"error": 3.0}).check({"error": np.array([9.0, 0.0, 0.0]), "velocity": np.array([np.inf])})
    assert fault.reason == "non-finite velocity"


def test_limits_must_be_positive():
    with pytest.raises(ValueError, match="error"):
        AdapterSafety({"error": 0.0})
