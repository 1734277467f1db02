# The paper's Figure 4 run: forward at 1 m/s under g_y = 1.5 sin(2 pi t / 3) (scenario
# config/scenarios/gravity_fig4.yaml); MLP finetuning from 10 s, DMDc-MPC and DMDc updates from 20 s.
# Use with an adapter policy that follows the switches (config/policies/follow_switches.yaml).
- {t: 0.0, command: [0.0, 1.0, 0.0]}
- {t: 10.0, command: [0.0, 1.0, 0.0], flags: [mlp_finetune]}
- {t: 20.0, command: [0.0, 1.0, 0.0], flags: [mlp_finetune, adaptation_enable, dmdc_finetune]}
