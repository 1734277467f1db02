"""Many simulated robots of one scenario stepped together: one compiled call per tick for all their controllers.

    batch = BatchedSimulation([build_simulation(scenario) for _ in range(8)])
    batch.start(seeds)                       # each robot reset with its seed and stood up
    batch.step(commands)                     # (N, 3) [wz, vx, vy]: one control tick of every robot that stands

Every robot keeps its own `Simulation` (MuJoCo model and data, random stream, MPC): the MPC solves,
the physics steps and the fall check run per robot through that simulation's own code; the
stand-up is simulated once and replayed (`start`).
What a batch shares is the per-tick controller work between them: the estimator tick, the command
filter and attitude integral, the leg side and the motor model run as one compiled loop over the
robots (`batched_kernels.py`) on stacked arrays, calling the single-robot kernels per robot, so a
robot in a batch follows the trajectory it follows alone (`tests/test_batch.py`: equal to 1e-9
over the first second; a collection's arrays are identical). All robots share the gait clock:
they start trotting at the same tick. During a batch the controller state lives here; each
`Simulation`'s estimator and locomotion objects are stale until its next `reset`.
Scenarios with scheduled disturbances (gravity fields, impulses) or encoder noise are not batched,
nor is the e-stop: run them on `Simulation` (the tools choose that path for them).
"""

from __future__ import annotations

import numpy as np
from numba.typed import List

from robot_sim.batched_kernels import estimate_and_filter, legs_and_first_motor_step, motor_step
from robot_sim.batched_stand_up import StandUpRecord, record_stand_up, replay_stand_up
from robot_sim.constants import NUM_LEGS
from robot_sim.estimator_kernel import (ESTIMATE_SIZE, EST_OMEGA_WORLD, EST_VELOCITY_BODY, LEG_COLUMNS,
                                        estimate_from_vector)
from robot_sim.scenario import ScenarioConfig
from robot_sim.simulation import RobotState, RobotStatus, Simulation

def batch_refusal(scenario: ScenarioConfig, backend: str = "compiled") -> str | None:
    """Why simulations of this scenario and backend cannot run in a batch, or None when they can."""
    if backend != "compiled":
        return f"backend {backend!r} (a batch runs the compiled kernels)"
    if scenario.disturbances.gravity.enabled or scenario.disturbances.impulses:
        return "scheduled disturbances (gravity field or impulses)"
    if scenario.imu.encoder_angle_noise_rad or scenario.imu.encoder_speed_noise_rps:
        return "encoder noise"
    return None


def _refusal(simulation: Simulation) -> str | None:
    """Why this simulation cannot run in a batch, or None."""
    plant = simulation.plant
    slices = (plant._joint_qpos_slice, plant._joint_qvel_slice, plant._actuator_slice)
    if not all(isinstance(index, slice) for index in slices):
        return "joints or actuators that are not consecutive in MuJoCo"
    return batch_refusal(simulation.scenario, simulation.backend)


class BatchedSimulation:
    """N robots of one scenario, each its own `Simulation`, stepped tick by tick together."""

    def __init__(self, simulations: list[Simulation]):
        if not simulations:
            raise ValueError("a batch needs at least one simulation")
        for simulation in simulations:
            reason = _refusal(simulation)
            if reason is not None:
                raise ValueError(f"this simulation cannot run in a batch: {reason}; step it alone with "
                                 f"Simulation.step")
            if simulation.scenario != simulations[0].scenario:
                raise ValueError("every simulation of a batch must have the same scenario; batch them per scenario")
        self.simulations = simulations
        self.size = n = len(simulations)
        first = simulations[0]
        self.control_dt = first.control_dt
        self.physics_per_tick = first.physics_per_tick
        self._stack_arrays(n)
        self._link_mujoco(simulations)
        self._copy_constants(first)
        self.active = np.zeros(n, dtype=bool)
        self.tick = 0
        self._stand_up: StandUpRecord | None = None

    # ---- construction ----------------------------------------------------------------------
    def _stack_arrays(self, n: int) -> None:
        """The per-robot controller state, stacked on a leading robot axis."""
        self.uniform = np.zeros((n, 9))
        self.half_yaw, self.X, self.prior_input = np.zeros((n, 3)), np.zeros((n, 4, 6)), np.zeros((n, 2, 42))
        self.imu, self.legs = np.zeros((n, 10)), np.zeros((n, NUM_LEGS, LEG_COLUMNS))
        self.contact, self.estimate = np.zeros((n, NUM_LEGS, 6)), np.zeros((n, ESTIMATE_SIZE))
        self.R = np.zeros((n, 3, 3))
        self.command, self.operator = np.zeros((n, 3)), np.zeros((n, 3))  # total and operator commands
        self.v_des, self.position_des, self.attitude_integral = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
        self._v_des_column = np.zeros((n, 3, 1))  # [vx_des, vy_des, 0] per robot, for one stacked matmul
        self.v_des_world = np.zeros((n, 3))
        self.turn_T, self._turn_rate = np.zeros((n, 3, 3)), np.full(n, np.nan)
        self.forces_world, self.swing_start = np.zeros((n, NUM_LEGS, 3)), np.zeros((n, NUM_LEGS, 3))
        self.footholds, self.p_des = np.zeros((n, NUM_LEGS, 3)), np.zeros((n, NUM_LEGS, 3))
        self.v_leg, self.force_ff = np.zeros((n, NUM_LEGS, 3)), np.zeros((n, NUM_LEGS, 3))
        self.torque = np.zeros((n, 3 * NUM_LEGS))
        self._ok = np.ones(n, dtype=bool)

    def _link_mujoco(self, simulations: list[Simulation]) -> None:
        """Typed lists of each robot's MjData buffers (MuJoCo never moves them) and their offsets."""
        plants = [simulation.plant for simulation in simulations]
        self._sensordata = List([plant.sensordata_view for plant in plants])
        self._qpos = List([plant.data.qpos for plant in plants])
        self._qvel = List([plant.data.qvel for plant in plants])
        self._ctrl = List([plant.data.ctrl for plant in plants])
        first = plants[0]
        self._starts = np.array([first._joint_qpos_slice.start, first._joint_qvel_slice.start,
                                 first._actuator_slice.start], dtype=np.int64)
        self._physics_steps = [plant.step_with_ctrl_set for plant in plants]

    def _copy_constants(self, first: Simulation) -> None:
        """What every robot of the scenario shares: geometry, filter parameters, gait tables, motor model."""
        compiled, locomotion, plant = first.compiled, first.locomotion, first.plant
        self._imu_adr, self._bounds = plant.imu_addresses, plant.noise_bounds
        self._geometry, self._hips, self._kf_params = compiled._geometry, compiled._hips, compiled._kf_params
        config = locomotion.config
        self._filter_params = np.array([config.command_filter_gain, locomotion.dt, config.attitude_integral_limit])
        self._gait, self._schedule = locomotion.gait, locomotion._schedule
        self._mpc_every = config.mpc.iterations_between_mpc
        self._nominal, self._interleave = locomotion.planner.nominal, locomotion.planner.interleave
        self._foothold_params, self._loco_hips = locomotion._foothold_params, locomotion.hip_positions
        gear, back_emf, per_volt, voltage, limit = plant._motor_arrays
        self._motor = np.stack([gear, back_emf, limit]).astype(float)
        self._torque_per_volt, self._voltage = float(per_volt), float(voltage)

    # ---- episodes --------------------------------------------------------------------------
    def start(self, seeds: list[int]) -> None:
        """Reset robot i with seeds[i] and stand it up; all then trot from tick 0.

        The stand-up's physics does not depend on the seed (it reads only the noiseless encoders),
        so it is simulated once per batch and replayed: each robot gets the physics state it ends
        in and runs its own estimator ticks, with its own noise draws, on the recorded sensor
        readings, which is what its own stand-up would compute. With fewer seeds than robots, the
        remaining robots sit out (inactive) this run.
        """
        if len(seeds) > self.size:
            raise ValueError(f"{len(seeds)} seeds for a batch of {self.size} robots; build a larger batch")
        if self._stand_up is None:
            self._stand_up = record_stand_up(self.simulations[0])
        self.active[:] = False
        for i, seed in enumerate(seeds):
            self._stand(i, int(seed))
            self.active[i] = True
        self._rngs = [simulation.rng for simulation in self.simulations]  # begin_episode made new generators
        self.tick = 0
        self._gait.reset()
        self._was_stance = np.ones(NUM_LEGS, dtype=bool)
        self._turn_rate[:] = np.nan

    def _stand(self, i: int, seed: int) -> None:
        """Robot i re-seeded and stood up by replay (its estimator rows written here), then trotting from rest."""
        simulation = self.simulations[i]
        rows = (self.half_yaw[i], self.X[i], self.prior_input[i], self.imu[i], self.legs[i], self.contact[i],
                self.estimate[i])
        replay_stand_up(simulation, self._stand_up, seed, rows)
        simulation.start_locomotion(estimate_from_vector(self.estimate[i]))
        locomotion = simulation.locomotion
        self.v_des[i], self.position_des[i] = locomotion.v_des, locomotion.position_des
        self.attitude_integral[i], self.forces_world[i] = locomotion.attitude_integral, locomotion.forces_world
        self.swing_start[i], self.footholds[i] = locomotion.swing_start, locomotion.footholds

    @property
    def time_s(self) -> float:
        """Locomotion time (s) of the batch (every robot that still walks reads the same clock)."""
        walking = np.flatnonzero(self.active)
        return self.simulations[int(walking[0]) if walking.size else 0].time_s

    def contact_phase(self) -> np.ndarray:
        """(4,) the paper's contact phase of this tick (the gait clock is shared; read-only)."""
        return self._gait.contact_phase()

    def state(self, i: int) -> RobotState:
        """What robot i published in the last tick (as `Simulation.step` returns it)."""
        simulation = self.simulations[i]
        time_s, contact_phase, stance_progress = self._published
        status = RobotStatus.OK if simulation.fall is None else RobotStatus.FALLEN
        return RobotState(time_s, estimate_from_vector(self.estimate[i]), contact_phase, stance_progress,
                          self.operator[i].copy(), self.command[i].copy(), status, simulation.fall)

    def velocity(self) -> np.ndarray:
        """(N, 3) estimated [wz world, vx body, vy body] of every robot (rows of fallen robots are stale)."""
        e = self.estimate
        return np.column_stack([e[:, EST_OMEGA_WORLD.start + 2], e[:, EST_VELOCITY_BODY.start],
                                e[:, EST_VELOCITY_BODY.start + 1]])

    # ---- one control tick ------------------------------------------------------------------
    def step(self, command: np.ndarray, delta_u: np.ndarray | None = None) -> np.ndarray:
        """One control tick of every active robot: operator commands (N, 3) [wz, vx, vy] plus optional deltas.

        Returns the mask of robots that fell in this tick; they become inactive and their rows stay
        as they were at the fall. `command` (N, 3) afterwards holds the total commands executed.
        """
        command = np.asarray(command, dtype=float)
        delta = np.zeros(3) if delta_u is None else np.asarray(delta_u, dtype=float)
        total = command + delta  # as Simulation.step: the total is command + delta, zeros without one
        if total.shape != (self.size, 3) or not np.all(np.isfinite(total)):
            raise ValueError(f"command and delta_u must give ({self.size}, 3) finite numbers [wz rad/s, vx m/s, "
                             f"vy m/s], one row per robot; got shapes {command.shape} and {delta.shape}")
        self.command[:] = total
        self.operator[:] = command
        active = self.active
        indices = np.flatnonzero(active).tolist()
        gait = self._gait
        self._published = (self.time_s, gait.contact_phase(), gait.stance_progress())  # as the tick publishes them
        for i in indices:
            self._rngs[i].random(out=self.uniform[i])
        estimate_and_filter(active, self._sensordata, self._qpos, self._qvel, self._starts, self._imu_adr,
                            self.uniform, self._bounds, self._geometry, self._hips, self.half_yaw, self.X,
                            self.prior_input, self._kf_params, gait.stance_progress(), self.imu, self.legs,
                            self.contact, self.estimate, self.R, self.command, self.v_des, self.attitude_integral,
                            self._filter_params, self._ok)
        if not self._ok[indices].all():
            bad = [i for i in indices if not self._ok[i]]
            raise ValueError(f"robots {bad}: an IMU or encoder reading is not finite; the batch cannot go on")
        self._v_des_column[:, :2, 0] = self.v_des
        np.matmul(self.R, self._v_des_column, out=self.v_des_world[:, :, None])  # per robot R_wb @ [vx, vy, 0]
        self.position_des += self.control_dt * self.v_des_world[:, :2]
        if self.tick % self._mpc_every == 0:
            for i in indices:
                self._solve_mpc(i)
        self._turn_matrices(indices)
        self._legs()
        gait.advance()
        self.tick += 1
        return self._physics(indices)

    def _solve_mpc(self, i: int) -> None:
        """Robot i's convex MPC through its own locomotion object (the same code as alone)."""
        locomotion = self.simulations[i].locomotion
        locomotion.v_des[:] = self.v_des[i]
        locomotion.attitude_integral[:] = self.attitude_integral[i]
        locomotion.position_des = self.position_des[i].copy()
        locomotion.gait.tick = self._gait.tick
        locomotion._solve_mpc(estimate_from_vector(self.estimate[i]), self.legs[i, :, 6:9], float(self.command[i, 0]),
                              self.v_des_world[i])
        self.position_des[i], self.forces_world[i] = locomotion.position_des, locomotion.forces_world

    def _turn_matrices(self, indices: list[int]) -> None:
        """Each robot's stance turn matrix for its yaw-rate command (recomputed only when the command changes)."""
        for i in indices:
            rate = self.command[i, 0]
            if rate != self._turn_rate[i]:
                self.turn_T[i] = self.simulations[i].locomotion.planner._turn(float(rate))
                self._turn_rate[i] = rate

    def _legs(self) -> None:
        """The leg side and the first physics step's motor model of every active robot, in one call."""
        schedule = self._schedule[self._gait.tick]
        legs_and_first_motor_step(
            self.active, self.estimate, self.R, self.v_des, self.command, self.turn_T, self._nominal,
            self._interleave, schedule.swing_remaining_s, schedule.stance, self._was_stance, schedule.shape_table,
            self._foothold_params, self._loco_hips, self.forces_world, schedule.kp_cartesian, schedule.kd_cartesian,
            schedule.kd_joint, self.legs, self._qvel, self._ctrl, self._starts, self.footholds, self.swing_start,
            self.p_des, self.v_leg, self.force_ff, self.torque, self._motor, self._torque_per_volt, self._voltage)
        self._was_stance = schedule.stance

    def _physics(self, indices: list[int]) -> np.ndarray:
        """The physics steps of the tick for every active robot, then each robot's fall check."""
        for step in range(self.physics_per_tick):
            if step:
                motor_step(self.active, self.torque, self._qvel, self._ctrl, self._starts, self._motor,
                           self._torque_per_volt, self._voltage)
            for i in indices:
                self._physics_steps[i]()
        fell = np.zeros(self.size, dtype=bool)
        for i in indices:
            simulation = self.simulations[i]
            simulation._check_fall()
            if simulation.fall is not None:
                fell[i] = True
                self.active[i] = False
        return fell
