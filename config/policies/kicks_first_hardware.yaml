# Scripted kick tapes for a first DMDc collection on a real robot (tools/pipeline/kick_tapes.py KickTapeConfig):
# a quarter of the simulator's kick amplitudes (0.5 rad/s, 0.4, 0.3 m/s), every sample inside 0.9 of
# config/safety.yaml's du and du-rate limits. Raise amplitude_scale once the robot shrugs these off.
amplitude_scale: 0.25
seed: 0
