"""The registry of the paper's figures and tables: what each is, which function makes it, where it goes.

Each entry's ``results/<name>.json`` holds a ``claims`` list (``tools.paper.claims``); ``make experiments``
calls every entry that has a function (``run(seeds, ...) -> dict``) and ``tools.paper.report`` renders every
entry, saying which is missing. Functions are named as ``module:function`` and imported only when run,
so a figure another module has not yet grown does not stop the others.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Figure:
    """One figure or table of the paper."""

    name: str  # results/<name>.json
    label: str  # as the paper names it
    title: str
    function: str | None  # "module:function" taking seeds; None: made by another command
    command: str  # the command that makes it


FIGURES = (
    Figure("figure2", "Figure 2", "steady-state MLP ignores the transients after command steps",
           "tools.paper.figure2:run", "python -m tools.paper.experiments figure2"),
    Figure("figure3", "Figure 3", "DMDc training data and one-step fitting error", "tools.paper.figure3:run",
           "python -m tools.paper.experiments figure3"),
    Figure("gravity", "Figure 4", "time-varying gravity, finetuning switched on at 10 s and 20 s",
           "tools.paper.figure4:run", "python -m tools.paper.experiments gravity"),
    Figure("impulse", "Figure 6", "impulse rejection at three operating points", "tools.paper.figure6:run",
           "python -m tools.paper.experiments impulse"),
    Figure("water", "Figure 7", "box of water, sudden lateral commands", "tools.paper.figure7:run",
           "python -m tools.paper.experiments water"),
    Figure("water_validation", "Figure 7 validation", "the command-change slew rate on unseen boxes and seeds",
           "tools.paper.figure7_validation:run", "python -m tools.paper.experiments water_validation"),
    Figure("finetune", "Finetuning check", "undisturbed and loaded trot: finetuning does no harm",
           "tools.paper.finetune_check:run", "python -m tools.paper.experiments finetune"),
    Figure("tables", "Tables 1 and 2", "steady-state MLP test error by dataset size and history length", None,
           "make tables"),
    Figure("suite", "Disturbance suite", "unexpected disturbances, tuning and validation cases kept apart", None,
           "make suite"),
)
BY_NAME = {figure.name: figure for figure in FIGURES}


class FigureUnavailable(Exception):
    """A figure's function does not exist yet or cannot be called with seeds."""


def resolve(figure: Figure) -> Callable[..., dict]:
    """The figure's function; FigureUnavailable saying why it cannot run over seeds."""
    if figure.function is None:
        raise FigureUnavailable(f"{figure.label} is made by `{figure.command}`, not by the experiment runner")
    module_name, function_name = figure.function.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        raise FigureUnavailable(f"{figure.label}: module {module_name} not found ({error})") from error
    function = getattr(module, function_name, None)
    if function is None:
        raise FigureUnavailable(f"{figure.label}: {module_name} has no function {function_name}")
    if "seeds" not in inspect.signature(function).parameters:
        raise FigureUnavailable(f"{figure.label}: {figure.function} takes no `seeds` argument yet "
                                "(the single-seed form); it needs run(seeds, ...) -> dict with a claims list")
    return function


def call(function: Callable[..., dict], **options) -> dict:
    """Call a figure function with the options its signature accepts (``seeds``, ``workers``, ...)."""
    accepted = inspect.signature(function).parameters
    return function(**{key: value for key, value in options.items() if key in accepted})
