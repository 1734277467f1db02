"""DMDc data and fit (Algorithm 1, line 2): kicked runs around 8 base commands, then A, B by least squares.

    python -m tools.pipeline.fit_dmdc --mlp adapter/models/mlp_h10.npz --out adapter/models/dmdc.npz

Equation 1 of the paper: N_u = 8 base commands u_k covering the input space, each held for an
interval I (30 s, so 4 minutes in all), with decaying random kicks on the command,
du_t = lambda^(steps since the kick) a, a and lambda uniform, lambda < 1. The kicks repeat every
`kick_period_s` within an interval (the paper "periodically kicks" the input), piecewise constant
over the 20 ms adapter period. The trained MLP gives e = v_ss - v at 50 Hz; z stacks N_e = 10
errors; A and B minimise |z_{t+1} - A z_t - B du_t| (eq. 2) over all intervals without crossing
their boundaries. The base commands run in worker processes, or on a Ray cluster with `--ray ADDRESS`
(`--ray local` starts one here), each seeded from (seed, index), so the fit is the same either way;
the intervals of one worker task run together as one batch of robots (`robot_sim.batched_simulation`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import sys

import numpy as np

from adapter.delay_embedding import embed_segments, snapshot_matrices
from adapter.dmdc import fit_dmdc, multi_step_errors, one_step_residuals, save_dmdc
from adapter.framework_config import FrameworkConfig
from adapter.framework_policy import FrameworkPolicy
from robot_sim.scenario import load_scenario
from robot_sim.batch import SimulationCache, worker_cache
from tools.pipeline import parallel, provenance
from common.timing import ADAPTER_PERIOD_S
from tools.pipeline.closed_loop import ClosedLoop, constant_command, run_closed_loop, run_closed_loops_batched

BASE_COMMANDS = (  # [wz rad/s, vx m/s, vy m/s], covering the training distribution's bulk
    (0.0, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 1.0, 0.0), (0.0, -0.4, 0.0),
    (0.0, 0.3, 0.35), (0.0, 0.3, -0.35), (0.5, 0.5, 0.0), (-0.5, 0.5, 0.0),
)
INTERVAL_S = 30.0
SETTLE_S = 2.0  # dropped at the start of each interval: stand-up transient, before the first kick
KICK_PERIOD_S = 2.5
KICK_AMPLITUDE = (0.5, 0.4, 0.3)  # bound of a_k per component: rad/s, m/s, m/s
KICK_DECAY = (0.88, 0.97)  # range of lambda_k per 20 ms step
N_DELAYS = 10
PREDICTION_HORIZON = 25  # steps (0.5 s) for the multi-step error


class KickSchedule:
    """Decaying random kicks du_t = lambda^k a on a 20 ms grid, one every kick period."""

    def __init__(self, rng: np.random.Generator, start_s: float, period_s: float, duration_s: float):
        self.times = np.arange(start_s, duration_s, period_s)
        limit = np.array(KICK_AMPLITUDE)
        self.amplitudes = rng.uniform(-limit, limit, (len(self.times), 3))
        self.decays = rng.uniform(*KICK_DECAY, len(self.times))

    def __call__(self, t: float) -> np.ndarray:
        """The perturbation in force at time t."""
        index = int(np.searchsorted(self.times, t + 1e-9)) - 1
        if index < 0:
            return np.zeros(3)
        steps = int((t - self.times[index] + 1e-9) // ADAPTER_PERIOD_S)
        return self.amplitudes[index] * self.decays[index] ** steps


def _interval_parts(job: tuple[int, tuple, str, int, float]) -> tuple[int, FrameworkPolicy, KickSchedule]:
    """The simulation seed, the policy (MLP only) and the kick schedule of one base command's interval."""
    index, _command, mlp_path, seed, interval_s = job
    sequence = np.random.SeedSequence([seed, index])
    policy = FrameworkPolicy(FrameworkConfig(mlp_model=mlp_path, use_mpc=False))
    kicks = KickSchedule(np.random.default_rng(sequence), SETTLE_S, KICK_PERIOD_S, interval_s)
    return int(sequence.generate_state(1)[0]), policy, kicks


def _interval_result(index: int, record, fell: bool) -> dict:
    """One interval's 50 Hz errors and perturbations from its closed-loop record."""
    arrays = record.arrays()
    return {"index": index, "fell": fell, "time_s": arrays["time_s"],
            "error": np.column_stack([arrays["e_wz"], arrays["e_vx"], arrays["e_vy"]]),
            "delta_u": np.column_stack([arrays["du_wz"], arrays["du_vx"], arrays["du_vy"]])}


def run_interval(job: tuple[int, tuple, str, int, float], simulations: SimulationCache | None = None) -> dict:
    """One base command's interval: the 50 Hz errors and perturbations."""
    index, command, _mlp_path, _seed, interval_s = job
    sim_seed, policy, kicks = _interval_parts(job)
    sim, _ = (simulations or SimulationCache()).start(load_scenario(), sim_seed)
    record, fell = run_closed_loop(sim, policy, constant_command(command), interval_s, extra_delta=kicks)
    return _interval_result(index, record, fell)


def run_intervals_one_by_one(jobs: list[tuple[int, tuple, str, int, float]]) -> list[dict]:
    """The intervals of one worker task, one result per job, one after another on one reused simulation (the oracle)."""
    simulations = SimulationCache()
    return [run_interval(job, simulations) for job in jobs]


def run_interval_batch(jobs: list[tuple[int, tuple, str, int, float]]) -> list[dict]:
    """The intervals of one worker task, one result per job: intervals of one length run together on a batch of
    robots (`robot_sim.batched_simulation`), with the results of `run_interval`."""
    results = []
    for interval_s, group in itertools.groupby(jobs, lambda job: job[4]):
        group = list(group)
        parts = [_interval_parts(job) for job in group]
        batch = worker_cache().batch(load_scenario(), len(group))
        batch.start([sim_seed for sim_seed, _, _ in parts])
        loops = [ClosedLoop(batch.simulations[i], policy, constant_command(job[1]), kicks)
                 for i, (job, (_, policy, kicks)) in enumerate(zip(group, parts))]
        runs = run_closed_loops_batched(batch, loops, interval_s)
        results.extend(_interval_result(job[0], record, fell) for job, (record, fell) in zip(group, runs))
    return results


def collect(mlp_path: str, seed: int, interval_s: float = INTERVAL_S, workers: int | None = None,
            ray_address: str | None = None, chunk_size: int | None = None, batched: bool = True) -> list[dict]:
    """All eight intervals, in parallel, in base-command order (each worker task one batch, or one by one)."""
    jobs = [(i, command, mlp_path, seed, interval_s) for i, command in enumerate(BASE_COMMANDS)]
    segments = parallel.run_jobs(run_interval_batch if batched else run_intervals_one_by_one, jobs, workers,
                                 ray_address, chunk_size, progress="DMDc collection")
    fell = [s["index"] for s in segments if s["fell"]]
    if fell:
        raise SystemExit(f"the robot fell during DMDc intervals {fell}; lower KICK_AMPLITUDE")
    return segments


def fit(segments: list[dict]) -> tuple[object, dict, dict]:
    """Fit A, B; return the model, the fit metrics and the arrays for the Figure 3 plot."""
    keep = [s["time_s"] >= SETTLE_S for s in segments]
    errors = np.concatenate([s["error"][k] for s, k in zip(segments, keep)])
    delta = np.concatenate([s["delta_u"][k] for s, k in zip(segments, keep)])
    times = np.concatenate([s["time_s"][k] for s, k in zip(segments, keep)])
    ids = np.concatenate([np.full(k.sum(), s["index"]) for s, k in zip(segments, keep)])
    z, du, z_ids = embed_segments(errors, delta, ids, N_DELAYS)
    snapshots = snapshot_matrices(z, du, z_ids)
    model = fit_dmdc(snapshots, metadata={"n_delays": N_DELAYS, "base_commands": BASE_COMMANDS})
    residual = one_step_residuals(model, snapshots)[:, :3]  # newest error block
    next_error = snapshots.next_states[:3].T
    persistence = next_error - snapshots.inputs[:3].T  # predicting e_{t+1} = e_t, the baseline a fit must beat
    z_times, _, _ = embed_segments(times[:, None], delta, ids, N_DELAYS)
    same_segment = z_ids[1:] == z_ids[:-1]
    residual_time = z_times[1:, 0][same_segment]  # interval time of each predicted sample
    multi = multi_step_errors(model, z, du, z_ids, PREDICTION_HORIZON)[:, :, :3]
    metrics = {
        "transitions": int(snapshots.inputs.shape[1]),
        "one_step_rmse": np.sqrt(np.mean(residual**2, axis=0)).tolist(),
        "error_rms": np.sqrt(np.mean(next_error**2, axis=0)).tolist(),
        "persistence_rmse": np.sqrt(np.mean(persistence**2, axis=0)).tolist(),
        "multi_step_rmse_by_step": np.sqrt(np.mean(multi**2, axis=(0, 2))).tolist(),
        "spectral_radius_A": float(np.max(np.abs(np.linalg.eigvals(model.A)))),
    }
    plot = {"error": errors, "delta_u": delta, "ids": ids, "residual": residual, "z_ids": z_ids,
            "residual_time_s": residual_time}
    return model, metrics, plot


def time_since_kick(interval_time_s: np.ndarray) -> np.ndarray:
    """Seconds since the latest kick of the interval's schedule (kicks every KICK_PERIOD_S from SETTLE_S)."""
    return np.mod(np.asarray(interval_time_s) - SETTLE_S, KICK_PERIOD_S)


def plot_figure3(plot: dict, path: str, numbers: list[str] | None = None, title: str | None = None) -> None:
    """Training data (e and du) and one-step fitting error per component, as the paper's Figure 3.

    ``numbers`` (one text per component) is written into the fitting-error panels.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("yaw rate (rad/s)", "v_x (m/s)", "v_y (m/s)")
    figure, axes = plt.subplots(2, 3, figsize=(14, 6.5), sharex="col")
    t = np.arange(len(plot["error"])) * ADAPTER_PERIOD_S
    t_residual = np.arange(len(plot["residual"])) * ADAPTER_PERIOD_S
    for c in range(3):
        axes[0, c].plot(t, plot["error"][:, c], lw=0.6, label="MLP error e")
        axes[0, c].plot(t, plot["delta_u"][:, c], lw=0.8, label="perturbation du")
        axes[0, c].set_title(names[c])
        axes[1, c].plot(t_residual, plot["residual"][:, c], lw=0.6, color="tab:red")
        axes[1, c].set_xlabel("time in the concatenated intervals (s)")
        if numbers:
            axes[1, c].text(0.02, 0.97, numbers[c], transform=axes[1, c].transAxes, va="top", fontsize=8,
                            bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "0.7"})
    axes[0, 0].legend(loc="upper right")
    axes[0, 0].set_ylabel("training data")
    axes[1, 0].set_ylabel("one-step fitting error")
    figure.suptitle(title or "DMDc training data (8 base commands with decaying kicks) and fitting error")
    figure.tight_layout()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def run(mlp: str, out: str, seed: int = 0, interval_s: float = INTERVAL_S, workers: int | None = None,
        plot: str | None = "results/figure3_dmdc.png", metrics_out: str | None = "results/dmdc_fit.json",
        ray_address: str | None = None, chunk_size: int | None = None) -> dict:
    """Collect, fit, save; return the metrics."""
    block = provenance.record(seeds=[seed], models=[mlp])
    segments = collect(mlp, seed, interval_s, workers, ray_address, chunk_size)
    model, metrics, plot_data = fit(segments)
    meta = {"made_by": "python -m tools.pipeline.fit_dmdc", "mlp": mlp, "seed": seed, "interval_s": interval_s,
            "kick_period_s": KICK_PERIOD_S, "kick_amplitude": KICK_AMPLITUDE, "kick_decay": KICK_DECAY,
            "metrics": metrics}
    save_dmdc(out, model.__class__(model.A, model.B, model.gram, {**model.metadata, **meta}))
    if plot:
        plot_figure3(plot_data, plot)
    if metrics_out:
        provenance.write_json({**metrics, "written_model": out}, metrics_out, block=block)
    print(json.dumps({key: metrics[key] for key in ("transitions", "one_step_rmse", "error_rms",
                                                     "spectral_radius_A")}))
    return metrics


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mlp", default="adapter/models/mlp_h10.npz")
    parser.add_argument("--out", default="adapter/models/dmdc.npz")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--interval", type=float, default=INTERVAL_S, help="seconds per base command")
    parallel.add_arguments(parser)
    parser.add_argument("--plot", default="results/figure3_dmdc.png")
    parser.add_argument("--metrics", default="results/dmdc_fit.json")
    args = parser.parse_args(argv)
    run(args.mlp, args.out, args.seed, args.interval, args.workers, args.plot, args.metrics, args.ray, args.chunk_size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
