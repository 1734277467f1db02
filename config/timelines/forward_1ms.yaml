# Operator timeline (tools/operate/operator_timeline.py): each entry holds from its t (robot time, s) until the next.
# command: [yaw rate rad/s, forward m/s, lateral m/s]; optional flags: list of
# adaptation_enable, mlp_finetune, dmdc_finetune, estop (or the bit field as an integer).
- {t: 0.0, command: [0.0, 0.5, 0.0]}
- {t: 2.0, command: [0.0, 1.0, 0.0]}
- {t: 8.0, command: [0.0, 0.5, 0.0]}
