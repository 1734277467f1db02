"""Scripted kick tapes over the wire: the decaying random kicks of eq. 1, sent as an adapter's tapes.

    python -m tools.pipeline.kick_tapes [adapter_process options: --lcm-url, --config, --sync-operator, ...]
        [--policy-config KICKS.yaml]
    python -m tools.pipeline.kick_tapes --write-timeline base_commands.yaml [--interval 30]

The first form is ``adapter.adapter_process`` serving the ``KickTapePolicy`` below: at every adapter
tick it answers the robot's state with a ``TapeSource.SCRIPTED`` tape holding the next steps of a
kick schedule (``tools.pipeline.fit_dmdc.KickSchedule``: du = lambda^k a, one kick every
``kick_period_s``, amplitudes scaled by ``amplitude_scale``), so the robot's own command mux plays
the kicks on top of the operator's command, as on hardware. It also runs the shipped MLP, so its
adapter_status carries v_ss and e = v_ss - v for monitoring. The schedule starts at the first state
after a (re)start, the first kick ``settle_s`` later.

Bounded by the safety limits: the schedule is sampled on the 20 ms grid and each sample is clipped
to within ``safety_margin`` of the robot's ``max_delta_u`` and to within ``safety_margin`` of
``max_delta_u_step`` of the sample before (``config/safety.yaml``), so the played du never trips
the robot's safety checker; a kick taller than one step rises over two or three steps. The second
form writes an operator timeline of the eight DMDc base commands (``fit_dmdc.BASE_COMMANDS``), each
held ``--interval`` seconds, for ``tools.operate.operator_timeline``. A log of such a run becomes
a DMDc dataset with ``tools.pipeline.log_to_dmdc``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from adapter.framework_policy import FrameworkConfig, FrameworkPolicy
from adapter.policy import COMMAND_SIZE, AdapterMode, Observation, PolicyOutput, TapeSource
from common.timing import ADAPTER_PERIOD_S
from common.typed_config import from_mapping, load_yaml
from robot_sim.safety import SafetyConfig
from robot_sim.scenario import load_scenario
from tools.pipeline.fit_dmdc import BASE_COMMANDS, INTERVAL_S, KICK_PERIOD_S, SETTLE_S, KickSchedule

POLICY = "tools.pipeline.kick_tapes:build_kick_policy"  # for adapter_process --policy
GRID_TOLERANCE = 1e-6  # fraction of a period: a state this close after a grid time belongs to it


@dataclass(frozen=True)
class KickTapeConfig:
    """Options of the scripted kick tapes (``--policy-config`` YAML keys)."""

    seed: int = 0  # the kick schedule's seed
    amplitude_scale: float = 1.0  # times fit_dmdc.KICK_AMPLITUDE (0.5 rad/s, 0.4, 0.3 m/s); lower on first runs
    settle_s: float = SETTLE_S  # from the first state to the first kick, s
    kick_period_s: float = KICK_PERIOD_S  # one kick every this long, s
    duration_s: float = 3600.0  # no kicks after this long, s
    horizon_steps: int = 10  # tape length in adapter periods
    safety_margin: float = 0.9  # fraction of the robot's du and du-rate limits the kicks may use
    safety_config: str | None = None  # a safety YAML (default: the robot's config/safety.yaml)
    mlp_model: str | None = FrameworkConfig.mlp_model  # for v_ss and e in adapter_status (None: none)

    def __post_init__(self) -> None:
        if not 0.0 < self.safety_margin <= 1.0:
            raise ValueError(f"safety_margin must be in (0, 1], got {self.safety_margin}")
        if not 0.0 <= self.amplitude_scale <= 1.0:
            raise ValueError(f"amplitude_scale must be in [0, 1], got {self.amplitude_scale}")
        if self.horizon_steps < 1 or self.kick_period_s <= 0.0:
            raise ValueError("horizon_steps must be at least 1 and kick_period_s positive")


class BoundedKicks:
    """The kick schedule on the adapter's 20 ms grid, each sample clipped to the safety limits and rate."""

    def __init__(self, config: KickTapeConfig, safety: SafetyConfig, period_s: float = ADAPTER_PERIOD_S):
        rng = np.random.default_rng(np.random.SeedSequence([config.seed]))
        self.schedule = KickSchedule(rng, config.settle_s, config.kick_period_s, config.duration_s)
        self.schedule.amplitudes = self.schedule.amplitudes * config.amplitude_scale
        self.limit = config.safety_margin * np.asarray(safety.max_delta_u, dtype=float)
        self.step = config.safety_margin * np.asarray(safety.max_delta_u_step, dtype=float)
        self.period_s = period_s
        self.samples: list[np.ndarray] = []

    def at(self, index: int) -> np.ndarray:
        """The bounded du of grid step ``index`` (index 0 at the schedule's start)."""
        while len(self.samples) <= index:
            previous = self.samples[-1] if self.samples else np.zeros(COMMAND_SIZE)
            raw = self.schedule(len(self.samples) * self.period_s)
            self.samples.append(np.clip(np.clip(raw, previous - self.step, previous + self.step),
                                        -self.limit, self.limit))
        return self.samples[index]


class KickTapePolicy:
    """Answers each state with the next ``horizon_steps`` bounded kicks (zeros while the robot is not OK)."""

    def __init__(self, config: KickTapeConfig, safety: SafetyConfig):
        self.config, self.safety = config, safety
        self.estimator = None if config.mlp_model is None else FrameworkPolicy(
            FrameworkConfig(mlp_model=config.mlp_model, use_mpc=False))
        self.period_s = ADAPTER_PERIOD_S
        self.reset()

    def reset(self) -> None:
        """A new schedule from the next state on."""
        self.kicks = BoundedKicks(self.config, self.safety, self.period_s)
        self.start_s: float | None = None
        if self.estimator is not None:
            self.estimator.reset()

    def act(self, observation: Observation) -> PolicyOutput:
        """The kicks from this state's grid step on, with the MLP's estimate as the status."""
        if self.start_s is None:
            self.start_s = observation.time_s
        status = self.estimator.act(observation).status if self.estimator is not None else None
        if not observation.robot_ok:
            tape, source = np.zeros((self.config.horizon_steps, COMMAND_SIZE)), TapeSource.ZERO
        else:
            first = math.floor((observation.time_s - self.start_s) / self.period_s + GRID_TOLERANCE)
            tape = np.array([self.kicks.at(first + step) for step in range(self.config.horizon_steps)])
            source = TapeSource.SCRIPTED
        if status is None:
            return PolicyOutput(tape, source=source)
        mode = AdapterMode.ADAPTING if source is TapeSource.SCRIPTED else status.mode
        return PolicyOutput(tape, dataclasses.replace(status, mode=mode), source)


def build_kick_policy(raw: Mapping[str, Any]) -> KickTapePolicy:
    """The kick tape policy from its config mapping (``adapter_process --policy`` factory)."""
    config = from_mapping(KickTapeConfig, dict(raw), source="policy 'kick_tapes' config")
    safety = load_scenario().safety if config.safety_config is None else load_yaml(SafetyConfig, config.safety_config)
    return KickTapePolicy(config, safety)


def base_command_timeline(interval_s: float = INTERVAL_S) -> list[dict[str, Any]]:
    """An operator timeline holding each DMDc base command for ``interval_s`` (zero at the end)."""
    entries = [{"t": index * interval_s, "command": list(command)} for index, command in enumerate(BASE_COMMANDS)]
    return entries + [{"t": len(BASE_COMMANDS) * interval_s, "command": [0.0, 0.0, 0.0]}]


def main(argv: list[str] | None = None) -> int:
    """Write the base-command timeline, or serve the kick tapes through adapter_process."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], add_help=False)
    parser.add_argument("--write-timeline", type=pathlib.Path, default=None)
    parser.add_argument("--interval", type=float, default=INTERVAL_S, help="seconds per base command")
    args, rest = parser.parse_known_args(argv)
    if "-h" in rest or "--help" in rest:
        print(__doc__)  # then adapter_process's own options
    if args.write_timeline is not None:
        args.write_timeline.write_text(yaml.safe_dump(base_command_timeline(args.interval), sort_keys=False))
        print(f"kick_tapes: wrote {args.write_timeline}: {len(BASE_COMMANDS)} base commands of {args.interval:g} s")
        return 0
    if "--policy" in rest:
        parser.error("--policy is this tool's own (the kick tapes); give the other adapter_process options")
    from adapter import adapter_process

    return adapter_process.main(["--policy", POLICY, *rest])


if __name__ == "__main__":
    sys.exit(main())
