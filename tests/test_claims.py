"""The claim record and the over-seeds summary."""

import math

import pytest

from tools.paper.claims import check_claims, claim, over_seeds


def test_claim_holds_is_computed_and_kept():
    errors = {"without": 0.10, "with": 0.06}
    record = claim("post-kick error lower with adaptation", "lower", errors["with"],
                   errors["with"] < errors["without"])
    assert record == {"name": "post-kick error lower with adaptation", "paper": "lower", "ours": 0.06, "holds": True}
    assert check_claims([record]) == [record]


def test_claim_refuses_a_missing_number():
    with pytest.raises(ValueError, match="no number"):
        claim("x", "y", math.nan, False)


def test_check_claims_names_a_bad_record():
    with pytest.raises(ValueError, match="lacks"):
        check_claims([{"name": "x", "paper": "y", "ours": 1.0}], "results/impulse.json")
    with pytest.raises(ValueError, match="not a bool"):
        check_claims([{"name": "x", "paper": "y", "ours": 1.0, "holds": "yes"}])


def test_over_seeds():
    summary = over_seeds([1.0, 2.0, 3.0])
    assert summary["mean"] == 2.0 and summary["std"] == 1.0 and summary["n"] == 3
    assert over_seeds([4.0])["std"] == 0.0
    with pytest.raises(ValueError):
        over_seeds([1.0, math.inf])
