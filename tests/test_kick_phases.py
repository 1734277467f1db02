"""Figure 6's kicks: each seed lands them at its own gait phase, the same on both paths."""

from __future__ import annotations

import json

import numpy as np

from tools.paper import figure6
from tools.pipeline.impulse_protocol import KICK_TIMES_S, impulse_schedule, kick_response, kick_times, trot_period_s


def test_each_seed_delays_each_kick_by_part_of_one_gait_cycle_on_the_control_grid():
    period = trot_period_s()
    assert abs(period - 0.26) < 1e-12
    assert kick_times(None) == KICK_TIMES_S
    phases = []
    for seed in range(20):
        times = kick_times(seed)
        assert times == kick_times(seed)  # reproducible
        delays = np.subtract(times, KICK_TIMES_S)
        assert np.all(delays >= 0.0) and np.all(delays < period)
        assert np.allclose(delays / 0.002, np.round(delays / 0.002), atol=1e-6)
        phases.append(delays)
    phases = np.concatenate(phases)
    # spread over the cycle, not bunched: 80 draws cover at least 4 of the 5 fifths of it
    assert len(set((phases / period * 5).astype(int))) >= 4
    assert kick_times(0) != kick_times(1)


def test_the_schedule_and_the_score_use_the_seeds_kick_times():
    seed = 3
    schedule = impulse_schedule("vy", seed)
    assert [kick["time_s"] for kick in schedule] == list(kick_times(seed))
    assert [kick["impulse_ns"][1] for kick in schedule] == [4.5, 4.5, -4.5, -4.5]
    t = np.round(np.arange(0.0, 24.0, 0.02), 6)
    error = np.zeros_like(t)
    first = kick_times(seed)[0]
    error[(t >= first) & (t < first + 0.1)] = 1.0  # an error that starts at the seeded kick, not at 5 s
    arrays = {"time_s": t, "true_vy": error, "u_vy": np.zeros_like(t)}
    seeded = kick_response(arrays, "vy", kick_times(seed))
    nominal = kick_response(arrays, "vy")
    assert seeded["peak"][0] == 1.0 and seeded["mean"][0] > 0.0
    assert seeded["mean"][0] >= nominal["mean"][0]


def test_the_wire_cache_reuses_only_runs_made_with_the_same_kicks(tmp_path):
    cache = tmp_path / "cases.jsonl"
    common = {"policy": "mpc", "mode": "realtime", "duration_s": figure6.DURATION_S, "delay_ms": 0.0,
              "score": {"mean_avg": 0.1}}
    records = [{"key": ["forward_trot", "free", 0], "kicks_s": list(kick_times(0)), **common},
               {"key": ["forward_trot", "free", 1], "kicks_s": list(KICK_TIMES_S), **common},  # old fixed kicks
               {"key": ["forward_trot", "paper", 2], **common}]  # written before kicks were recorded
    cache.write_text("\n".join(json.dumps(record) for record in records) + "\n")
    done = figure6._read_cache(cache, "mpc", "realtime")
    assert list(done) == [("forward_trot", "free", 0)]


def test_the_wire_cache_keeps_runs_of_the_two_schedulers_apart(tmp_path):
    cache = tmp_path / "cases.jsonl"
    record = {"key": ["turn", "without", 0], "kicks_s": list(kick_times(0)), "policy": "mpc", "mode": "realtime",
              "duration_s": figure6.DURATION_S, "delay_ms": 0.0, "realtime_scheduling": True,
              "score": {"mean_avg": 0.1}}
    cache.write_text(json.dumps(record) + "\n")
    assert list(figure6._read_cache(cache, "mpc", "realtime", realtime_scheduling=True)) == [("turn", "without", 0)]
    assert figure6._read_cache(cache, "mpc", "realtime", realtime_scheduling=False) == {}
    assert figure6.wire_scheduling("lockstep") is False  # only real time takes SCHED_FIFO
