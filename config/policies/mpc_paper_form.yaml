# The paper's form of the DMDc-MPC (adapter/dmdc_mpc.py MpcConfig.fix_first_step): du_0 is fixed to the
# offset the robot plays now (du_0 = du_t), so the MPC plans only the steps a late tape can still change.
# The default is the free form: over LCM in real time on this host it tracked better after the Figure 6
# kicks (results/impulse.json). The other MPC settings keep the framework's defaults.
mpc:
  fix_first_step: true
