"""Figure 6's over-the-wire case: robot and adapter as two LCM processes, recorded on the robot side."""

from __future__ import annotations

import numpy as np

from lcm_process_support import private_url, require_multicast
from tools.pipeline.impulse_protocol import PAPER_FORMS
from tools.paper.impulse_wire import at_adapter_ticks, run_case


def test_a_short_lockstep_case_records_truth_and_command_and_the_robot_counters():
    url = private_url()
    require_multicast(url)
    impulses = [{"time_s": 1.0, "impulse_ns": [0.0, 4.5, 0.0], "frame": "heading"}]
    arrays, counters = run_case(command=(0.0, 1.0, 0.0), impulses=impulses, policy="mpc",
                                policy_config=PAPER_FORMS["paper"], seed=0, duration_s=2.0, mode="lockstep", url=url)
    assert counters["exit_status"] == 0 and counters["fell"] is False
    assert counters["tapes_accepted"] > 50 and counters["overruns"] is not None
    ticks = at_adapter_ticks(arrays)
    assert 90 <= ticks["time_s"].size <= 101  # 2 s at 50 Hz
    assert np.all(ticks["u_vx"][1:] == 1.0)  # the timeline's command, after the first state
    after_kick = (ticks["time_s"] > 1.0) & (ticks["time_s"] < 1.3)
    assert np.abs(ticks["true_vy"][after_kick]).max() > 0.2  # the kick is in the recorded truth


def test_wire_ground_truth_is_stamped_with_its_own_time():
    """Lockstep passthrough over the wire sees the kick at the same instant as the same run in process."""
    from tools.pipeline.closed_loop import constant_command
    from tools.pipeline.experiment_runs import ExperimentRun, run_experiment

    url = private_url()
    require_multicast(url)
    impulses = [{"time_s": 1.0, "impulse_ns": [0.0, 4.5, 0.0], "frame": "heading"}]
    local, _ = run_experiment(ExperimentRun("passthrough", constant_command((0.0, 1.0, 0.0)), 1.2, 0,
                                            scenario_overrides={"disturbances": {"impulses": impulses}}))
    arrays, _ = run_case(command=(0.0, 1.0, 0.0), impulses=impulses, policy="passthrough", policy_config=None,
                         seed=0, duration_s=1.2, mode="lockstep", url=url)
    wire = at_adapter_ticks(arrays)
    at_kick = [int(np.argmin(np.abs(times - 1.0))) for times in (local["time_s"], wire["time_s"])]
    # the state at 1.0 s already carries the kick (+0.5 m/s); a truth one tick stale would still show the
    # velocity before it. The two runs differ only in the first tick's command.
    assert abs(local["true_vy"][at_kick[0]] - wire["true_vy"][at_kick[1]]) < 0.1
