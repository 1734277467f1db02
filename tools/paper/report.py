"""The results report, rebuilt from the JSON alone: `results/REPORT.md` and README's results summary.

    python -m tools.paper.report [--results results] [--readme README.md]    # make report

For every figure and table of ``tools.paper.figures`` it links the panels and lists the claims of
``results/<name>.json``; a figure without its JSON, or whose JSON has no ``claims`` list, is named
as missing. Any other ``results/*.json`` with a ``claims`` list is included too. README.md gets a
short summary between the ``<!-- results-report -->`` markers: which figures' claims hold, the
headline (Figure 6's post-kick error cut per operating point) and a link to the full report. Both
come from the same JSON, so every figure quoted has one source.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from tools.paper import report_provenance
from tools.paper.claims import NEEDS_RERUN, check_claims
from tools.paper.figures import FIGURES, Figure
from tools.pipeline import provenance

START, END = "<!-- results-report -->", "<!-- /results-report -->"
REPORT_NAME = "REPORT.md"
RUN_LOG_NAME = "experiments_run.json"  # outcome of the last `make experiments`, per figure
MODELS_MANIFEST = pathlib.Path(__file__).resolve().parents[2] / "adapter" / "models" / "manifest.json"


def load_results(results_dir: pathlib.Path) -> dict[str, dict]:
    """Every results/*.json that is a JSON object, by file stem (the run log excluded)."""
    loaded = {}
    for path in sorted(results_dir.glob("*.json")):
        if path.name == RUN_LOG_NAME:
            continue
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise SystemExit(f"{path}: not valid JSON ({error}); rerun the command that writes it") from error
        if isinstance(data, dict):
            loaded[path.stem] = data
    return loaded


def panels(name: str, data: dict, results_dir: pathlib.Path) -> list[str]:
    """PNG files of one result: its ``panels`` list, else every results/<name>*.png."""
    listed = data.get("panels")
    if isinstance(listed, list):
        return [str(item) for item in listed]
    return sorted(path.name for path in results_dir.glob(f"{name}*.png"))


def _value(ours) -> str:
    """A measured value as text."""
    return f"{ours:.4g}" if isinstance(ours, float) else str(ours)


def _cell(text: str) -> str:
    """Text made safe for one markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _holds(record: dict) -> str:
    """The holds cell: yes, no, or needs rerun."""
    if record.get("status") == NEEDS_RERUN:
        return "**needs rerun**"
    return "yes" if record["holds"] else "**no**"


def _how(record: dict) -> str:
    """How ours was computed, where its threshold comes from, and the earlier definition's result."""
    parts = [record.get("detail", "")]
    if record.get("threshold"):
        parts.append(f"threshold: {record['threshold']}")
    old = record.get("previous_definition")
    if old:
        parts.append(f"earlier definition ({old['name']}): {_value(old['ours'])}, "
                     f"{'held' if old['holds'] else 'did not hold'}; changed because {old['reason_changed']}")
    return "; ".join(part for part in parts if part)


def claims_table(rows: list[tuple[str, dict]]) -> list[str]:
    """Markdown table of (figure label, claim) rows."""
    lines = ["| figure | claim | paper | ours | holds | how ours was computed |", "|---|---|---|---|---|---|"]
    for label, record in rows:
        lines.append(f"| {label} | {_cell(record['name'])} | {_cell(record['paper'])} | {_value(record['ours'])} | "
                     f"{_holds(record)} | {_cell(_how(record))} |")
    return lines


def _entry_status(figure: Figure, data: dict | None, shipped: dict[str, str] | None = None) -> str:
    """What is there for one registered figure, and whether the shipped models made it."""
    if data is None:
        return f"**missing**: no results/{figure.name}.json (`{figure.command}`)"
    if not isinstance(data.get("claims"), list):
        return (f"**missing claims**: results/{figure.name}.json is in the old form without a `claims` list "
                f"(`{figure.command}` rewrites it)")
    held = sum(record["holds"] for record in data["claims"])
    pending = sum(record.get("status") == NEEDS_RERUN for record in data["claims"])
    seeds = data.get("seeds", data.get("metadata", {}).get("seeds", "not recorded"))
    state, _ = report_provenance.state(figure.name, data, provenance.shipped_models() if shipped is None else shipped)
    return (f"{held} of {len(data['claims'])} claims hold" + (f" ({pending} need a rerun)" if pending else "")
            + f"; seeds {seeds}; {report_provenance.status_text(state)}")


def models_line(manifest_path: pathlib.Path = MODELS_MANIFEST) -> str:
    """Which shipped models the figures ran, from their manifest: the MLP's data and command distribution."""
    try:
        manifest = json.loads(manifest_path.read_text())
        mlp = manifest["mlp"]
    except (OSError, json.JSONDecodeError, KeyError) as error:
        return f"The shipped models' manifest ({manifest_path.name}) could not be read ({error}); rerun `make models`."
    distribution = manifest.get("distribution", mlp.get("distribution", "not recorded"))
    episodes = manifest.get("episodes", mlp.get("episodes", "?"))
    if manifest.get("written_by_run"):
        how = f"as recorded by the `make models` run at commit {str(manifest['provenance'].get('commit'))[:10]}"
    else:
        how = ("as the manifest says, though it was not written by the run (the distribution was typed in after "
               "the build; `make models` rewrites it)")
    return (f"Figures 2-7 and the finetuning check run the shipped models (`adapter/models/manifest.json`): the "
            f"steady-state MLP was trained on {episodes} episodes drawn from the **{distribution}** "
            f"command distribution, {how}, and the DMDc model fitted on its errors. Tables 1 and 2 train their own "
            "MLPs on the paper's distribution (`make tables`).")


def render(results: dict[str, dict], results_dir: pathlib.Path, link_prefix: str = "",
           run_log: dict | None = None, manifest_path: pathlib.Path = MODELS_MANIFEST,
           shipped: dict[str, str] | None = None) -> str:
    """The report's markdown (``shipped``: model hashes to judge staleness by; default the shipped files)."""
    shipped = provenance.shipped_models() if shipped is None else shipped
    rows, sections, status_lines = [], [], []
    registered = {figure.name for figure in FIGURES}
    extra = [Figure(name, name, "other result with claims", None, "see its tool")
             for name, data in results.items() if name not in registered and isinstance(data.get("claims"), list)]
    for figure in (*FIGURES, *extra):
        data = results.get(figure.name)
        claims = check_claims(data["claims"], f"results/{figure.name}.json") if data and "claims" in data else []
        status_lines.append(f"| {figure.label} | {figure.title} | {_entry_status(figure, data, shipped)} |")
        if data is None:
            continue
        rows += [(figure.label, record) for record in claims]
        images = panels(figure.name, data, results_dir)
        section = [f"### {figure.label}: {figure.title}", "", f"`{figure.command}` writes "
                   f"`results/{figure.name}.json`" + ("; panels:" if images else "; no panel."), ""]
        section += [f"![{figure.label}]({link_prefix}{image})" for image in images]
        sections.append("\n".join(section))
    lines = ["## Results", "", "Generated by `python -m tools.paper.report` (`make report`) from `results/*.json`; "
             "every claim below is computed from the data by the figure's code (`tools.paper.claims`).", "",
             models_line(manifest_path), "",
             "| figure | what | status |", "|---|---|---|", *status_lines, ""]
    if run_log:
        lines += ["Last `make experiments`: " + "; ".join(f"{name}: {text}" for name, text in run_log.items()), ""]
    lines += ["### Claims", "", *claims_table(rows), "", *report_provenance.section(results, shipped), "",
              "\n\n".join(sections)]
    return "\n".join(lines).rstrip() + "\n"


def _percent_cut(table: dict, point: str, form: str) -> str:
    """1 - with/without of one operating point's mean post-kick error, as text."""
    try:
        without = table[point]["without"]["post_kick_error"]["mean"]
        adapted = table[point][form]["post_kick_error"]["mean"]
    except (KeyError, TypeError):
        return "n/a"
    return f"{100.0 * (1.0 - adapted / without):.1f} %"


def headline(results: dict[str, dict]) -> list[str]:
    """Figure 6's post-kick error without and with adaptation per operating point, and the cut."""
    data = results.get("impulse")
    if not data or not isinstance(data.get("in_process"), dict):
        return ["Headline: Figure 6 has no results yet (`python -m tools.paper.experiments impulse`)."]
    points, local, wire = data.get("operating_points", {}), data["in_process"], data.get("wire") or {}
    lines = [f"Headline, Figure 6 (`results/impulse.json`, seeds {data.get('seeds', 'not recorded')}): mean "
             "|true − commanded| velocity along the kick over the 2 s after each of 4 kicks, m/s, without "
             "adaptation (`passthrough`) and with it (`mpc`, free form).", "",
             "| operating point (command ω_z, v_x, v_y) | without, in process | with, in process | cut, in process | cut, over LCM |",
             "|---|---|---|---|---|"]
    for point, table in local.items():
        command = points.get(point, {}).get("command", "?")
        mean = {case: table.get(case, {}).get("post_kick_error", {}).get("mean") for case in ("without", "free")}
        cells = [f"{value:.4f}" if isinstance(value, float) else "n/a" for value in mean.values()]
        lines.append(f"| {point.replace('_', ' ')} {command} | {cells[0]} | {cells[1]} | "
                     f"{_percent_cut(local, point, 'free')} | {_percent_cut(wire, point, 'free')} |")
    return lines


def render_summary(results: dict[str, dict], report_link: str, run_log: dict | None = None,
                   manifest_path: pathlib.Path = MODELS_MANIFEST, shipped: dict[str, str] | None = None) -> str:
    """README's short results section: the status of each figure, the headline and a link to the report."""
    shipped = provenance.shipped_models() if shipped is None else shipped
    status = [f"| {figure.label} | {figure.title} | {_entry_status(figure, results.get(figure.name), shipped)} |"
              for figure in FIGURES]
    lines = ["## Results", "", "Generated by `make report` (`python -m tools.paper.report`) from `results/*.json`; "
             f"every claim, how it was computed, and the panels are in [{report_link}]({report_link}).", "",
             models_line(manifest_path), "", "| figure | what | status |", "|---|---|---|", *status, ""]
    if run_log:
        lines += ["Last `make experiments`: " + "; ".join(f"{name}: {text}" for name, text in run_log.items()), ""]
    return "\n".join([*lines, *headline(results)]) + "\n"


def write_readme(readme: pathlib.Path, body: str) -> None:
    """Put ``body`` between the README markers."""
    text = readme.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{readme}: no {START} ... {END} markers to write the results section between")
    head, rest = text.split(START, 1)
    readme.write_text(f"{head}{START}\n{body}{END}{rest.split(END, 1)[1]}")


def run(results_dir: str = "results", readme: str | None = "README.md", run_log: dict | None = None,
        strict: bool = False) -> str:
    """Write results/REPORT.md (and README's section); return the report text.

    With ``strict``, SystemExit after writing when a result is stale or has no provenance (archived ones pass)."""
    directory = pathlib.Path(results_dir)
    log_path = directory / RUN_LOG_NAME
    if run_log is not None:
        log_path.write_text(json.dumps(run_log, indent=2) + "\n")
    elif log_path.exists():
        run_log = json.loads(log_path.read_text())
    results = load_results(directory)
    report = render(results, directory, "", run_log)
    (directory / REPORT_NAME).write_text(f"# cheetah-adapt: the paper's results\n\n{report}")
    if readme is not None:
        link = f"{results_dir.rstrip('/')}/{REPORT_NAME}"
        write_readme(pathlib.Path(readme), render_summary(results, link, run_log))
    if strict:
        late = report_provenance.not_current(report_provenance.states(results, provenance.shipped_models()))
        if late:
            raise SystemExit(f"--strict: {len(late)} results are stale or have no provenance ({', '.join(late)}); "
                             "rerun them on the shipped models (make experiments, make tables, ...)")
    return report


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default="results")
    parser.add_argument("--readme", default="README.md", help="README to update ('' for none)")
    parser.add_argument("--strict", action="store_true",
                        help="exit non-zero unless every result was made by the shipped models (provenance current)")
    args = parser.parse_args(argv)
    print(run(args.results, args.readme or None, strict=args.strict))
    return 0


if __name__ == "__main__":
    sys.exit(main())
