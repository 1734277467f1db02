# Framework policy options (adapter/framework_policy.py FrameworkConfig): the operator timeline's
# flags adaptation_enable, mlp_finetune and dmdc_finetune switch the MPC and each finetuning on and off.
follow_switches: true
