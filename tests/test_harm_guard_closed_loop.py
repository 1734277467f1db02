"""Closed loop: under an off-centre load the guard lets the framework act for most of the run (issue 16)."""

import numpy as np

from adapter.policy import StatusFlag
from tools.paper.disturbance_suite.cases import Load, folded_trunk
from tools.pipeline.closed_loop import constant_command
from tools.pipeline.experiment_runs import ExperimentRun, run_experiment

STARTUP_S = 2.0  # config/suite.yaml startup_s
# 2 kg strapped 3/5/3 cm off the trunk's centre: the stand-up leaves the robot rolled about 22 deg with
# its feet sliding, which tripped the previous guard's attitude and slip signs and held it off for 30 s.
LOAD = {"robot": {"body": folded_trunk(Load(2.0, (0.03, 0.05, 0.03)))}}


def test_the_guard_is_engaged_for_most_of_a_loaded_run_and_the_tape_acts():
    run = ExperimentRun("mpc", constant_command((0.0, 1.0, 0.0)), 8.0, 0, scenario_overrides=LOAD)
    arrays, fell = run_experiment(run)
    assert not fell
    after = arrays["time_s"] >= STARTUP_S
    disengaged = (arrays["flags"][after].astype(int) & int(StatusFlag.GUARD_DISENGAGED)) != 0
    assert 1.0 - disengaged.mean() >= 0.8
    assert np.abs(arrays["du_vx"][after]).max() > 0.01  # the tape really plays
