# The paper's Figure 6 kicks: lateral impulses through the trunk CoM over 1 ms.
disturbances:
  impulses:
    - {time_s: 5.0, impulse_ns: [0.0, 4.5, 0.0], frame: heading}
    - {time_s: 10.0, impulse_ns: [0.0, 4.5, 0.0], frame: heading}
    - {time_s: 15.0, impulse_ns: [0.0, -4.5, 0.0], frame: heading}
    - {time_s: 20.0, impulse_ns: [0.0, -4.5, 0.0], frame: heading}
