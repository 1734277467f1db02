"""The paper's experiments in simulation, with numbers and plots (in process, lockstep-equivalent).

    python -m tools.experiments impulse    # Figure 6: impulse rejection, without and with adaptation
    python -m tools.experiments gravity    # Figure 4: time-varying gravity, finetuning switched on at 10 s and 20 s
    python -m tools.experiments water      # Figure 7: box of water, sudden lateral commands
    python -m tools.experiments all

Each writes `results/<name>.json` and `results/<name>.png`. The policies are the adapter's own
(`passthrough`, `mpc`, `mpc+finetune`) with the shipped models; the robot runs through the same
command mux as the robot process.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

from adapter.policy import OperatorSwitches, make_policy
from robot_sim.scenario import load_scenario
from robot_sim.simulation import build_simulation
from tools.closed_loop import ADAPTER_PERIOD_S, run_closed_loop

RESULTS = pathlib.Path("results")
KICK_TIMES_S = (5.0, 10.0, 15.0, 20.0)
KICK_NS = 4.5
RESPONSE_WINDOW_S = 2.0  # after each kick: peak and mean tracking error
# Figure 6 operating points: command [wz, vx, vy] and the axis the impulse pushes along.
OPERATING_POINTS = {
    "lateral_trot": ((0.0, 0.0, 0.33), "vx"),
    "forward_trot": ((0.0, 1.0, 0.0), "vy"),
    "turn": ((0.33, 1.0, 0.0), "vy"),
}


def _impulses(axis: str) -> list[dict]:
    """The paper's kicks: +J at 5 and 10 s, -J at 15 and 20 s, along the robot's x or y."""
    direction = np.array([1.0, 0.0, 0.0]) if axis == "vx" else np.array([0.0, 1.0, 0.0])
    signs = (1.0, 1.0, -1.0, -1.0)
    return [{"time_s": t, "impulse_ns": (s * KICK_NS * direction).tolist(), "frame": "heading"}
            for t, s in zip(KICK_TIMES_S, signs)]


def _run(policy_name: str, scenario_overrides: dict, schedule, duration_s: float, seed: int = 0,
         scenario_path: str | None = None, policy_config: dict | None = None) -> tuple[dict, bool]:
    """One in-process run; returns the 50 Hz arrays and whether the robot fell."""
    sim = build_simulation(load_scenario(scenario_path, overrides=scenario_overrides), seed)
    sim.reset()
    record, fell = run_closed_loop(sim, make_policy(policy_name, policy_config), schedule, duration_s)
    return record.arrays(), fell


def kick_response(arrays: dict, axis: str) -> dict:
    """Peak and mean absolute tracking error along ``axis`` in the window after each kick."""
    t = arrays["time_s"]
    error = np.abs(arrays[f"true_{axis}"] - arrays[f"u_{axis}"])
    peaks, means = [], []
    for kick in KICK_TIMES_S:
        window = (t >= kick) & (t < kick + RESPONSE_WINDOW_S)
        peaks.append(float(error[window].max()))
        means.append(float(error[window].mean()))
    return {"peak": peaks, "mean": means, "peak_avg": float(np.mean(peaks)), "mean_avg": float(np.mean(means))}


def impulse(seed: int = 0, policy: str = "mpc") -> dict:
    """Figure 6: tracking error along the kick, base controller alone vs with the framework."""
    results, curves = {}, {}
    for name, (command, axis) in OPERATING_POINTS.items():
        schedule = lambda t, c=np.array(command): (c, OperatorSwitches())  # noqa: E731
        overrides = {"disturbances": {"impulses": _impulses(axis)}}
        row = {}
        for label, policy_name in (("without", "passthrough"), ("with", policy)):
            arrays, fell = _run(policy_name, overrides, schedule, 24.0, seed)
            row[label] = {"fell": fell, **kick_response(arrays, axis)}
            curves[(name, label)] = (arrays["time_s"], np.abs(arrays[f"true_{axis}"] - arrays[f"u_{axis}"]))
        row["reduction_of_mean_error"] = 1.0 - row["with"]["mean_avg"] / row["without"]["mean_avg"]
        results[name] = {"command": command, "axis": axis, **row}
    _plot_grid(curves, list(OPERATING_POINTS), "error along the kick (m/s)",
               "Impulse rejection: without (top) and with (bottom) adaptation", RESULTS / "impulse.png")
    return results


def gravity(seed: int = 0) -> dict:
    """Figure 4: g_y = 1.5 sin(2 pi t / 3); MLP finetuning from 10 s, DMDc-MPC with DMDc updates from 20 s."""
    command = np.array([0.0, 1.0, 0.0])

    def schedule(t: float):
        return command, OperatorSwitches(adaptation_enable=t >= 20.0, mlp_finetune=t >= 10.0,
                                         dmdc_finetune=t >= 20.0)

    arrays, fell = _run("mpc+finetune", {}, schedule, 40.0, seed, "config/scenarios/gravity_fig4.yaml",
                        {"follow_switches": True})
    t = arrays["time_s"]

    def rms(name, start, stop):
        window = (t >= start) & (t < stop)
        return float(np.sqrt(np.mean(arrays[name][window] ** 2)))

    def estimate_error(start, stop):
        window = (t >= start) & (t < stop)
        return float(np.sqrt(np.mean((arrays["vss_vy"][window] - arrays["true_vy"][window]) ** 2)))

    phases = {"base_only_5_10s": (5, 10), "mlp_finetune_15_20s": (15, 20), "adapting_30_40s": (30, 40)}
    result = {
        "fell": fell,
        "lateral_velocity_rms": {k: rms("true_vy", *w) for k, w in phases.items()},
        "steady_state_estimate_vs_true_vy_rms": {k: estimate_error(*w) for k, w in phases.items()},
        "mlp_gain_final": float(arrays["mlp_gain"][-1]), "dmdc_gain_final": float(arrays["dmdc_gain"][-1]),
        "paper_gains": {"mlp": 0.025, "dmdc": 0.0015},
    }
    _plot_gravity(arrays, RESULTS / "gravity.png")
    return result


def water(seed: int = 0, policy: str = "mpc") -> dict:
    """Figure 7: box of water; sudden lateral command pulses at rest and at 0.8 m/s forward."""
    pulse = (0.0, 0.0, 0.4)
    results, curves = {}, {}
    for name, forward in (("standing", 0.0), ("forward_0.8", 0.8)):
        def schedule(t, forward=forward):
            in_pulse = any(k <= t < k + 0.5 for k in KICK_TIMES_S)
            return np.array([0.0, forward, 0.0]) + (np.array(pulse) if in_pulse else 0.0), OperatorSwitches()

        row = {}
        for label, policy_name in (("without", "passthrough"), ("with", policy)):
            arrays, fell = _run(policy_name, {}, schedule, 24.0, seed, "config/scenarios/water_box.yaml")
            error = _moving_average(np.abs(arrays["true_vy"] - arrays["u_vy"]), 0.5)
            settled = np.array([error[(arrays["time_s"] >= k + 0.5) & (arrays["time_s"] < k + 3.0)].mean()
                                for k in KICK_TIMES_S])
            row[label] = {"fell": fell, "mean_error_after_pulse": settled.tolist(), "mean": float(settled.mean())}
            curves[(name, label)] = (arrays["time_s"], error)
        row["reduction_of_mean_error"] = 1.0 - row["with"]["mean"] / row["without"]["mean"]
        results[name] = row
    _plot_grid(curves, ["standing", "forward_0.8"], "|v_y - u_y|, 0.5 s mean (m/s)",
               "Box of water: without (top) and with (bottom) adaptation", RESULTS / "water.png")
    return results


def _moving_average(values: np.ndarray, window_s: float) -> np.ndarray:
    """Trailing moving average over ``window_s`` of a 50 Hz signal."""
    width = max(1, int(round(window_s / ADAPTER_PERIOD_S)))
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    counts = np.minimum(np.arange(1, len(values) + 1), width)
    return (cumulative[1:] - cumulative[np.maximum(np.arange(1, len(values) + 1) - width, 0)]) / counts


def _plot_grid(curves: dict, columns: list[str], ylabel: str, title: str, path: pathlib.Path) -> None:
    """Rows without / with adaptation, one column per condition, shared y."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, len(columns), figsize=(5 * len(columns), 6), sharey=True, squeeze=False)
    for c, name in enumerate(columns):
        for r, label in enumerate(("without", "with")):
            t, error = curves[(name, label)]
            axes[r, c].plot(t, error, lw=0.8, color="tab:blue" if r == 0 else "tab:green")
            axes[r, c].set_title(f"{name}, {label} adaptation")
            axes[r, c].grid(alpha=0.3)
        axes[1, c].set_xlabel("time (s)")
    for r in range(2):
        axes[r, 0].set_ylabel(ylabel)
    figure.suptitle(title)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)


def _plot_gravity(arrays: dict, path: pathlib.Path) -> None:
    """Estimated steady-state and true lateral velocity, with the switch times marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    t = arrays["time_s"]
    axes[0].plot(t, arrays["true_vy"], color="tab:orange", lw=0.8, label="true v_y")
    axes[0].plot(t, arrays["vss_vy"], color="tab:blue", lw=1.0, label="MLP steady-state estimate")
    axes[0].set_ylabel("lateral velocity (m/s)")
    axes[1].semilogy(t, np.maximum(arrays["mlp_gain"], 1e-6), label="|K| MLP filter")
    axes[1].semilogy(t, np.maximum(arrays["dmdc_gain"], 1e-6), label="|K| DMDc filter")
    axes[1].set_ylabel("Kalman gain norm")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        for switch in (10.0, 20.0):
            ax.axvline(switch, color="gray", ls="--", lw=0.8)
        ax.legend(loc="upper right")
        ax.grid(alpha=0.3)
    figure.suptitle("Time-varying gravity: MLP finetuning from 10 s, DMDc-MPC and DMDc updates from 20 s")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)


EXPERIMENTS = {"impulse": impulse, "gravity": gravity, "water": water}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", choices=[*EXPERIMENTS, "all"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    for name in names:
        result = EXPERIMENTS[name](seed=args.seed)
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=2) + "\n")
        print(name, json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
