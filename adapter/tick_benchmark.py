"""Cost of one adapter tick on synthetic data: MLP inference, two RLS updates, MPC model update and solve.

Library function for ``tools/`` and for reports; it never runs at import. Run it with one BLAS thread
(``OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1`` in the environment) for figures comparable with
``reference/costs-on-this-machine.md``; torch is set to one thread here. Quote medians: the VM stalls.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from adapter.delay_embedding import DEFAULT_NUM_DELAYS, ERROR_DIM, DelayEmbedding, delay_block, steady_state_error
from adapter.dmdc import DmdcModel, rls_initial_covariance, split_stacked_weights
from adapter.dmdc_mpc import MpcConfig, build_dmdc_mpc
from adapter.mlp_finetune import FinetuneConfig, FinetunedSteadyStateEstimator
from adapter.rls import RecursiveLeastSquares, RlsConfig
from adapter.steady_state_mlp import MlpConfig, MlpNumpy, SteadyStateMlp

NANOSECONDS_PER_MICROSECOND = 1e3
PART_NAMES = ("mlp_inference", "dmdc_rls_update", "mlp_rls_update", "mpc_set_model", "mpc_solve", "tick")
ERROR_NOISE = 0.02  # synthetic velocity noise, m/s


def synthetic_dmdc_model(rng: np.random.Generator, n_delays: int = DEFAULT_NUM_DELAYS) -> DmdcModel:
    """A stable embedding-shaped model: the newest block is learned-looking, older blocks shift down."""
    state_dim = n_delays * ERROR_DIM
    state_matrix = np.eye(state_dim, k=-ERROR_DIM)
    state_matrix[:ERROR_DIM] = 0.05 * rng.standard_normal((ERROR_DIM, state_dim))
    state_matrix[:ERROR_DIM, :ERROR_DIM] += 0.85 * np.eye(ERROR_DIM)
    input_matrix = np.zeros((state_dim, ERROR_DIM))
    input_matrix[:ERROR_DIM] = 0.3 * np.eye(ERROR_DIM)
    samples = rng.standard_normal((state_dim + ERROR_DIM, 4 * state_dim))
    return DmdcModel(A=state_matrix, B=input_matrix, gram=samples @ samples.T)


def run_tick_benchmark(num_ticks: int = 2000, seed: int = 0, update_mpc_model: bool = True) -> dict[str, float]:
    """Median microseconds of each part and of the whole tick over ``num_ticks`` closed-loop ticks."""
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _run_ticks(num_ticks, seed, update_mpc_model)
    finally:
        torch.set_num_threads(previous_threads)


def _run_ticks(num_ticks: int, seed: int, update_mpc_model: bool) -> dict[str, float]:
    """The benchmark loop proper (torch already at one thread)."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    network = MlpNumpy(SteadyStateMlp(MlpConfig()).eval())
    estimator = FinetunedSteadyStateEstimator(network, FinetuneConfig())
    model = synthetic_dmdc_model(rng)
    dmdc_filter = RecursiveLeastSquares(
        model.stacked_weights(), rls_initial_covariance(model), RlsConfig(process_noise=1e-3, measurement_noise=1e5)
    )
    mpc = build_dmdc_mpc(model, MpcConfig())
    embedding = DelayEmbedding()
    previous_features = np.zeros(model.state_dim + model.input_dim)
    observations = 0.5 + 0.01 * rng.standard_normal((num_ticks, network.config.input_dim))
    timings = {name: np.empty(num_ticks) for name in PART_NAMES}
    velocity = np.zeros(ERROR_DIM)
    for tick in range(num_ticks):
        start = time.perf_counter_ns()
        estimate = estimator.estimate(observations[tick])
        after_mlp = time.perf_counter_ns()
        z = embedding.push(steady_state_error(estimate.velocity, velocity))
        dmdc_filter.update(previous_features, z)
        after_dmdc = time.perf_counter_ns()
        estimator.update(estimate, velocity)
        after_mlp_rls = time.perf_counter_ns()
        if update_mpc_model:
            state_rows, input_rows = split_stacked_weights(dmdc_filter.weights, model.state_dim)
            mpc.set_model(state_rows.T, input_rows.T)
        after_set_model = time.perf_counter_ns()
        tape = mpc.solve(z).tape
        end = time.perf_counter_ns()
        previous_features = np.concatenate([z, tape[0]])
        next_error = delay_block(model.predict(z, tape[0]), age=0)
        velocity = estimate.velocity - next_error + ERROR_NOISE * rng.standard_normal(ERROR_DIM)
        marks = (start, after_mlp, after_dmdc, after_mlp_rls, after_set_model, end)
        for index, name in enumerate(PART_NAMES[:-1]):
            timings[name][tick] = marks[index + 1] - marks[index]
        timings["tick"][tick] = end - start
    return {name: float(np.median(values)) / NANOSECONDS_PER_MICROSECOND for name, values in timings.items()}
