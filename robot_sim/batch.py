"""Many episodes per worker process: one simulation per scenario, re-seeded for each episode.

Building a simulation compiles its MJCF, tabulates the gait and sets the MPC up; a worker that
runs a chunk of episodes builds each scenario once and re-seeds it (`Simulation.reset(seed)`),
which gives exactly the trajectory of a new instance with that seed (tests/test_batch.py). For
batched runs it also keeps one `BatchedSimulation` per scenario, grown to the largest batch asked for.
`worker_cache()` is one such cache per process, so a worker process builds its simulations once
for all the tasks it runs, not once per task.
"""

from __future__ import annotations

from robot_sim.batched_simulation import BatchedSimulation
from robot_sim.scenario import ScenarioConfig
from robot_sim.simulation import RobotState, Simulation, build_simulation


class SimulationCache:
    """The simulations of one worker task, one per scenario, reused episode after episode."""

    def __init__(self, backend: str = "compiled"):
        self.backend = backend
        self._simulations: list[tuple[ScenarioConfig, Simulation]] = []
        self._batches: list[tuple[ScenarioConfig, BatchedSimulation]] = []
        self.built = 0

    def start(self, scenario: ScenarioConfig, seed: int) -> tuple[Simulation, RobotState]:
        """A simulation of ``scenario`` reset with ``seed``, and its state at locomotion time 0."""
        for known, simulation in self._simulations:
            if known == scenario:
                return simulation, simulation.reset(seed)
        simulation = build_simulation(scenario, seed, self.backend)
        self._simulations.append((scenario, simulation))
        self.built += 1
        return simulation, simulation.reset()

    def batch(self, scenario: ScenarioConfig, size: int) -> BatchedSimulation:
        """A batch of at least ``size`` robots of ``scenario`` (built once, rebuilt only to grow); start it with seeds."""
        for index, (known, batch) in enumerate(self._batches):
            if known == scenario:
                if batch.size >= size:
                    return batch
                del self._batches[index]
                break
        batch = BatchedSimulation([build_simulation(scenario, 0, self.backend) for _ in range(size)])
        self._batches.append((scenario, batch))
        self.built += size
        return batch


_WORKER_CACHES: dict[str, SimulationCache] = {}  # per process: a worker's simulations, kept across its tasks


def worker_cache(backend: str = "compiled") -> SimulationCache:
    """This process's simulation cache for ``backend``: a worker reuses it from task to task.

    Reuse changes no result: every episode re-seeds the simulation it runs on (tests/test_batch.py).
    """
    if backend not in _WORKER_CACHES:
        _WORKER_CACHES[backend] = SimulationCache(backend)
    return _WORKER_CACHES[backend]
