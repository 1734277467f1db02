# Figure 4 over the wire with the MLP filter matched to the paper's behaviour (README, Figure 4;
# python -m tools.paper.figure4 derives it): R2 = |psi|^2 R1 (1 - k) / k^2 = 2.30 for the measured feature
# energy |psi|^2 = 17.2 and R1 = 1e-3, so that the filter follows 90 % of the 0.33 Hz sway.
# The operator timeline's flags switch the MPC and each finetuning (config/timelines/gravity_fig4.yaml).
# Pairing and reference are the defaults (compensated pairing, nominal reference): the learnt sway
# is counteracted by the steady-state offset du_ss (results/gravity.json, run "matched").
follow_switches: true
mlp_filter:
  measurement_noise: 2.30
