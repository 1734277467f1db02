# The earlier models, kept as a named alternative (adapter/models/clipped/, its manifest beside them):
# the MLP trained on 1,000 episodes of the clipped command distribution (|wz| <= 1, |vx| <= 1.5,
# |vy| <= 0.6), the DMDc model fitted on its errors. The default models (adapter/models/) are trained
# on the paper's 12,000-episode distribution (make models).
#   python -m adapter.adapter_process --policy mpc --policy-config config/policies/clipped_models.yaml
mlp_model: adapter/models/clipped/mlp_h10.npz
dmdc_model: adapter/models/clipped/dmdc.npz
