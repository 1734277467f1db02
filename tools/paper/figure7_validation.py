"""Figure 7's command-change slew rate judged on boxes and seeds it was not chosen on.

    python -m tools.paper.figure7_validation [--seeds 0 1 2]    # writes results/water_validation.json

The rate (``MpcConfig.command_change_offset_rate``, 0.5 m/s^2 while the command changes) was picked on
seed 0 of the box of ``config/scenarios/water_box.yaml``. This reruns Figure 7 (``tools.paper.figure7.run``,
the same runs and scores) on that case as tuned, and on unseen seeds (the given seeds plus
``SEED_OFFSET``, so never seed 0 nor the figure's seeds 0-2) for that box and two others of other
sloshing frequencies and masses. Per box and condition it reports, side by side, the two ratios the
rate was chosen on (sway amplitude and the paper's 0.5 s averaged error, with / without adaptation);
the claims are that both stay below 1 on every validation box, as they are on the tuned case.
"""

from __future__ import annotations

import argparse
import sys
import time

from tools.paper import figure7
from tools.paper.claims import claim, claim_lines
from tools.pipeline import parallel, provenance
from tools.pipeline.experiment_runs import RESULTS

TUNED_BOX, TUNED_SEEDS = "tuned", (0,)
BOXES = {TUNED_BOX: figure7.SCENARIO,  # 2.41 Hz, 2.65 kg of water: where the rate was chosen
         "small": "config/scenarios/water_box_small.yaml",  # 2.73 Hz, 1.08 kg
         "large": "config/scenarios/water_box_large.yaml"}  # 1.91 Hz, 3.78 kg
SEED_OFFSET = 3  # validation seeds: the given seeds + 3 (seed 0 tuned it, seeds 0-2 make the figure)
RATIOS = {"amplitude": "sway_amplitude_ratio", "paper_measure": "averaged_error_ratio"}
THRESHOLD = "the paper's words (smaller with adaptation): a ratio with / without below 1"
PAPER = "with adaptation the oscillations are smaller (Fig. 7 d-f)"


def ratios(result: dict) -> dict:
    """Per condition: with / without of the mean sway amplitude and of the paper's averaged error."""
    table = {}
    for name, row in result["conditions"].items():
        without, with_ = row["without"], row["with"]
        if with_["amplitude_mps"] is None or without["amplitude_mps"] is None:
            table[name] = None
            continue
        table[name] = {
            "sway_amplitude_ratio": with_["amplitude_mps"]["mean"] / without["amplitude_mps"]["mean"],
            "averaged_error_ratio": with_["mean_error_after_pulse"]["mean"] / without["mean_error_after_pulse"]["mean"],
            "falls": {"without": without["falls"], "with": with_["falls"]}}
    return table


def box_claims(box: str, frequency_hz: float, table: dict, tuned: dict) -> list[dict]:
    """Both ratios below 1 for every condition of one validation box; the tuned case's figures in the detail."""
    records = []
    for condition, row in table.items():
        for label, key in RATIOS.items():
            name = f"figure 7 validation ({box} box, {frequency_hz:.2f} Hz, {condition}): {label} lower with adaptation"
            if row is None:
                records.append(claim(name, PAPER, "every run fell", False, threshold=THRESHOLD))
                continue
            reference = tuned.get(condition)
            detail = (f"ratio with / without, mean over the unseen seeds; tuned case (seed 0, {TUNED_BOX} box): "
                      + (f"{reference[key]:.3f}" if reference else "not run"))
            records.append(claim(name, PAPER, row[key], row[key] < 1.0, detail, THRESHOLD))
    return records


def run(seeds=(0, 1, 2), workers: int | None = None, ray_address: str | None = None, boxes: dict | None = None,
        policy: str = "mpc") -> dict:
    """The tuned case and every box on the unseen seeds; ratios side by side and the validation claims."""
    boxes = BOXES if boxes is None else boxes
    unseen = [seed + SEED_OFFSET for seed in seeds]
    block = provenance.record(seeds=unseen, configs=list(boxes.values()))
    start = time.perf_counter()
    tuned = ratios(figure7.run(list(TUNED_SEEDS), policy, BOXES[TUNED_BOX], workers=workers, ray_address=ray_address,
                               plot_path=None))
    validation, claims = {}, []
    for box, scenario in boxes.items():
        frequency = figure7.sloshing_frequency_hz(scenario)
        result = figure7.run(unseen, policy, scenario, workers=workers, ray_address=ray_address, plot_path=None)
        validation[box] = {"scenario": scenario, "setup": result["setup"], "ratios": ratios(result)}
        claims += box_claims(box, frequency, validation[box]["ratios"], tuned)
    return {"figure": "Figure 7 validation: the command-change slew rate on unseen boxes and seeds",
            "tuned": {"box": TUNED_BOX, "seeds": list(TUNED_SEEDS), "ratios": tuned},
            "seeds": unseen, "validation": validation, "claims": claims,
            "wall_s": round(time.perf_counter() - start, 1), "provenance": block}


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point: run the validation and write results/water_validation.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help=f"validation seeds are these + "
                                                                                 f"{SEED_OFFSET}")
    parser.add_argument("--boxes", nargs="+", choices=sorted(BOXES), default=sorted(BOXES))
    parallel.add_arguments(parser, chunk_size=False)
    args = parser.parse_args(argv)
    result = run(args.seeds, args.workers, args.ray, {box: BOXES[box] for box in args.boxes})
    provenance.write_json(result, RESULTS / "water_validation.json")
    print("\n".join(claim_lines(result["claims"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
