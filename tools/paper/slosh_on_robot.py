"""How fast the water's sloshing dies out on the trotting robot, against the box alone.

    python -m tools.paper.slosh_on_robot [--scenario config/scenarios/water_box.yaml] [--seed 0]

The robot trots in place under the base controller alone; one lateral command pulse of Figure 7
sets the water sloshing. The sloshing mass's lateral displacement (ground truth of the model, not
something the controller sees) is band-passed around the lateral mode, and its envelope's decay
time constant on the robot is compared with the box alone, 1 / (zeta omega1). A shorter time on
the robot means the base controller takes energy out of the water. Also given: the largest lateral
velocity sway momentum exchange alone could give the robot, m1 omega1 x_peak / m_total.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from scipy import signal

from robot_sim.payload import slosh_model
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation

PULSE_START_S = 2.0
PULSE_WIDTH_S = 0.5
PULSE_VY_MPS = 0.4
DURATION_S = 8.0
FIT_WINDOW_S = (1.0, 4.0)  # after the pulse ends
# Band of the sway: [0.75, 1.25] x the sloshing frequency (1.8-3.0 Hz for the shipped box), 4th-order
# Butterworth edges. It holds the coupled robot-water mode (2.4-2.7 Hz) and keeps out the trot's own
# lateral line at its step frequency (3.7-4 Hz, 18 mm/s at 0.8 m/s), which the earlier band
# ([0.6, 1.4] x, 2nd order; BAND_WIDE) let through at about half its size.
BAND_HALF_WIDTH = 0.25
BAND_ORDER = 4
BAND_WIDE = (0.4, 2)  # (half width, order) of the earlier band, kept as an option


def band_envelope(values: np.ndarray, frequency_hz: float, sample_rate_hz: float,
                  half_width: float = BAND_HALF_WIDTH, order: int = BAND_ORDER) -> np.ndarray:
    """Envelope (Hilbert) of ``values`` band-passed zero-phase at [1 - w, 1 + w] x ``frequency_hz``."""
    band = [(1 - half_width) * frequency_hz, (1 + half_width) * frequency_hz]
    sos = signal.butter(order, band, btype="bandpass", fs=sample_rate_hz, output="sos")
    pad = min(len(values) - 1, 3 * (2 * len(sos) + 1))  # scipy's default pad, shortened for short pieces
    return np.abs(signal.hilbert(signal.sosfiltfilt(sos, values, padlen=pad)))


def water_decay(scenario_path: str, seed: int = 0, lateral_mps: float = PULSE_VY_MPS) -> dict:
    """Decay time constant of the sloshing on the robot and alone, and the momentum bound of the sway."""
    scenario = load_scenario(scenario_path)
    box = scenario.disturbances.water_box
    if not box.enabled:
        raise ValueError(f"{scenario_path}: the water box is not enabled")
    model = slosh_model(box)
    sim = build_simulation(scenario, seed)
    sim.reset()
    address = sim.plant.model.joint("slosh_y").qposadr[0]
    dt = sim.control_dt
    steps = int(round(DURATION_S / dt))
    displacement = np.empty(steps)
    for step in range(steps):
        in_pulse = PULSE_START_S <= step * dt < PULSE_START_S + PULSE_WIDTH_S
        sim.step(np.array([0.0, 0.0, lateral_mps if in_pulse else 0.0]))
        displacement[step] = sim.plant.data.qpos[address]
    frequency = model.mode_y.frequency_hz
    envelope = band_envelope(displacement, frequency, 1.0 / dt)
    after = np.arange(steps) * dt - (PULSE_START_S + PULSE_WIDTH_S)
    fit = (after >= FIT_WINDOW_S[0]) & (after < FIT_WINDOW_S[1])
    slope = np.polyfit(after[fit], np.log(np.maximum(envelope[fit], 1e-12)), 1)[0]
    omega = 2 * math.pi * frequency
    peak = float(envelope[after >= 0].max())
    total_mass = float(np.sum(sim.plant.model.body_mass))
    return {"slosh_y_hz": frequency,  # decay times: None when there is no decay
            "decay_alone_s": 1.0 / (box.damping_ratio * omega) if box.damping_ratio else None,
            "decay_on_robot_s": float(-1.0 / slope) if slope < 0 else None,
            "effective_damping_ratio_on_robot": float(-slope / omega),
            "peak_displacement_m": peak, "momentum_bound_sway_mps": model.slosh_mass_kg * omega * peak / total_mass}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: print the numbers as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="config/scenarios/water_box.yaml")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(json.dumps(water_decay(args.scenario, args.seed), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
