# State estimator noise and period (robot_sim/linear_kf.py). Published values: mini-cheetah-defaults.yaml.
{dt_s: 0.002, imu_process_noise_position: 0.02, imu_process_noise_velocity: 0.02, foot_process_noise_position: 0.002,
  foot_sensor_noise_position: 0.001, foot_sensor_noise_velocity: 0.1, foot_height_sensor_noise: 0.001, trust_window: 0.2,
  high_suspect_number: 100.0, initial_covariance: 100.0}
