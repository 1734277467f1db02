"""MLP finetuning in closed loop with the shipped models: it must not drag the robot off its command.

The old pairing (features of the operator's command, updates from the first tick) learnt the
start-up acceleration as the steady state and, identifying inside its own loop, kept it: with the
harm guard off (so nothing hides it) the robot ran at 0.90 m/s over 4-8 s against 1 m/s commanded,
du at -0.07. The guard is off here on purpose: the test is about the finetuning, not the guard.
"""


from adapter.policy import make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.pipeline.closed_loop import constant_command, run_closed_loop

DURATION_S = 8.0
WINDOW_START_S = 4.0
MAX_SPEED_ERROR_MPS = 0.05  # base controller alone: about 0.017 slow at 1 m/s; the old pairing: 0.10
MAX_BRAKING_MPS = 0.03  # mean du_vx may not hold the robot back by more than this (old pairing: 0.07)


def test_finetuning_from_the_first_tick_keeps_the_trot_at_its_command():
    sim = build_simulation(load_scenario(), seed=0)
    sim.reset()
    policy = make_policy("mpc+finetune", {"harm_guard": {"enabled": False}})
    record, fell = run_closed_loop(sim, policy, constant_command([0.0, 1.0, 0.0]), DURATION_S)
    assert not fell
    arrays = record.arrays()
    window = arrays["time_s"] >= WINDOW_START_S
    speed_error = abs(arrays["true_vx"][window].mean() - 1.0)
    braking = -arrays["du_vx"][window].mean()
    print(f"speed error {speed_error:.4f} m/s, mean du_vx {-braking:+.4f} m/s")
    assert speed_error < MAX_SPEED_ERROR_MPS
    assert braking < MAX_BRAKING_MPS
