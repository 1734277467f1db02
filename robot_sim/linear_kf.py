"""The Mini Cheetah's 18-state linear KF on body and foot positions, and its noise and timing.

Written from section 3.2 of the shared Mini Cheetah facts (Cheetah-Software's
`LinearKFPositionVelocityEstimator`); `robot_sim/estimator.py` runs it after the IMU orientation.
Frames: `R_wb` maps body vectors to world vectors (v_world = R_wb @ v_body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim.checked_inputs import InputBuffer
from robot_sim.constants import NUM_LEGS

HORIZONTAL_DET_LIMIT_M4 = 1e-6  # det of the x-y body-position covariance above which it is shrunk
HORIZONTAL_SHRINK_FACTOR = 10.0
# The KF runs as one block per axis (see LinearKFEstimator): states and measurement rows of a block.
POSITION, VELOCITY, FEET = 0, 1, slice(2, 2 + NUM_LEGS)
BLOCK_STATES = 2 + NUM_LEGS
OFFSET_ROWS, VELOCITY_ROW, HEIGHT_ROWS = slice(0, NUM_LEGS), NUM_LEGS, slice(NUM_LEGS + 1, 2 * NUM_LEGS + 1)
BLOCK_ROWS = 2 * NUM_LEGS + 1
HORIZONTAL, VERTICAL = 0, 1  # covariance blocks: x and y share one, z has its own
COVARIANCE_SIZE, GAIN_INPUT_SIZE = BLOCK_STATES**2, BLOCK_ROWS * BLOCK_STATES
PRIOR_INPUTS = COVARIANCE_SIZE + NUM_LEGS + 2  # vec P, 4 foot suspicion factors, fused velocity variance, 1
PRIOR_OUTPUTS = COVARIANCE_SIZE + GAIN_INPUT_SIZE + BLOCK_ROWS**2  # vec P^-, vec C P^-, vec S


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise and timing of the linear KF (defaults: Cheetah-Software `mini-cheetah-defaults.yaml`)."""

    dt_s: float = 0.002  # s, estimator period (controller_dt)
    imu_process_noise_position: float = 0.02  # m^2/s; body-position variance per step is dt/20 x this
    imu_process_noise_velocity: float = 0.02  # m/s; body-velocity variance per step is dt x 9.8/20 x this
    foot_process_noise_position: float = 0.002  # m^2/s; foot-position variance per step is dt x this
    foot_sensor_noise_position: float = 0.001  # m^2, variance of the kinematic body-minus-foot offset
    foot_sensor_noise_velocity: float = 0.1  # (m/s)^2, variance of the kinematic body velocity
    foot_height_sensor_noise: float = 0.001  # m^2, variance of a stance foot's height (ground at z = 0)
    trust_window: float = 0.2  # 1, fraction of stance at each end over which contact trust ramps
    high_suspect_number: float = 100.0  # 1, noise of a zero-trust foot is (1 + this) times nominal
    initial_covariance: float = 100.0  # m^2 and (m/s)^2, diagonal of the initial state covariance
    # Slip gate: a stance foot whose estimated world speed (predicted body velocity plus the leg's
    # kinematic velocity) stands above the stillest stance foot's is slipping; its trust falls linearly
    # from 1 at the first excess speed to 0 at the second (inf, inf: off). 0.3 m/s is above the 99th percentile of a trusted
    # stance foot's speed on the undisturbed forward trot at friction 0.5 (0.20-0.23 m/s after the
    # first second; measured on passthrough runs, no suite case).
    slip_gate_start_mps: float = float("inf")
    slip_gate_full_mps: float = float("inf")

    def __post_init__(self) -> None:
        if self.dt_s <= 0.0:
            raise ValueError(f"dt_s must be positive, got {self.dt_s}")
        if not 0.0 < self.trust_window <= 0.5:
            raise ValueError(f"trust_window must be in (0, 0.5], got {self.trust_window}")
        if not 0.0 < self.slip_gate_start_mps <= self.slip_gate_full_mps:
            raise ValueError(f"slip gate speeds must satisfy 0 < start ({self.slip_gate_start_mps}) <= full "
                             f"({self.slip_gate_full_mps}) m/s")


def _trust(phase: float, trust_window: float) -> float:
    """Contact trust of one foot: phase / window early in stance, (1 - phase) / window late, else 1."""
    ramp = (phase if phase < 0.5 else 1.0 - phase) / trust_window
    return 0.0 if ramp < 0.0 else ramp if ramp < 1.0 else 1.0


def contact_trust(contact_phase: np.ndarray, trust_window: float) -> np.ndarray:
    """Per-foot contact trust in [0, 1] from stance progress (0 in swing, capped at 1)."""
    phase = np.asarray(contact_phase, dtype=float)
    if not np.isfinite(phase).all():
        raise ValueError(f"contact_phase contains NaN or inf: {phase.tolist()}")
    return np.array([_trust(value, trust_window) for value in phase.tolist()])


def _measurement_matrices() -> np.ndarray:
    """(2, 9, 6) C of the horizontal and vertical blocks: offsets p - p_foot, velocity, foot heights."""
    C = np.zeros((2, BLOCK_ROWS, BLOCK_STATES))
    C[:, OFFSET_ROWS, POSITION] = 1.0
    C[:, OFFSET_ROWS, FEET] = -np.eye(NUM_LEGS)
    C[:, VELOCITY_ROW, VELOCITY] = 1.0
    C[VERTICAL, HEIGHT_ROWS, FEET] = np.eye(NUM_LEGS)  # the horizontal blocks have zero (padding) rows here
    return C


def _tabulate_prior_map(config: EstimatorConfig, C: np.ndarray, padding: float) -> np.ndarray:
    """(2, PRIOR_INPUTS, PRIOR_OUTPUTS) matrix taking [vec P, noise scales, 1] to [P^-, C P^-, S].

    P^- = A sym(P) A^T + Q and S = C P^- C^T + R, with Q and R diagonal and linear in the noise
    scales, are linear in that input, so their values on the unit inputs are the matrix.
    """
    dt = config.dt_s
    A = np.eye(BLOCK_STATES)
    A[POSITION, VELOCITY] = dt
    q_body = np.array([dt / 20.0 * config.imu_process_noise_position,
                       dt * 9.8 / 20.0 * config.imu_process_noise_velocity])
    table = np.empty((2, PRIOR_INPUTS, PRIOR_OUTPUTS))
    for block in (HORIZONTAL, VERTICAL):
        for index, unit in enumerate(np.eye(PRIOR_INPUTS)):
            P = unit[:COVARIANCE_SIZE].reshape(BLOCK_STATES, BLOCK_STATES)
            suspicion, fused_velocity_variance, one = unit[COVARIANCE_SIZE:-2], unit[-2], unit[-1]
            q = np.r_[one * q_body, dt * config.foot_process_noise_position * suspicion]
            heights = config.foot_height_sensor_noise * suspicion if block == VERTICAL else one * padding
            r = np.r_[np.full(NUM_LEGS, config.foot_sensor_noise_position * one), fused_velocity_variance,
                      np.broadcast_to(heights, NUM_LEGS)]
            P_prior = A @ (0.5 * (P + P.T)) @ A.T + np.diag(q)
            CP = C[block] @ P_prior
            table[block, index] = np.r_[P_prior.ravel(), CP.ravel(), (CP @ C[block].T + np.diag(r)).ravel()]
    return table


class LinearKFEstimator:
    """Linear KF on [p_body, v_body, p_foot x 4] (world frame) from IMU acceleration and leg kinematics.

    The filter of facts section 3.2 (28 measurements: per foot the body-minus-foot offset, the body
    velocity seen through the leg and the foot height, noise scaled by contact trust), computed in
    an exactly equivalent, cheaper form. A, Q, C and R never couple the x, y and z axes and P0 is
    diagonal, so P stays block-diagonal per axis: each axis is a 6-state filter [p, v, 4 feet], and
    x and y share one covariance (same noise, same rows). The four velocity rows of an axis carry
    independent noise on the same state, so they are fused into one information-weighted row. The
    x/y blocks have no height rows; zero rows with zero innovation pad them to the z block's size.
    The prior step (P^-, C P^-, S) is linear in [P, noise scales], so it is one tabulated product.
    """

    PADDING_VARIANCE = 1.0  # any positive value: padded rows have zero C and zero innovation

    def __init__(self, config: EstimatorConfig):
        self._config = config
        self._X = np.zeros((4, BLOCK_STATES))  # rows x, y, z and a zero row: blocks batch as (2, 2)
        self._X_blocks, self._X_axes = self._X.reshape(2, 2, BLOCK_STATES), self._X[:3]
        self._body, self._feet_z = self._X[:3, : VELOCITY + 1], self._X[2, FEET]
        self._innovation = np.zeros((4, BLOCK_ROWS))  # x, y height rows and the zero row stay 0
        self._innovation_blocks = self._innovation.reshape(2, 2, BLOCK_ROWS)
        self._innovation_offsets = self._innovation[:3, OFFSET_ROWS]
        self._innovation_velocity = self._innovation[:3, VELOCITY_ROW]
        self._innovation_heights = self._innovation[2, HEIGHT_ROWS]
        self._correction = np.empty((2, 2, BLOCK_STATES))
        # Prior input [vec P, noise scales, 1] per block. P is stored unsymmetrised: the prior map
        # reads its symmetric part, which is the facts' symmetrisation at no cost.
        self._prior_input = np.zeros((2, PRIOR_INPUTS))
        self._prior_input[:, -1] = 1.0
        self._P = self._prior_input[:, :COVARIANCE_SIZE].reshape(2, BLOCK_STATES, BLOCK_STATES)
        self._noise_scales = self._prior_input[:, COVARIANCE_SIZE:-1]
        self._prior_output = np.empty((2, PRIOR_OUTPUTS))
        P_prior, CP, S = np.split(self._prior_output, np.cumsum([COVARIANCE_SIZE, GAIN_INPUT_SIZE]), axis=1)
        self._P_prior = P_prior.reshape(2, BLOCK_STATES, BLOCK_STATES)
        self._CP, self._S = CP.reshape(2, BLOCK_ROWS, BLOCK_STATES), S.reshape(2, BLOCK_ROWS, BLOCK_ROWS)
        self._P_work = np.empty((2, BLOCK_STATES, BLOCK_STATES))
        C = _measurement_matrices()
        self._feet_minus_body = -C[VERTICAL, OFFSET_ROWS].T  # (6, 4): X @ this = p_foot - p_body
        self._prior_map = _tabulate_prior_map(config, C, self.PADDING_VARIANCE)
        self._inputs = InputBuffer({
            "R_wb": (3, 3), "omega_body": (3,), "accel_world": (3,), "foot_rel_body": (NUM_LEGS, 3),
            "foot_vel_rel_body": (NUM_LEGS, 3), "contact_phase": (NUM_LEGS,),
        })
        self._feet_input = self._inputs.vectors("foot_rel_body", 2 * NUM_LEGS)  # foot p rows, then v rows
        self.reset(np.zeros(3))

    def reset(self, position: np.ndarray, velocity_world: np.ndarray | None = None,
              foot_positions_world: np.ndarray | None = None) -> None:
        """Restart at ``position`` (m), ``velocity_world`` (m/s, default 0) and P = P0 I.

        Feet (4, 3, m, world) default to the ground point directly below the body.
        """
        self._X_axes[:, POSITION] = position
        self._X_axes[:, VELOCITY] = 0.0 if velocity_world is None else velocity_world
        self._X_axes[:, FEET] = [[position[0]], [position[1]], [0.0]]
        if foot_positions_world is not None:
            self._X_axes[:, FEET] = np.asarray(foot_positions_world, dtype=float).T
        self._P[:] = self._config.initial_covariance * np.eye(BLOCK_STATES)

    @property
    def config(self) -> EstimatorConfig:
        """The filter's noise and timing."""
        return self._config

    def state_rows(self) -> np.ndarray:
        """(6, 3) copy of the state: rows p_body, v_body, then the four feet; columns x, y, z (world)."""
        return self._X_axes.T.copy()

    def compiled_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The arrays a compiled twin updates in place: X (4, 6) and the prior input (2, 42) holding P."""
        return self._X, self._prior_input

    @property
    def position(self) -> np.ndarray:
        """(3,) m, body CoM in the world frame."""
        return self._X_axes[:, POSITION].copy()

    @property
    def velocity_world(self) -> np.ndarray:
        """(3,) m/s, body velocity in the world frame."""
        return self._X_axes[:, VELOCITY].copy()

    @property
    def foot_positions_world(self) -> np.ndarray:
        """(4, 3) m, foot positions in the world frame, leg order FR, FL, HR, HL."""
        return self._X_axes[:, FEET].T.copy()

    @property
    def covariance(self) -> np.ndarray:
        """(18, 18) covariance of [p_body, v_body, p_FR, p_FL, p_HR, p_HL], assembled from the blocks."""
        full = np.zeros((6 + 3 * NUM_LEGS, 6 + 3 * NUM_LEGS))
        for axis, block in enumerate((HORIZONTAL, HORIZONTAL, VERTICAL)):
            index = [axis, 3 + axis] + [6 + 3 * leg + axis for leg in range(NUM_LEGS)]
            full[np.ix_(index, index)] = 0.5 * (self._P[block] + self._P[block].T)
        return full

    def update(self, R_wb: np.ndarray, omega_body: np.ndarray, accel_world: np.ndarray,
               foot_rel_body: np.ndarray, foot_vel_rel_body: np.ndarray, contact_phase: np.ndarray) -> None:
        """One predict/correct step.

        accel_world (m/s^2) is the linear acceleration without gravity; foot_rel_body (4, 3, m) and
        foot_vel_rel_body (4, 3, m/s) are foot position and velocity relative to the body CoM in the
        body frame from leg kinematics; contact_phase (4,) is stance progress in [0, 1], 0 in swing.
        """
        arrays = (R_wb, omega_body, accel_world, foot_rel_body, foot_vel_rel_body, contact_phase)
        R_wb, omega_body, accel_world, *_, contact_phase = self._inputs.load(arrays)
        self.step_checked(R_wb, omega_body, accel_world, self._feet_input, contact_phase)

    def _slip_gates(self, R_wb: np.ndarray, omega_body: np.ndarray, accel_world: np.ndarray,
                    feet_body: np.ndarray, contact_phase: np.ndarray) -> list[float]:
        """Per-foot trust factor in [0, 1]: how far a stance foot's horizontal world speed stands above the stillest's.

        Speeds are taken under the predicted body velocity; measuring each against the stillest stance
        foot means a drifting body estimate, which moves every foot alike, never gates them all.
        """
        config = self._config
        if config.slip_gate_start_mps == float("inf"):
            return [1.0] * NUM_LEGS
        velocity = self._X_axes[:, VELOCITY] + config.dt_s * accel_world
        feet = feet_body[NUM_LEGS:] + np.cross(omega_body, feet_body[:NUM_LEGS])  # (4, 3) body frame
        world = velocity[:2] + feet.dot(R_wb.T)[:, :2]
        speeds = np.hypot(world[:, 0], world[:, 1]).tolist()
        stance = [v for v, phase in zip(speeds, contact_phase.tolist()) if _trust(phase, config.trust_window) > 0.0]
        stillest = min(stance) if stance else 0.0
        start, full = config.slip_gate_start_mps, config.slip_gate_full_mps
        excess = [v - stillest for v in speeds]
        if full <= start:
            return [1.0 if v < start else 0.0 for v in excess]
        return [min(1.0, max(0.0, (full - v) / (full - start))) for v in excess]

    def _set_noise(self, contact_phase: np.ndarray, gates: list[float]) -> tuple[list[float], list[float]]:
        """Write this tick's noise scales (trust law times slip gate); return fused-velocity weights and 1 - trust."""
        config = self._config
        trust = [_trust(phase, config.trust_window) * g for phase, g in zip(contact_phase.tolist(), gates)]
        suspicion = [1.0 + config.high_suspect_number * (1.0 - t) for t in trust]
        information = sum([1.0 / s for s in suspicion])  # of the four velocity rows, in 1 / R_velocity
        self._noise_scales[:] = suspicion + [config.foot_sensor_noise_velocity / information]
        return [t / (s * information) for t, s in zip(trust, suspicion)], [1.0 - t for t in trust]

    def step_checked(self, R_wb: np.ndarray, omega_body: np.ndarray, accel_world: np.ndarray,
                     feet_body: np.ndarray, contact_phase: np.ndarray) -> None:
        """Update from inputs already checked; feet_body (8, 3) stacks foot positions and foot velocities."""
        gates = self._slip_gates(R_wb, omega_body, accel_world, feet_body, contact_phase)
        velocity_weights, distrust = self._set_noise(contact_phase, gates)
        np.matmul(self._prior_input[:, None], self._prior_map, out=self._prior_output[:, None])
        # Predict the state: p += dt v, v += dt a, feet constant.
        dt = self._config.dt_s
        (px, vx), (py, vy), (pz, vz) = self._body.tolist()
        ax, ay, az = accel_world.tolist()
        body = [[px + dt * vx, vx + dt * ax], [py + dt * vy, vy + dt * ay], [pz + dt * vz, vz + dt * az]]
        self._body[:] = body
        # Innovations y - C x per axis. Offset rows: y_i = -R p_rel,i against p - p_foot,i.
        offsets = R_wb.dot(feet_body[:NUM_LEGS].T)  # (3, 4), foot minus body in world axes
        np.subtract(self._X_axes.dot(self._feet_minus_body), offsets, out=self._innovation_offsets)
        # Velocity rows: y_i = v - trust_i (v + R (omega x p_rel,i + v_rel,i)) against v, fused with
        # the weights; the weighted sum is linear in p_rel and v_rel, so it is taken first.
        (qx, qy, qz), (ux, uy, uz) = np.dot(velocity_weights, feet_body.reshape(2, NUM_LEGS, 3)).tolist()
        wx, wy, wz = omega_body.tolist()
        leg = (wy * qz - wz * qy + ux, wz * qx - wx * qz + uy, wx * qy - wy * qx + uz)
        weight_sum = sum(velocity_weights)
        self._innovation_velocity[:] = [
            -(r0 * leg[0] + r1 * leg[1] + r2 * leg[2]) - weight_sum * v
            for (r0, r1, r2), (_, v) in zip(R_wb.tolist(), body)
        ]
        # Height rows (z only): y_i = (1 - trust_i) (p_z + (R p_rel,i)_z) against p_foot,z.
        self._innovation_heights[:] = [
            d * (body[2][POSITION] + offset_z) - foot_z
            for d, offset_z, foot_z in zip(distrust, offsets[2].tolist(), self._feet_z.tolist())
        ]
        # Correct: K = P C^T S^-1 = (S^-1 C P)^T, S by LU; x and y share the horizontal gain.
        gain_T = np.linalg.solve(self._S, self._CP)
        self._X_blocks += np.matmul(self._innovation_blocks, gain_T, out=self._correction)
        np.matmul(gain_T.transpose(0, 2, 1), self._CP, out=self._P_work)
        np.subtract(self._P_prior, self._P_work, out=self._P)
        horizontal = self._P[HORIZONTAL]  # det(P[0:2, 0:2]) = P_xx P_yy, and P_xx = P_yy
        if horizontal[POSITION, POSITION] ** 2 > HORIZONTAL_DET_LIMIT_M4:
            horizontal[POSITION, POSITION + 1 :] = 0.0
            horizontal[POSITION + 1 :, POSITION] = 0.0
            horizontal[POSITION, POSITION] /= HORIZONTAL_SHRINK_FACTOR
