"""Figure 6's over-the-wire case: robot and adapter as two LCM processes, recorded on the robot side."""

from __future__ import annotations

import numpy as np

from lcm_process_support import private_url, require_multicast
from tools.figure6 import PAPER_FORMS
from tools.impulse_wire import at_adapter_ticks, run_case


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
