# Operator timeline (tools/operate/operator_timeline.py): each entry holds from its t (robot time, s) until the next.
# Despite its name it is 1 m/s only from 2 s to 8 s: forward 0.5, then 1.0, then 0.5 m/s to the end. With the
# kicks of config/scenarios/impulses_fig6.yaml (make demo, the link sweep) the kick at 5 s lands at 1.0 m/s
# and those at 10, 15 and 20 s at 0.5 m/s; Figure 6's own forward trot holds 1.0 m/s (tools/paper/figure6.py).
# command: [yaw rate rad/s, forward m/s, lateral m/s]; optional flags: list of
# adaptation_enable, mlp_finetune, dmdc_finetune, estop (or the bit field as an integer).
- {t: 0.0, command: [0.0, 0.5, 0.0]}
- {t: 2.0, command: [0.0, 1.0, 0.0]}
- {t: 8.0, command: [0.0, 0.5, 0.0]}
