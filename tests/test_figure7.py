"""Figure 7's sway numbers on a synthetic lateral error with a known decay, its claims, and one short closed loop."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from adapter.policy import OperatorSwitches
from common.timing import ADAPTER_PERIOD_S
from tools.paper import figure7, figure7_sway
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment
from tools.paper.slosh_on_robot import band_envelope

FREQUENCY_HZ = 2.4
AMPLITUDE_MPS = 0.04
DECAY_S = 1.5


def synthetic_error(amplitude: float = AMPLITUDE_MPS) -> tuple[np.ndarray, np.ndarray]:
    """A decaying sway at FREQUENCY_HZ after each pulse's end, nothing else."""
    t = np.arange(0.0, figure7_sway.DURATION_S, ADAPTER_PERIOD_S)
    error = np.zeros_like(t)
    for start in figure7_sway.PULSE_TIMES_S:
        after = t - (start + figure7_sway.PULSE_WIDTH_S)
        ring = (after >= 0) & (t < start + 5.0)
        error[ring] += amplitude * np.exp(-after[ring] / DECAY_S) * np.sin(2 * np.pi * FREQUENCY_HZ * after[ring])
    return t, error


def test_sway_decay_and_duration_of_a_known_decaying_oscillation():
    t, error = synthetic_error()
    threshold = 0.005
    pulses = figure7_sway.pulse_sway(t, figure7_sway.sway_envelope(t, error, FREQUENCY_HZ), threshold)
    assert len(pulses) == len(figure7_sway.PULSE_TIMES_S)
    expected_sway = DECAY_S * math.log(AMPLITUDE_MPS / threshold)  # 3.1 s
    expected_amplitude = np.mean(AMPLITUDE_MPS * np.exp(-np.linspace(*figure7_sway.AMPLITUDE_WINDOW_S, 100) / DECAY_S))
    for pulse in pulses[:3]:
        assert pulse["decay_time_constant_s"] == pytest.approx(DECAY_S, rel=0.15)
        assert pulse["sway_s"] == pytest.approx(expected_sway, abs=0.25)
        assert pulse["amplitude_mps"] == pytest.approx(expected_amplitude, rel=0.15)
        assert not pulse["censored"]


def test_claims_follow_the_numbers():
    t, error = synthetic_error()
    quiet_t, small = synthetic_error(amplitude=AMPLITUDE_MPS / 4)
    base = {"time_s": t, "true_vy": error, "u_vy": np.zeros_like(t)}
    adapted = {"time_s": quiet_t, "true_vy": small, "u_vy": np.zeros_like(t)}
    scores = {label: [{"seed": 0, "fell": False, **figure7_sway.score_run(arrays, FREQUENCY_HZ, 0.005)}]
              for label, arrays in (("without", base), ("with", adapted))}
    conditions = {"standing": {label: figure7._summary(scores[label], 0) for label in scores}}
    by_name = {c["name"]: c for c in figure7._claims(conditions)}
    sway = by_name["standing: sway lasts at least 2 s after a lateral pulse without adaptation"]
    assert sway["holds"] and sway["ours"] > 2.0
    ratio = by_name["standing: sway amplitude lower with adaptation"]
    assert ratio["holds"] and ratio["ours"] == pytest.approx(0.25, rel=0.1)


def test_a_pulse_does_not_leak_into_the_sway_before_it():
    t = np.arange(0.0, figure7_sway.DURATION_S, ADAPTER_PERIOD_S)
    in_pulse = np.any([(t >= k) & (t < k + figure7_sway.PULSE_WIDTH_S) for k in figure7_sway.PULSE_TIMES_S], axis=0)
    error = np.where(in_pulse, -0.3, 0.0)  # the robot lags the pulse, and nothing sways after it
    pulses = figure7_sway.pulse_sway(t, figure7_sway.sway_envelope(t, error, FREQUENCY_HZ), 0.005)
    assert [p["sway_s"] for p in pulses] == [figure7_sway.RETURN_S] * len(pulses)
    assert max(p["amplitude_mps"] for p in pulses) < 1e-6


@dataclass(frozen=True)
class OnePulse:
    """Trot in place with one lateral command pulse of Figure 7's size and width at PULSE_AT_S."""

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at time t."""
        in_pulse = PULSE_AT_S <= t < PULSE_AT_S + figure7_sway.PULSE_WIDTH_S
        return np.array([0.0, 0.0, figure7.PULSE_VY_MPS if in_pulse else 0.0]), OperatorSwitches()


PULSE_AT_S = 2.0  # after the harm guard's settling (1 s hold, 0.5 s fade-in)
SCORED_S = (1.0, 2.0)  # after the pulse's end: the first half of Figure 7's amplitude window


def _sway_after_pulse(policy: str, policy_config: dict | None = None) -> float:
    """Mean envelope of the lateral sway (Figure 7's band) 1-3 s after the pulse, m/s."""
    end = PULSE_AT_S + figure7_sway.PULSE_WIDTH_S
    run = ExperimentRun(policy, OnePulse(), end + SCORED_S[1], 0, figure7.SCENARIO, policy_config=policy_config)
    arrays, fell = run_experiment(run)
    assert not fell
    after = arrays["time_s"] >= end
    t, error = arrays["time_s"][after] - end, (arrays["true_vy"] - arrays["u_vy"])[after]
    envelope = band_envelope(error, figure7.sloshing_frequency_hz(), 1.0 / ADAPTER_PERIOD_S)
    return float(envelope[(t >= SCORED_S[0]) & (t < SCORED_S[1])].mean())


def test_adaptation_no_longer_sets_the_water_sloshing_after_a_command_pulse():
    """The old MPC (full rate through command changes) doubles the sway; the default lowers it."""
    without = _sway_after_pulse("passthrough")
    old = _sway_after_pulse("mpc", {"mpc": {"command_change_offset_rate": None}})
    new = _sway_after_pulse("mpc")
    assert old > 1.5 * without  # the defect this guards against is still reproduced by the old path
    assert new < without


def test_the_threshold_comes_from_the_undisturbed_run_and_the_previous_measure_stays_an_option():
    t, sway = synthetic_error()
    start_up = np.where(t < 4.5, 0.03 * np.sin(2 * np.pi * FREQUENCY_HZ * t), 0.0)  # water still sloshing early
    quiet = 0.004 * np.sin(2 * np.pi * FREQUENCY_HZ * t)  # the undisturbed trot's own level in the band
    runs = {"without": sway + start_up + quiet, figure7_sway.UNDISTURBED: start_up + quiet}
    outputs = {(0, "standing", label): ({"time_s": t, "true_vy": v, "u_vy": np.zeros_like(t)}, False)
               for label, v in runs.items()}
    current = figure7_sway.sway_threshold(outputs, 0, "standing", FREQUENCY_HZ, "current")
    previous = figure7_sway.sway_threshold(outputs, 0, "standing", FREQUENCY_HZ, "previous")
    assert current == pytest.approx(2 * 0.004, rel=0.1)  # twice the quiet level, the start-up left out
    assert previous > 5 * current  # the earlier floor window (2-4 s) sees the start-up's sloshing
    with pytest.raises(ValueError, match="unknown sway measure"):
        figure7.run([0], measure="newest", plot_path=None)


def _conditions(amplitude_ratio: float, error_ratio: float) -> dict:
    """Figure 7 summaries of one condition with the given with / without ratios."""
    def summary(amplitude, error):
        return {"amplitude_mps": {"mean": amplitude}, "mean_error_after_pulse": {"mean": error}, "falls": 0}
    return {"conditions": {"standing": {"without": summary(0.01, 0.1),
                                        "with": summary(0.01 * amplitude_ratio, 0.1 * error_ratio)}}}


def test_validation_claims_fail_on_a_box_where_adaptation_makes_the_sway_worse():
    from tools.paper import figure7_validation as validation

    tuned = validation.ratios(_conditions(0.85, 0.82))
    worse = validation.box_claims("small", 2.73, validation.ratios(_conditions(1.4, 0.9)), tuned)
    by_label = {record["name"].rsplit(": ", 1)[1]: record for record in worse}
    assert not by_label["amplitude lower with adaptation"]["holds"]
    assert by_label["paper_measure lower with adaptation"]["holds"]
    assert "tuned case (seed 0, tuned box): 0.850" in by_label["amplitude lower with adaptation"]["detail"]
    assert [seed + validation.SEED_OFFSET for seed in (0, 1, 2)] == [3, 4, 5]  # never the tuned seed 0
