"""`rswa report EXPERIMENT_DIR`: an experiment's results as Markdown tables, a JSON file with the same
numbers and every seed's value, and learning curves (PNG and SVG).

Numbers come from each run directory's evaluations.jsonl only: every E env steps, the deterministic
policy's return averaged over the configured evaluation episodes. The report keeps its finished
runs as it read them (runs.json, kilobytes a run): with --recorded, a later report over another
experiment directory (a grid continued elsewhere, its earlier run directories gone) reports them
again, and `rswa experiment --recorded` does not run them again. The statistics are rliable's
(Agarwal et al., 2021): the interquartile mean (IQM) with stratified bootstrap intervals, and the
probability of improvement of the reference method over each other one.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from rswa_core.run.run_dir import CONFIG, EXPERIMENT_SPEC, REPORT, REPORT_JSON, REPORT_MD, REPORT_RUNS
from .records import config_key, load_runs, read_records, with_planned, with_records, write_records
from .statistics import RESAMPLES, parity, published_tables, spec_thresholds, summarize
from .markdown import markdown


def write_report(exp_dir: Path, out_dir: Path | None = None, figure: bool = True,
                 resamples: int = RESAMPLES, recorded: Path | None = None,
                 planned: dict[Path, dict] | None = None) -> dict:
    """Writes REPORT_MD, REPORT_JSON, REPORT_RUNS and the figures into out_dir (default
    EXPERIMENT_DIR/REPORT). recorded: a report directory of the same experiment whose runs join those
    under exp_dir (where both hold a run, exp_dir's finished one counts), or of an experiment with the
    same config and set, of whose runs those the spec plans join. planned: every run the
    experiment's spec plans (its run directory -> its config); one that neither exp_dir nor the
    records hold counts as not finished, so that a verdict waits for it."""
    exp_dir = Path(exp_dir)
    out_dir = Path(out_dir) if out_dir else exp_dir / REPORT
    spec = {}
    if (exp_dir / EXPERIMENT_SPEC).exists():
        spec = yaml.safe_load((exp_dir / EXPERIMENT_SPEC).read_text()) or {}
    runs = load_runs(exp_dir)
    if recorded is not None:
        try:
            records = read_records(recorded, spec or None)
        except ValueError as e:
            raise ValueError(f"--recorded {e}") from None
        if planned:
            wanted = {config_key(cfg) for cfg in planned.values()}
            records = [r for r in records if config_key(r.config) in wanted]
        runs = with_records(runs, records)
    if not runs:
        raise ValueError(f"{exp_dir}: no run directories ({CONFIG}) under it")
    runs = with_planned(runs, planned or {})
    results = summarize(runs, str(spec.get("reference", "rswa")), spec_thresholds(spec, {r.env for r in runs}),
                        resamples)
    results["parity"] = parity(results["cells"], published_tables(spec))
    if not results["cells"]:
        raise ValueError(f"{exp_dir}: no finished run with evaluations yet")
    out_dir.mkdir(parents=True, exist_ok=True)
    text = markdown(results, f"Experiment {spec.get('name', exp_dir.name)}")
    reported = [r for r in runs if r.reported]
    write_records(out_dir / REPORT_RUNS, reported, spec, exp_dir)
    written = [str(out_dir / REPORT_RUNS)]
    if figure:
        from . import plot

        fig, _ = plot.curves_figure([plot.Curve(r.env, r.label, r.seed, r.steps, r.returns, str(r.path),
                                                bool(r.stop_at_return_met)) for r in reported])
        written += plot.save(fig, str(out_dir / "curves.png"))
        text += "\n![learning curves](curves.png)\n"
        if all(v is not None for r in reported for v in r.value_estimates):
            written += plot.save(plot.value_figure(reported), str(out_dir / "values.png"))
            text += "\n![value estimates against discounted returns](values.png)\n"
        tables = published_tables(spec)
        if tables:  # the first table's means
            profile = plot.performance_profile_figure(results["cells"],
                                                      {env: ms[0] for env, ms in tables[0]["scores"].items()})
            if profile is not None:
                written += plot.save(profile, str(out_dir / "profile.png"))
                text += ("\n![performance profile: final returns over the published means; a method without the same "
                         "finished seeds on every env is left out](profile.png)\n")
        timed = [c for c in results["cells"] if "time_to_threshold" in c]
        if timed:
            written += plot.save(plot.time_to_threshold_figure(timed), str(out_dir / "time_to_threshold.png"))
            text += "\n![env steps to the threshold](time_to_threshold.png)\n"
    (out_dir / REPORT_MD).write_text(text)
    (out_dir / REPORT_JSON).write_text(json.dumps(results, indent=2))
    results["written"] = [str(out_dir / REPORT_MD), str(out_dir / REPORT_JSON), *written]
    results["recorded"] = sum(r.recorded_in is not None for r in reported)
    return results
