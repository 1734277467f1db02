"""State estimator of the Mini Cheetah: IMU orientation pass-through and an 18-state linear KF.

Written from section 3 of the shared Mini Cheetah facts (Cheetah-Software's
`VectorNavOrientationEstimator` and `LinearKFPositionVelocityEstimator`). Frames: `R_wb` maps body
vectors to world vectors (v_world = R_wb @ v_body); the facts' `rBody` is its transpose.
Quaternions are (w, x, y, z); roll, pitch, yaw are ZYX Euler angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_sim.constants import GRAVITY_MPS2, NUM_LEGS

GRAVITY_WORLD_MPS2 = np.array([0.0, 0.0, GRAVITY_MPS2])
HORIZONTAL_DET_LIMIT_M4 = 1e-6  # det of the x-y body-position covariance above which it is shrunk
HORIZONTAL_SHRINK_FACTOR = 10.0
# One KF block per axis (see LinearKFEstimator): states and measurement rows inside a block.
BLOCK_POSITION, BLOCK_VELOCITY, BLOCK_FEET = 0, 1, slice(2, 2 + NUM_LEGS)
BLOCK_STATES = 2 + NUM_LEGS
ROW_OFFSETS, ROW_VELOCITY, ROW_HEIGHTS = slice(0, NUM_LEGS), NUM_LEGS, slice(NUM_LEGS + 1, 2 * NUM_LEGS + 1)
BLOCK_ROWS = 2 * NUM_LEGS + 1
HORIZONTAL, VERTICAL = 0, 1  # covariance blocks: x and y share one, z has its own


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise and timing of the linear KF (defaults: Cheetah-Software `mini-cheetah-defaults.yaml`)."""

    dt_s: float = 0.002  # s, estimator period (controller_dt)
    imu_process_noise_position: float = 0.02  # m^2/s; body-position variance per step is dt/20 x this
    imu_process_noise_velocity: float = 0.02  # m/s^3; body-velocity variance per step is dt x 9.8/20 x this
    foot_process_noise_position: float = 0.002  # m^2/s; foot-position variance per step is dt x this
    foot_sensor_noise_position: float = 0.001  # m^2, variance of the kinematic body-minus-foot offset
    foot_sensor_noise_velocity: float = 0.1  # (m/s)^2, variance of the kinematic body velocity
    foot_height_sensor_noise: float = 0.001  # m^2, variance of a stance foot's height (ground at z = 0)
    trust_window: float = 0.2  # 1, fraction of stance at each end over which contact trust ramps
    high_suspect_number: float = 100.0  # 1, noise of a zero-trust foot is (1 + this) times nominal
    initial_covariance: float = 100.0  # m^2 and (m/s)^2, diagonal of the initial state covariance

    def __post_init__(self) -> None:
        if self.dt_s <= 0.0:
            raise ValueError(f"dt_s must be positive, got {self.dt_s}")
        if not 0.0 < self.trust_window <= 0.5:
            raise ValueError(f"trust_window must be in (0, 0.5], got {self.trust_window}")


@dataclass(frozen=True)
class OrientationEstimate:
    """Orientation and IMU rates of one sample, initial yaw removed."""

    R_wb: np.ndarray  # (3, 3) body-to-world rotation
    rpy: np.ndarray  # (3,) rad, ZYX roll, pitch, yaw
    quat_wxyz: np.ndarray  # (4,) body-to-world unit quaternion
    omega_body: np.ndarray  # (3,) rad/s, body frame
    omega_world: np.ndarray  # (3,) rad/s, world frame
    accel_world: np.ndarray  # (3,) m/s^2, world frame, gravity removed


@dataclass(frozen=True)
class StateEstimate:
    """Body state at one estimator tick; each vector is in the frame its name gives."""

    position: np.ndarray  # (3,) m, body CoM, world frame
    velocity_world: np.ndarray  # (3,) m/s
    velocity_body: np.ndarray  # (3,) m/s
    rpy: np.ndarray  # (3,) rad, ZYX roll, pitch, yaw
    omega_body: np.ndarray  # (3,) rad/s
    omega_world: np.ndarray  # (3,) rad/s
    quat_wxyz: np.ndarray  # (4,) body-to-world unit quaternion
    R_wb: np.ndarray  # (3, 3) body-to-world rotation
    accel_world: np.ndarray  # (3,) m/s^2, linear acceleration without gravity
    foot_positions_world: np.ndarray  # (4, 3) m, KF foot states in leg order


def quat_to_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Body-to-world rotation matrix of a (not necessarily unit) quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float).tolist()
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ])


def rotation_to_rpy(R_wb: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) in rad of R_wb = Rz(yaw) Ry(pitch) Rx(roll)."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = np.asarray(R_wb, dtype=float).tolist()
    pitch = math.asin(max(-1.0, min(1.0, -r20)))
    return np.array([math.atan2(r21, r22), pitch, math.atan2(r10, r00)])


def _trust(phase: float, trust_window: float) -> float:
    """Contact trust of one foot: phase / window early in stance, (1 - phase) / window late, else 1."""
    return min(max(min(phase, 1.0 - phase) / trust_window, 0.0), 1.0)


def contact_trust(contact_phase: np.ndarray, trust_window: float) -> np.ndarray:
    """Per-foot contact trust in [0, 1] from stance progress (0 in swing, capped at 1)."""
    return np.array([_trust(phase, trust_window) for phase in np.asarray(contact_phase, float).tolist()])


class _InputBuffer:
    """Copies fixed-shape named inputs into one preallocated array and rejects NaN/inf cheaply."""

    def __init__(self, shapes: dict[str, tuple[int, ...]]):
        self._names, self._shapes = tuple(shapes), tuple(shapes.values())
        bounds = np.cumsum([0] + [math.prod(shape) for shape in self._shapes]).tolist()
        self.buffer = np.empty(bounds[-1])
        self.offsets = dict(zip(self._names, bounds))
        self.views = tuple(self.buffer[a:b].reshape(s) for a, b, s in zip(bounds, bounds[1:], self._shapes))

    def load(self, arrays: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """Copy ``arrays`` in and return float64 views of them; ValueError names a bad input."""
        for name, array, shape, view in zip(self._names, arrays, self._shapes, self.views):
            if getattr(array, "shape", None) != shape and np.shape(array) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(array)}")
            view[...] = array
        if not math.isfinite(self.buffer.dot(self.buffer)):  # NaN or inf anywhere propagates
            for name, view in zip(self._names, self.views):
                if not np.isfinite(view).all():
                    raise ValueError(f"{name} contains NaN or inf: {view.tolist()}")
        return self.views

    def rows(self, first: str, count: int) -> np.ndarray:
        """(count, 3) view of consecutive 3-vectors starting at input ``first``."""
        start = self.offsets[first]
        return self.buffer[start : start + 3 * count].reshape(count, 3)


class OrientationEstimator:
    """IMU pass-through as on the Mini Cheetah: no filtering; the first sample's yaw is removed."""

    def __init__(self) -> None:
        self._inputs = _InputBuffer({"quat_wxyz": (4,), "gyro": (3,), "accel": (3,)})
        self._initial_half_yaw: tuple[float, float] | None = None  # cos, sin of yaw0 / 2

    def reset(self) -> None:
        """Forget the initial yaw; the next sample defines heading zero again."""
        self._initial_half_yaw = None

    def update(self, quat_wxyz: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> OrientationEstimate:
        """Orientation from the IMU quaternion, gyro (rad/s, body) and specific force (m/s^2, body)."""
        return self._step(*self._inputs.load((quat_wxyz, gyro, accel)))

    def _step(self, quat_wxyz: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> OrientationEstimate:
        """Update from inputs already checked for shape and finiteness."""
        w, x, y, z = quat_wxyz.tolist()
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm == 0.0:
            raise ValueError("quat_wxyz has zero norm")
        if self._initial_half_yaw is None:
            half_yaw = 0.5 * math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
            self._initial_half_yaw = (math.cos(half_yaw), math.sin(half_yaw))
        c, s = self._initial_half_yaw
        # q(yaw0)^-1 (x) q, with q(yaw0) = (c, 0, 0, s).
        quat = np.array([c * w + s * z, c * x + s * y, c * y - s * x, c * z - s * w]) / norm
        R_wb = quat_to_rotation(quat)
        accel_world = R_wb.dot(accel)
        accel_world -= GRAVITY_WORLD_MPS2
        return OrientationEstimate(R_wb, rotation_to_rpy(R_wb), quat, gyro.copy(), R_wb.dot(gyro), accel_world)


class LinearKFEstimator:
    """Linear KF on [p_body, v_body, p_foot x 4] (world frame) from IMU acceleration and leg kinematics.

    The filter of facts section 3.2 (28 measurements: per foot the body-minus-foot offset, the body
    velocity seen through the leg and the foot height, noise scaled by contact trust), computed in
    an exactly equivalent, cheaper form. A, Q, C and R never couple the x, y and z axes and P0 is
    diagonal, so P stays block-diagonal per axis: each axis is a 6-state filter [p, v, 4 feet], and
    x and y share one covariance (same noise, same rows). The four velocity rows of an axis carry
    independent noise on the same state, so they are fused into one information-weighted row. The
    x/y blocks have no height rows; zero rows with zero innovation pad them to the z block's size.
    """

    PADDING_VARIANCE = 1.0  # any positive value: padded rows have zero C and zero innovation

    def __init__(self, config: EstimatorConfig):
        self._config = config
        dt = config.dt_s
        self._A = np.eye(BLOCK_STATES)
        self._A[BLOCK_POSITION, BLOCK_VELOCITY] = dt
        self._A_T = self._A.T.copy()
        self._C = np.zeros((2, BLOCK_ROWS, BLOCK_STATES))
        self._C[:, ROW_OFFSETS, BLOCK_POSITION] = 1.0
        self._C[:, ROW_OFFSETS, BLOCK_FEET] = -np.eye(NUM_LEGS)
        self._C[:, ROW_VELOCITY, BLOCK_VELOCITY] = 1.0
        self._C[VERTICAL, ROW_HEIGHTS, BLOCK_FEET] = np.eye(NUM_LEGS)
        self._C_T = self._C.transpose(0, 2, 1).copy()
        self._q_body = [dt / 20.0 * config.imu_process_noise_position, dt * 9.8 / 20.0 * config.imu_process_noise_velocity]
        self._r_offsets = [config.foot_sensor_noise_position] * NUM_LEGS
        self._r_padding = [self.PADDING_VARIANCE] * NUM_LEGS
        self._noise = np.zeros(BLOCK_STATES + 2 * BLOCK_ROWS)  # this tick's Q and R diagonals
        self._q_diag = self._noise[:BLOCK_STATES]  # same for both blocks
        self._r_diag = self._noise[BLOCK_STATES:].reshape(2, BLOCK_ROWS)
        self._feet_minus_body = np.zeros((BLOCK_STATES, NUM_LEGS))  # X @ this = p_foot - p_body
        self._feet_minus_body[BLOCK_POSITION] = -1.0
        self._feet_minus_body[BLOCK_FEET] = np.eye(NUM_LEGS)
        self._X = np.zeros((3, BLOCK_STATES))  # rows x, y, z; columns p_body, v_body, feet
        self._position, self._velocity, self._feet = self._X[:, 0], self._X[:, 1], self._X[:, BLOCK_FEET]
        self._P = np.zeros((2, BLOCK_STATES, BLOCK_STATES))  # horizontal (x and y), vertical (z)
        self._P_diag = self._P.reshape(2, -1)[:, :: BLOCK_STATES + 1]
        self._P_work = np.empty_like(self._P)
        self._CP = np.empty((2, BLOCK_ROWS, BLOCK_STATES))
        self._S = np.empty((2, BLOCK_ROWS, BLOCK_ROWS))
        self._S_diag = self._S.reshape(2, -1)[:, :: BLOCK_ROWS + 1]
        self._innovation = np.zeros((3, BLOCK_ROWS))  # rows x, y, z; x and y height rows stay 0
        self._innovation_offsets = self._innovation[:, ROW_OFFSETS]
        self._innovation_velocity = self._innovation[:, ROW_VELOCITY]
        self._innovation_heights = self._innovation[2, ROW_HEIGHTS]
        self._X_horizontal, self._innovation_horizontal = self._X[0:2], self._innovation[0:2]
        self._inputs = _InputBuffer({
            "R_wb": (3, 3), "omega_body": (3,), "accel_world": (3,), "foot_rel_body": (NUM_LEGS, 3),
            "foot_vel_rel_body": (NUM_LEGS, 3), "contact_phase": (NUM_LEGS,),
        })
        self._feet_input = self._inputs.rows("foot_rel_body", 2 * NUM_LEGS)
        self.reset(np.zeros(3))

    def reset(self, position: np.ndarray, velocity_world: np.ndarray | None = None,
              foot_positions_world: np.ndarray | None = None) -> None:
        """Restart at ``position`` (m) and ``velocity_world`` (m/s, default 0) with P = P0 I.

        Feet (4, 3, m, world) default to the ground point directly below the body.
        """
        self._position[:] = position
        self._velocity[:] = 0.0 if velocity_world is None else velocity_world
        self._feet[:] = [[position[0]], [position[1]], [0.0]]
        if foot_positions_world is not None:
            self._feet[:] = np.asarray(foot_positions_world, dtype=float).T
        self._P[:] = 0.0
        self._P_diag[:] = self._config.initial_covariance

    @property
    def position(self) -> np.ndarray:
        """(3,) m, body CoM in the world frame."""
        return self._position.copy()

    @property
    def velocity_world(self) -> np.ndarray:
        """(3,) m/s, body velocity in the world frame."""
        return self._velocity.copy()

    @property
    def foot_positions_world(self) -> np.ndarray:
        """(4, 3) m, foot positions in the world frame, leg order FR, FL, HR, HL."""
        return self._feet.T.copy()

    @property
    def covariance(self) -> np.ndarray:
        """(18, 18) covariance of [p_body, v_body, p_FR, p_FL, p_HR, p_HL], assembled from the blocks."""
        full = np.zeros((6 + 3 * NUM_LEGS, 6 + 3 * NUM_LEGS))
        for axis, block in enumerate((HORIZONTAL, HORIZONTAL, VERTICAL)):
            index = [axis, 3 + axis] + [6 + 3 * leg + axis for leg in range(NUM_LEGS)]
            full[np.ix_(index, index)] = self._P[block]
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
        self._step(R_wb, omega_body, accel_world, self._feet_input, contact_phase)

    def _update_noise(self, contact_phase: np.ndarray) -> tuple[list[float], list[float]]:
        """Write this tick's Q and R diagonals (trust law); return fused-velocity weights and 1 - trust."""
        config = self._config
        trust = [_trust(phase, config.trust_window) for phase in contact_phase.tolist()]
        suspicion = [1.0 + config.high_suspect_number * (1.0 - t) for t in trust]
        information = sum([1.0 / s for s in suspicion])  # of the four velocity rows, in 1 / R_velocity
        foot_process = config.dt_s * config.foot_process_noise_position
        r_head = self._r_offsets + [config.foot_sensor_noise_velocity / information]
        self._noise[:] = (
            self._q_body + [foot_process * s for s in suspicion] + r_head + self._r_padding + r_head
            + [config.foot_height_sensor_noise * s for s in suspicion]
        )
        return [t / (s * information) for t, s in zip(trust, suspicion)], [1.0 - t for t in trust]

    def _step(self, R_wb: np.ndarray, omega_body: np.ndarray, accel_world: np.ndarray,
              feet_body: np.ndarray, contact_phase: np.ndarray) -> None:
        """Update from checked inputs; feet_body (8, 3) stacks foot positions and foot velocities."""
        X, P = self._X, self._P
        velocity_weights, distrust = self._update_noise(contact_phase)
        # Predict: p += dt v, v += dt a, feet constant; P = A P A^T + Q.
        self._position += self._config.dt_s * self._velocity
        self._velocity += self._config.dt_s * accel_world
        np.matmul(self._A, P, out=self._P_work)
        np.matmul(self._P_work, self._A_T, out=P)
        self._P_diag += self._q_diag
        # Innovations y - C x per axis, blended by trust against the predicted state.
        offsets = R_wb.dot(feet_body[:NUM_LEGS].T)  # (3, 4): R p_rel, foot minus body in world axes
        np.subtract(X.dot(self._feet_minus_body), offsets, out=self._innovation_offsets)  # y = -R p_rel
        # Velocity rows: y_i = v - trust_i (v + R (omega x p_rel,i + v_rel,i)), fused with the weights.
        # The sum over feet is linear in p_rel and v_rel, so it is taken in the body frame first.
        (px, py, pz), (vx, vy, vz) = np.matmul(velocity_weights, feet_body.reshape(2, NUM_LEGS, 3)).tolist()
        wx, wy, wz = omega_body.tolist()
        u = (wy * pz - wz * py + vx, wz * px - wx * pz + vy, wx * py - wy * px + vz)
        weight_sum = sum(velocity_weights)
        self._innovation_velocity[:] = [
            -(r0 * u[0] + r1 * u[1] + r2 * u[2]) - weight_sum * v
            for (r0, r1, r2), v in zip(R_wb.tolist(), self._velocity.tolist())
        ]
        # Height rows (z only): y_i = (1 - trust_i) (p_z + (R p_rel,i)_z) against p_foot,z.
        body_z = X[2, BLOCK_POSITION]
        self._innovation_heights[:] = [
            d * (body_z + offset_z) - foot_z
            for d, offset_z, foot_z in zip(distrust, offsets[2].tolist(), self._feet[2].tolist())
        ]
        # Correct: K = P C^T S^-1 = (S^-1 C P)^T, S by LU; x and y share the horizontal gain.
        CP = np.matmul(self._C, P, out=self._CP)
        np.matmul(CP, self._C_T, out=self._S)
        self._S_diag += self._r_diag
        gain_T = np.linalg.solve(self._S, CP)
        self._X_horizontal += self._innovation_horizontal.dot(gain_T[HORIZONTAL])
        X[2] += self._innovation[2].dot(gain_T[VERTICAL])
        P -= np.matmul(gain_T.transpose(0, 2, 1), CP, out=self._P_work)
        np.add(P, P.transpose(0, 2, 1), out=self._P_work)
        np.multiply(self._P_work, 0.5, out=P)
        horizontal = P[HORIZONTAL]  # det(P[0:2, 0:2]) = P_xx P_yy, and P_xx = P_yy
        if horizontal[0, 0] ** 2 > HORIZONTAL_DET_LIMIT_M4:
            horizontal[0, 1:] = 0.0
            horizontal[1:, 0] = 0.0
            horizontal[0, 0] /= HORIZONTAL_SHRINK_FACTOR


class StateEstimator:
    """Orientation estimator followed by the linear KF, as run each tick on the Mini Cheetah."""

    def __init__(self, config: EstimatorConfig):
        self.orientation = OrientationEstimator()
        self.kf = LinearKFEstimator(config)
        self._inputs = _InputBuffer({
            "imu_quat": (4,), "gyro": (3,), "accel": (3,), "foot_rel_body": (NUM_LEGS, 3),
            "foot_vel_rel_body": (NUM_LEGS, 3), "contact_phase": (NUM_LEGS,),
        })
        self._feet_input = self._inputs.rows("foot_rel_body", 2 * NUM_LEGS)

    def reset(self, position: np.ndarray) -> None:
        """Restart both estimators; the KF starts at ``position`` (m, world) at rest."""
        self.orientation.reset()
        self.kf.reset(position)

    def update(self, imu_quat: np.ndarray, gyro: np.ndarray, accel: np.ndarray, foot_rel_body: np.ndarray,
               foot_vel_rel_body: np.ndarray, contact_phase: np.ndarray) -> StateEstimate:
        """Estimate from one IMU sample (wxyz, rad/s, m/s^2 specific force) and the leg kinematics."""
        arrays = (imu_quat, gyro, accel, foot_rel_body, foot_vel_rel_body, contact_phase)
        quat, gyro, accel, *_, contact_phase = self._inputs.load(arrays)
        orientation = self.orientation._step(quat, gyro, accel)
        R_wb = orientation.R_wb
        self.kf._step(R_wb, orientation.omega_body, orientation.accel_world, self._feet_input, contact_phase)
        state = self.kf._X.T.copy()  # rows p_body, v_body, feet
        return StateEstimate(
            position=state[BLOCK_POSITION], velocity_world=state[BLOCK_VELOCITY],
            velocity_body=state[BLOCK_VELOCITY].dot(R_wb), rpy=orientation.rpy,
            omega_body=orientation.omega_body, omega_world=orientation.omega_world,
            quat_wxyz=orientation.quat_wxyz, R_wb=R_wb, accel_world=orientation.accel_world,
            foot_positions_world=state[BLOCK_FEET],
        )
