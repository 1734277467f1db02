"""The paper's experiments in simulation, with numbers and plots (in process, lockstep-equivalent).

    python -m tools.experiments all [--seeds 0 1 2]   # every figure of tools.figures, then results/REPORT.md
    python -m tools.experiments impulse              # Figure 6 (tools.figure6): impulse rejection
    python -m tools.experiments gravity              # Figure 4: time-varying gravity
    python -m tools.experiments water                # Figure 7: box of water, sudden lateral commands

Each figure is a function ``run(seeds, ...) -> dict`` named in ``tools.figures``; the runner writes its
result to `results/<name>.json` (with its ``claims`` list) and rebuilds `results/REPORT.md`
(``tools.report``). A figure whose function is missing, or still takes a single seed, is reported as
missing, and the others run. The policies are the adapter's own
(`passthrough`, `mpc`, `mpc+finetune`) with the shipped models; the robot runs through the same
command mux as the robot process. An experiment's runs are independent and run in worker
processes, or on a Ray cluster with `--ray ADDRESS` (`--ray local` starts one here).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from adapter.policy import OperatorSwitches, make_policy
from robot_sim.scenario import load_scenario
from robot_sim.batch import SimulationCache
from tools import figures, parallel, report
from tools.claims import check_claims
from common.timing import ADAPTER_PERIOD_S
from tools.closed_loop import CommandSchedule, constant_command, run_closed_loop

RESULTS = pathlib.Path("results")
KICK_TIMES_S = (5.0, 10.0, 15.0, 20.0)
KICK_NS = 4.5
KICK_PHASE_STREAM = 0x6B1C  # seeds the kick phases apart from the robot's own noise stream
RESPONSE_WINDOW_S = 2.0  # after each kick: peak and mean tracking error
TIME_DECIMALS = 6  # times are compared to the microsecond, the robot clock's unit
# Figure 6 operating points: command [wz, vx, vy] and the axis the impulse pushes along.
OPERATING_POINTS = {
    "lateral_trot": ((0.0, 0.0, 0.33), "vx"),
    "forward_trot": ((0.0, 1.0, 0.0), "vy"),
    "turn": ((0.33, 1.0, 0.0), "vy"),
}


def trot_period_s() -> float:
    """One gait cycle of the default trot (segments x MPC steps x control period), 0.26 s."""
    from robot_sim.locomotion import LocomotionConfig
    from robot_sim.scenario import ScenarioConfig
    config = LocomotionConfig()
    return config.gait.segments * config.mpc.iterations_between_mpc * ScenarioConfig().control_dt_s


def kick_times(seed: int | None = None) -> tuple[float, ...]:
    """The kick times: the paper's 5, 10, 15 and 20 s, each delayed by a seeded part of one gait cycle.

    Without the delay a seed changes only the sensor noise, and every run meets each kick at the same
    gait phase, so the spread over seeds says nothing about where in the stride a push lands. With
    ``seed`` each kick lands at a phase drawn uniformly over one trot cycle, on the 2 ms control grid;
    ``None`` gives the nominal times (the demo and the other tools keep those).
    """
    if seed is None:
        return KICK_TIMES_S
    from robot_sim.scenario import ScenarioConfig
    tick = ScenarioConfig().control_dt_s
    steps = np.random.default_rng([KICK_PHASE_STREAM, seed]).integers(0, round(trot_period_s() / tick),
                                                                        len(KICK_TIMES_S))
    return tuple(round(t + int(k) * tick, TIME_DECIMALS) for t, k in zip(KICK_TIMES_S, steps))


def impulse_schedule(axis: str, seed: int | None = None) -> list[dict]:
    """The paper's kicks: +J at 5 and 10 s, -J at 15 and 20 s, along the robot's x or y.

    With ``seed`` the kicks land at seeded gait phases (``kick_times``); pass the same seed to
    ``kick_response`` through ``kick_times(seed)``.
    """
    direction = np.array([1.0, 0.0, 0.0]) if axis == "vx" else np.array([0.0, 1.0, 0.0])
    signs = (1.0, 1.0, -1.0, -1.0)
    return [{"time_s": t, "impulse_ns": (s * KICK_NS * direction).tolist(), "frame": "heading"}
            for t, s in zip(kick_times(seed), signs)]


@dataclass(frozen=True)
class ExperimentRun:
    """One in-process closed-loop run; everything in it is picklable, so it can run in a worker."""

    policy_name: str
    schedule: CommandSchedule
    duration_s: float
    seed: int = 0
    scenario_path: str | None = None
    scenario_overrides: dict = field(default_factory=dict)
    policy_config: dict | None = None


@dataclass(frozen=True)
class GravitySchedule:
    """Figure 4: 1 m/s forward; MLP finetuning from 10 s, DMDc-MPC with DMDc finetuning from 20 s."""

    def __call__(self, t: float) -> tuple[np.ndarray, OperatorSwitches]:
        """The command and switches at time t."""
        return np.array([0.0, 1.0, 0.0]), OperatorSwitches(adaptation_enable=t >= 20.0, mlp_finetune=t >= 10.0,
                                                           dmdc_finetune=t >= 20.0)


def run_experiment(run: ExperimentRun, simulations: SimulationCache | None = None) -> tuple[dict, bool]:
    """One run; returns the 50 Hz arrays and whether the robot fell."""
    scenario = load_scenario(run.scenario_path, overrides=run.scenario_overrides)
    sim, _ = (simulations or SimulationCache()).start(scenario, run.seed)
    record, fell = run_closed_loop(sim, make_policy(run.policy_name, run.policy_config), run.schedule, run.duration_s)
    return record.arrays(), fell


def run_experiment_batch(runs: list[ExperimentRun]) -> list[tuple[dict, bool]]:
    """The runs of one worker task, one result per run, on one reused simulation per scenario."""
    simulations = SimulationCache()
    return [run_experiment(run, simulations) for run in runs]


def kick_response(arrays: dict, axis: str, kicks: tuple[float, ...] = KICK_TIMES_S) -> dict:
    """Peak and mean absolute tracking error along ``axis`` in the window after each kick inside the run.

    The window is [kick, kick + 2 s) on times rounded to the microsecond: an in-process run's times are
    sums of float steps (9.999999999998 for 10 s), which would drop the sample at the kick itself.
    """
    t = np.round(arrays["time_s"], TIME_DECIMALS)
    error = np.abs(arrays[f"true_{axis}"] - arrays[f"u_{axis}"])
    peaks, means = [], []
    for kick in kicks:
        window = (t >= kick) & (t < kick + RESPONSE_WINDOW_S)
        if not window.any():  # a run shorter than the kick schedule
            continue
        peaks.append(float(error[window].max()))
        means.append(float(error[window].mean()))
    return {"peak": peaks, "mean": means, "peak_avg": float(np.mean(peaks)), "mean_avg": float(np.mean(means))}


WITHOUT_AND_WITH = ("without", "with")


def _policy_for(label: str, policy: str) -> str:
    """The base controller alone for "without", the given policy for "with"."""
    return "passthrough" if label == "without" else policy


def gravity(seed: int = 0, workers: int | None = None, ray_address: str | None = None) -> dict:
    """Figure 4 on one seed: literal and matched MLP filter (tools.figure4, which runs any seeds)."""
    from tools import figure4  # figure4 builds on this module's runs and schedule

    return figure4.run([seed], workers, ray_address, RESULTS)


def water(seed: int = 0, policy: str = "mpc", workers: int | None = None, ray_address: str | None = None) -> dict:
    """Figure 7: box of water, lateral command pulses standing and at 0.8 m/s (tools/figure7.py, one seed)."""
    from tools import figure7  # figure7 builds on this module's runs

    return figure7.run([seed], policy, workers=workers, ray_address=ray_address)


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


def run_figures(names: list[str], seeds: list[int], workers: int | None = None, ray_address: str | None = None,
                results: pathlib.Path = RESULTS) -> dict[str, str]:
    """Run each named figure over ``seeds`` and write ``results/<name>.json``; the outcome of each by name."""
    outcomes = {}
    for name in tqdm(names, desc="figures", unit="figure", file=sys.stderr):
        figure = figures.BY_NAME[name]
        try:
            function = figures.resolve(figure)
        except figures.FigureUnavailable as reason:
            outcomes[name] = f"missing: {reason}"
            print(f"[experiments] {outcomes[name]}", file=sys.stderr, flush=True)
            continue
        result = figures.call(function, seeds=seeds, workers=workers, ray_address=ray_address)
        check_claims(result.get("claims", []), f"{figure.function}")
        if not result.get("claims"):
            outcomes[name] = f"ran, but {figure.function} returned no claims"
        else:
            held = sum(record["holds"] for record in result["claims"])
            outcomes[name] = f"ran: {held} of {len(result['claims'])} claims hold"
        results.mkdir(parents=True, exist_ok=True)
        (results / f"{name}.json").write_text(json.dumps(result, indent=2) + "\n")
        print(f"[experiments] {figure.label}: {outcomes[name]}", file=sys.stderr, flush=True)
    return outcomes


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: run the figures, then rebuild results/REPORT.md from the JSON."""
    runnable = [figure.name for figure in figures.FIGURES if figure.function is not None]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="+", choices=[*runnable, "all"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--no-report", action="store_true", help="do not rebuild results/REPORT.md")
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    names = runnable if "all" in args.experiment else list(dict.fromkeys(args.experiment))
    with parallel.ray_connection(args.ray, args.workers):  # one Ray connection for all the experiments
        outcomes = run_figures(names, args.seeds, args.workers, args.ray)
    if not args.no_report:
        report.run(results_dir=str(RESULTS), run_log=outcomes)
    for name, outcome in outcomes.items():
        print(f"{figures.BY_NAME[name].label}: {outcome}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
