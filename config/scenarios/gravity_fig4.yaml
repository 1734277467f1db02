# The paper's Figure 4 sim-to-sim test: g = [0, 1.5 sin(2 pi t / 3), -9.81] m/s^2.
disturbances:
  gravity:
    enabled: true
    base_mps2: [0.0, 0.0, -9.81]
    amplitude_mps2: [0.0, 1.5, 0.0]
    period_s: 3.0
