"""The adaptation framework's configuration and the steady-state estimates it reports (adapter.framework_policy)."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from adapter.dmdc_mpc import MpcConfig
from adapter.harm_guard import HarmGuardConfig
from adapter.mlp_finetune import FinetuneConfig
from adapter.rls import RlsConfig

MODELS_DIR = pathlib.Path(__file__).resolve().parent / "models"
SteadyStateReference = Literal["nominal", "learned"]
ReferenceJacobian = Literal["difference", "analytic"]
REFERENCE_ITERATIONS = 2  # Gauss-Newton steps per tick for du_ss, warm-started from the last tick's


@dataclass(frozen=True)
class SteadyStateEstimates:
    """The MLP's estimates at one tick: for the operator's command, the executed one and the MPC's reference."""

    operator: np.ndarray  # v_ss_learned(u)
    executed: np.ndarray  # v_ss_learned(u + du executed), what the update with the executed pairing fits
    reference: np.ndarray  # v_ss_learned(u + du_ss), what the MPC regulates to
    offset: np.ndarray  # du_ss, the steady-state offset (zero with reference: learned)
    fitted: np.ndarray  # the estimate the MLP update fits (operator's or executed command's, by the pairing)
    fit_target: np.ndarray  # what the update fits it to: v, less the tape's pretrained effect when compensated


@dataclass(frozen=True)
class FrameworkConfig:
    """Models, switches and filter settings of the adaptation framework."""

    mlp_model: str = str(MODELS_DIR / "mlp_h10.npz")
    dmdc_model: str = str(MODELS_DIR / "dmdc.npz")
    use_mpc: bool = True  # send the DMDc-MPC tape (False: zero tape, estimate only)
    mlp_finetune: bool = False  # eq. 6 updates of the MLP's last layer
    dmdc_finetune: bool = False  # eqs. 3-5 updates of A, B
    follow_switches: bool = False  # the operator's switches decide the three above during a run
    max_error: float = 3.0  # |e| component beyond which the state is not trusted: zero tape, learning frozen
    # |du| bounds inside the robot's tape limits (robot_sim.command_mux: 1.0, 0.6, 0.4), which reject more
    # Rate limit on du: 1 m/s^2. A tape's acceleration adds to the base controller's own recovery after a kick
    # (1.0-1.8 m/s^2, median about 1.2, on passthrough after the Figure 6 kicks at friction 0.25-0.5), so the
    # two together stay near mu g = 2.45 m/s^2 on the slipperiest walkable ground of the friction sweep
    # (mu = 0.25); yaw: the same acceleration at the feet's ~0.25 m lever arm, 4 rad/s^2. Chosen among 2 (the
    # earlier rate, 8 rad/s^2 yaw), 1.5 and 1 m/s^2 on the friction sweep's cells at friction 0.25, 0.3 and
    # 0.5, both trots, seeds 0-2 (2 m/s^2: 3 falls where passthrough walks, 1.5: 4, 1: none); judged on seeds
    # 3-5 (results/friction_sweep_heldout.json) and the suite's validation cases (docs/guard.md).
    # While the operator command changes, 0.5 m/s^2 (yaw: 2 rad/s^2 at the same lever arm), so the tape does
    # not sharpen a command step into a payload-shaking burst (adapter.dmdc_mpc; docs/experiments.md, Figure 7).
    # The QP on warm_daqp: it measured fastest and matches OSQP, the oracle (docs/performance_adapter.md).
    mpc: MpcConfig = field(default_factory=lambda: MpcConfig(max_offset=(0.5, 0.5, 0.4),
                                                             max_offset_rate=(4.0, 1.0, 1.0),
                                                             command_change_offset_rate=(2.0, 0.5, 0.5),
                                                             solver="warm_daqp"))
    # MLP finetuning R2 = 1e5 (m/s)^2, 100 x the paper's 1e3: at the paper's value the filter follows the lateral
    # trot's stride-to-stride sway and, under a steady load, made mpc+finetune worse than mpc (planar error
    # 0.0149 against 0.0124 m/s); at 1e5 it was 0.0105, and 5 % worse than at 1e3 under a forward load and a
    # roll tilt (0.0203 vs 0.0194, 0.143 vs 0.138). Chosen on the suite's tuning cases load_2.5kg_right_lat,
    # load_2kg_offcentre_fwd and tilt_roll5_fwdslow (seeds 0, 1); judged on its validation cases.
    mlp_filter: FinetuneConfig = field(default_factory=lambda: FinetuneConfig(measurement_noise=1e5))
    dmdc_filter: RlsConfig = field(default_factory=RlsConfig)  # paper: R1 = 1e-3 I, R2 = 1e5
    dmdc_covariance_scale: float = 1.0  # P0 = scale Z Z^T (paper)
    harm_guard: HarmGuardConfig = field(default_factory=HarmGuardConfig)  # do-no-harm guard on the tape
    reference: SteadyStateReference = "nominal"  # what the MPC regulates to once the MLP learns (module docstring)
    reference_iterations: int = REFERENCE_ITERATIONS  # Gauss-Newton steps per tick inverting the learned map
    # Jacobian of that inversion: the finite difference of the first implementation, or the exact derivative
    # (compiled only; it moves du_ss by the difference's error, so it is not the default)
    reference_jacobian: ReferenceJacobian = "difference"
    compiled: bool = True  # numba kernels for the MLP, the filters and the MPC's numpy; False: the numpy oracle
    # With compiled kernels, each step of the tick as one compiled call where it can be (adapter.framework_mlp);
    # False: the kernels one by one with the Python between them, the fused tick's oracle
    fused: bool = True

    def __post_init__(self) -> None:
        if self.reference not in ("nominal", "learned"):
            raise ValueError(f"unknown reference '{self.reference}': use 'nominal' (regulate to the pretrained "
                             "steady state of u, the default) or 'learned' (to the finetuned one)")
        if self.reference_jacobian not in ("difference", "analytic"):
            raise ValueError(f"unknown reference_jacobian '{self.reference_jacobian}': use 'difference' or 'analytic'")
        if self.reference_jacobian == "analytic" and not self.compiled:
            raise ValueError("reference_jacobian: analytic needs compiled: true (the kernel computes it)")
        if self.reference_iterations < 1:
            raise ValueError(f"reference_iterations must be at least 1, got {self.reference_iterations}")
