"""A stand-up simulated once and replayed for every robot of a batch.

The stand-up controller reads only the noiseless encoders, so its physics is the same for every
seed; only the estimator, fed with each robot's IMU noise, differs. `record_stand_up` stands one
simulation up as its `reset` does and records what its estimator read at every tick (MuJoCo's
sensor buffer, joint angles and speeds) and the physics state it ends in; it stands it up a second
time with another seed and refuses (RuntimeError) if the two differ. `replay_stand_up` gives a
re-seeded robot that end state and runs its estimator ticks, with its own noise draws, over the
recorded readings: what its own stand-up would have computed (tests/test_batch.py compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_sim import batched_kernels
from robot_sim.constants import NUM_LEGS
from robot_sim.simulation import STAND_UP_CONTACT_PHASE, Simulation

_STAND_UP_PHASES = np.full(NUM_LEGS, STAND_UP_CONTACT_PHASE)
IMU_NOISE_DRAWS = 9  # uniform draws per estimator tick: orientation, gyro, accelerometer (3 each)


@dataclass(frozen=True)
class StandUpRecord:
    """What a stand-up's estimator ticks read (per tick) and the physics state it ends in."""

    sensordata: np.ndarray  # (T, sensors) MuJoCo's sensor buffer at the start of each tick (before noise)
    q: np.ndarray  # (T, 12) joint angles
    qd: np.ndarray  # (T, 12) joint speeds
    physics: object  # MjData snapshot after the last tick (Plant.snapshot)


def _stand_up_once(simulation: Simulation, seed: int) -> StandUpRecord:
    """Stand ``simulation`` up with ``seed`` (as its reset does) and record what its estimator read."""
    simulation.begin_episode(seed)
    plant, rows = simulation.plant, []
    while not simulation.stand_up.done:
        q, qd = plant.encoders()
        rows.append((plant.sensordata_view.copy(), q.copy(), qd.copy()))
        simulation.stand_up_tick()
    sensordata, q, qd = (np.array(column) for column in zip(*rows))
    return StandUpRecord(sensordata, q, qd, plant.snapshot())


def record_stand_up(simulation: Simulation) -> StandUpRecord:
    """The stand-up of ``simulation``, recorded; RuntimeError if a second seed would stand it up differently."""
    record, check = (_stand_up_once(simulation, seed) for seed in (simulation.seed, simulation.seed + 1))
    same = all(np.array_equal(a, b) for a, b in ((record.sensordata, check.sensordata), (record.q, check.q),
                                                    (record.qd, check.qd)))
    if not same:
        raise RuntimeError("the stand-up's physics depends on the seed, so one recorded stand-up cannot serve "
                           "every robot of a batch; run these episodes with Simulation.reset")
    return record


def replay_stand_up(simulation: Simulation, record: StandUpRecord, seed: int, rows: tuple) -> None:
    """Re-seed ``simulation``, put it in the record's end state and run its estimator over the stand-up.

    rows = (half_yaw, X, prior_input, imu, legs, contact, estimate): the robot's rows of a batch's
    estimator arrays, written here (the simulation's own estimator objects are not updated).
    """
    half_yaw, X, prior_input, imu, legs, contact, estimate = rows
    simulation.begin_episode(seed)
    simulation.plant.restore(record.physics)
    X[:], prior_input[:] = simulation.estimator.kf.compiled_arrays()
    half_yaw[:] = simulation.compiled._half_yaw
    uniform = simulation.rng.random((record.q.shape[0], IMU_NOISE_DRAWS))  # the stand-up's IMU noise draws
    compiled, plant = simulation.compiled, simulation.plant
    if not batched_kernels.replay_stand_up(record.sensordata, record.q, record.qd, uniform, plant.imu_addresses,
                                           plant.noise_bounds, compiled._geometry, compiled._hips, _STAND_UP_PHASES,
                                           half_yaw, X, prior_input, compiled._kf_params, imu, legs, contact,
                                           estimate):
        raise ValueError("a recorded stand-up reading is not finite; the batch cannot start")
