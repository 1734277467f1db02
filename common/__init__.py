"""What the robot process and the adapter process share and neither owns.

Typed config, LCM URL and self-test, link profiles, the stop flag, the adapter period and the
process skeleton. `robot_sim/` and `adapter/` may import this package and `lcm_types/`, never
each other or `tools/` (`tests/test_layers.py` enforces it with import-linter).
"""
