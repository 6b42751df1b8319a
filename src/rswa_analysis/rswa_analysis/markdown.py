"""The report's Markdown: its tables and the prose that says what each column means."""

from __future__ import annotations

import math

import numpy as np

from rswa_core import seeds
from rswa_core.run.run_dir import STOP_AT_RETURN_MET
from .records import LAST_TRAINING_EPISODES
from .statistics import LEVEL, clip_rates_differ, mean_std


def _fmt(x: float | None, digits: int = 1) -> str:
    return f"{x:.{digits}f}" if x is not None and math.isfinite(x) else "-"


def _steps(x) -> str:
    return "never" if x is None else f"{x / 1000:g}k" if x >= 1000 else str(int(x))


def _seconds(x) -> str:
    return "never" if x is None else f"{x:.0f}"


def _probability(m: dict, complete: bool = True) -> str:
    """P [interval], starred where the interval excludes 0.5 and every planned seed of both finished."""
    star = " *" if m["excludes_half"] and complete else ""
    return f"{m['p_improvement']:.2f} [{m['ci95'][0]:.2f}, {m['ci95'][1]:.2f}]{star}"


def _table(intro: str, header: list[str], aligns: str, rows: list[list[str]]) -> list[str]:
    """A paragraph and a markdown table under it; aligns has one l or r per column."""
    rule = "|" + "|".join("---:" if a == "r" else "---" for a in aligns) + "|"
    return ["", intro, "", "| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(r) + " |" for r in rows]


def _time_to_threshold_row(c: dict) -> list[str]:
    t = c["time_to_threshold"]
    median = _steps(t["median_env_steps"]) if t["median_env_steps"] is not None else "-"
    cpus = ", ".join("never" if s is None else "-" if c is None else _seconds(c)  # -: reached, CPU s not recorded
                     for s, c in zip(t["env_steps"], t["cpu_s"]))
    return [c["label"], f"{t['reached']}/{t['seeds']}", median, ", ".join(map(_steps, t["env_steps"])),
            _fmt(t["median_cpu_s"], 0), cpus]


def _value_meanings(cells: list[dict]) -> str:
    """What each algorithm's value estimate is (its learner says), for the algorithms in these cells."""
    from rswa_core.agents.factory import LEARNERS

    algos = sorted({c["algo"] for c in cells})
    if len(algos) == 1:
        return LEARNERS[algos[0]].value_meaning
    return "; ".join(f"{a.upper()}: {LEARNERS[a].value_meaning}" for a in algos)


def _value_row(c: dict) -> list[str]:
    v = c["final_value"]
    mean, std = mean_std([e - d for e, d in zip(v["estimate"], v["discounted_return"])])
    return [c["label"], _fmt(float(np.mean(v["estimate"]))), _fmt(float(np.mean(v["discounted_return"]))),
            f"{_fmt(mean)} ± {_fmt(std)}"]


def _critics_row(c: dict) -> list[str]:
    d = c["critics"]
    return [c["label"], str(d["k"]), f"{d['td_error_spread']:.4f}", f"{d['same_worst_critic']:.2f}",
            f"{d['weight_of_worst_critic']:.3f}"]


def _updates_row(c: dict) -> list[str]:
    d = c["updates"]
    return [c["label"], str(d["seeds"]), f"{d['grad_clip_rate']:.3f}", f"{d['value_diversity']:.4f}"]

# The tables a cell gets when its runs have the data: (its key, the paragraph, header, alignment, row)

_PER_METHOD_TABLES = (
    ("time_to_threshold",
     lambda cells: f"Time to a return of {cells[0]['time_to_threshold']['threshold']:g} (the first evaluation at or "
                   "above it). A seed that never reached it counts as later than every seed that did; the median is "
                   "`-` when half or more never did. The time is the run's training CPU seconds over all its "
                   "processes, which a paused or shared machine does not inflate as it does wall seconds.",
     ["method", "reached", "env steps: median", "env steps, per seed", "CPU s: median", "CPU s, per seed"],
     "lrrlrl", _time_to_threshold_row),
    ("final_value",
     lambda cells: "Value estimates at the final evaluation: the learner's value of the evaluation episodes' first "
                   f"states ({_value_meanings(cells)}) against the discounted return those episodes then got. "
                   "Bias = estimate − return.",
     ["method", "value estimate", "discounted return", "bias: mean ± std"], "lrrr", _value_row),
    ("critics",
     lambda cells: "The critics over the second half of training, from `stats.jsonl` (a record every few seconds), "
                   "mean over seeds: how far apart the K critics' |TD errors| are (std / mean), how often the critic "
                   "with the largest error is the one that had it at the record before (1/K by chance), and the "
                   "weight that critic got (1/K with equal weights).",
     ["method", "K", "TD-error spread", "same largest-error critic", "its weight"], "lrrrr", _critics_row),
    ("updates",
     lambda cells: "PPO's updates over the second half of training, from `stats.jsonl`, mean over the seeds that "
                   "recorded them: the share of minibatch steps whose gradient-norm clip cut the step, and how far "
                   "apart the K value nets' values are on a rollout (their std over the nets / the mean |value|; 0 "
                   "for one net).",
     ["method", "seeds", "clip rate", "value diversity"], "lrrr", _updates_row),
)


def protocol_text(results: dict) -> str:
    """The protocol, with the seed counts and resamples of the data read."""
    counts = sorted({len(c["seeds"]) for c in results["cells"]})
    seed_counts = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]} to {counts[-1]}"
    text = ("Evaluation protocol: every `eval_every` env steps and at the end of the run, the deterministic "
            "policy (no exploration noise; SAC and PPO use the mean action) runs `eval_episodes` episodes on a "
            f"separate env seeded `seed + {seeds.EVALUATION} + i`; the mean return is one evaluation. *Final* is the "
            "last evaluation; *AUC* (area under the curve) is the trapezoidal mean of all evaluations over env steps. "
            f"Each method has {seed_counts} seeds here. Mean ± standard deviation (ddof 1) over seeds; IQM is the "
            f"interquartile mean (with fewer than 4 seeds, the plain mean). Intervals are {LEVEL:.0%} "
            f"percentile intervals of rliable's stratified bootstrap over seeds, {results['resamples']:,} "
            "resamples: with this few seeds they are coarse, and an IQM interval cannot be wider than the "
            "seeds' own range.")
    stopped = sum(c[STOP_AT_RETURN_MET] for c in results["cells"])
    if stopped:
        text += (f" {stopped} runs stopped at their stop_at_return: their final return is the evaluation that met "
                 "it, and their AUC holds that return from there to the budget, so that every run is averaged over "
                 "the same span.")
    return text


def markdown(results: dict, title: str) -> str:
    lines = [f"# {title}", "", protocol_text(results), ""]
    for env in sorted({c["env"] for c in results["cells"]}):
        rows = [c for c in results["cells"] if c["env"] == env]
        lines += [f"## {env}", "", "| method | seeds | final: mean ± std | final: IQM [95% CI] | AUC: mean ± std | "
                                   "AUC: IQM [95% CI] |", "|---|---|---:|---:|---:|---:|"]
        for c in rows:
            lines.append(f"| {c['label']} | {', '.join(map(str, c['seeds']))} | {_fmt(c['final_mean'])} ± "
                         f"{_fmt(c['final_std'])} | {_fmt(c['final_iqm'])} [{_fmt(c['final_iqm_ci95'][0])}, "
                         f"{_fmt(c['final_iqm_ci95'][1])}] | {_fmt(c['auc_mean'])} ± {_fmt(c['auc_std'])} | "
                         f"{_fmt(c['auc_iqm'])} [{_fmt(c['auc_iqm_ci95'][0])}, {_fmt(c['auc_iqm_ci95'][1])}] |")
        for key, intro, header, aligns, row in _PER_METHOD_TABLES:
            chosen = [c for c in rows if key in c]
            if chosen:
                lines += _table(intro(chosen), header, aligns, [row(c) for c in chosen])
        lines.append("")
    if results["comparisons"]:
        timed = any("sooner" in row for row in results["comparisons"])
        lines += ["## The reference against each other method", "",
                  "P(higher) is the probability that a random seed of the reference beats a random seed of the "
                  "other (ties count half), with its 95% interval; 0.5 is no difference, and * marks an interval "
                  "that excludes 0.5, once every seed the spec plans for both has finished."
                  + (" P(sooner) is the probability that it reaches the threshold in fewer "
                                          "env steps." if timed else ""), "",
                  "| env | reference vs method | seeds | P(final higher) | P(AUC higher) |"
                  + (" P(sooner) |" if timed else ""),
                  "|---|---|---|---:|---:|" + ("---:|" if timed else "")]
        for row in results["comparisons"]:
            complete = row.get("complete", True)
            cols = [_probability(row["final"], complete), _probability(row["auc"], complete)]
            if timed:
                cols.append(_probability(row["sooner"], complete) if "sooner" in row else "-")
            lines.append(f"| {row['env']} | {row['reference']} vs {row['baseline']} | {row['seeds'][0]} vs "
                         f"{row['seeds'][1]} | " + " | ".join(cols) + " |")
        lines.append("")
    lines += _verdict_lines(results.get("verdicts", [])) + _parity_lines(results.get("parity", []))
    lines += _machine_lines(results.get("machines", []))
    if results["unfinished"]:
        count, waiting = len(results["unfinished"]), results.get("not_started", 0)
        lines += [f"Left out, not finished: {count} run{'s' * (count != 1)}"
                  + (f", {waiting} of them not started." if waiting else "."), ""]
    return "\n".join(lines)


def _machine_lines(machines: list[dict]) -> list[str]:
    if not machines:
        return []
    parts = [f"{m['machine'] or 'not recorded (run before runs named their machine)'}: {m['runs']} "
             f"run{'s' * (m['runs'] != 1)}" for m in machines]
    return [f"Trained on (the CPU seconds above are these machines'): {'; '.join(parts)}.", ""]


def _iqm_text(cell: dict | None, metric: str) -> str:
    if not cell or cell.get(f"{metric}_iqm") is None:
        return "-"
    lo, hi = cell[f"{metric}_iqm_ci95"]
    return f"{_fmt(cell[f'{metric}_iqm'])} [{_fmt(lo)}, {_fmt(hi)}]"


def _cost_text(cell: dict | None, key: str, digits: int) -> str:
    cost = (cell or {}).get("cost")
    return _fmt(cost[key], digits) if cost else "-"


def _verdict_lines(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    table = []
    for v in rows:
        ref, base = v.get("reference_cell"), v.get("baseline_cell")
        seeds = (f"{v['reference_seeds']['finished']}/{v['reference_seeds']['all']} vs "
                 f"{v['baseline_seeds']['finished']}/{v['baseline_seeds']['all']}")
        complete = v["verdict"] != "not yet measured"
        callable_p = v.get("smallest_callable_p")
        table.append([v["env"], f"{v['reference']} vs {v['baseline']}", f"**{v['verdict']}**", seeds,
                      f"{_iqm_text(ref, 'final')} vs {_iqm_text(base, 'final')}",
                      f"{_iqm_text(ref, 'auc')} vs {_iqm_text(base, 'auc')}",
                      _probability(v["final"], complete) if "final" in v else "-",
                      _probability(v["auc"], complete) if "auc" in v else "-",
                      f"{callable_p[0]:.2f} [{callable_p[1]:.2f}, {callable_p[2]:.2f}]" if callable_p else "none",
                      _clip_text(ref, base),
                      *(f"{_cost_text(ref, key, digits)} vs {_cost_text(base, key, digits)}"
                        for key, digits in (("cpu_s_per_1m_env_steps", 0), ("updates_per_cpu_s", 1)))])
    return _table("## Verdict\n\nThe reference against each method, per env: *supported* where the 95% interval of "
                  "P(final higher) or of P(AUC higher) lies above 0.5, *not supported* where neither does, *not yet "
                  "measured* while a seed of either has not finished (seeds: finished/all). *Callable from* is the "
                  "least P(higher) that this many seeds could show with its interval above 0.5 (over every order "
                  "of their returns, the interval computed as here), so a smaller gain could not have been called. "
                  "The clip rate is the share of PPO's minibatch steps whose gradient-norm clip cut the step, over "
                  "the second half of training; *differ* marks rates more than 2x apart where either is above 5%. "
                  "The cost is CPU seconds of training (every thread, over every process of a run) per 1M env "
                  "steps, and updates per CPU second, mean over the finished seeds.",
                  ["env", "claim", "verdict", "seeds", "IQM final [95% CI]", "IQM AUC [95% CI]", "P(final higher)",
                   "P(AUC higher)", "callable from", "clip rate", "CPU s per 1M env steps", "updates per CPU s"],
                  "lllrrrrrrlrr", table) + [""]


def _clip_text(reference: dict | None, baseline: dict | None) -> str:
    rates = [((c or {}).get("updates") or {}).get("grad_clip_rate") for c in (reference, baseline)]
    if rates == [None, None]:
        return "-"
    text = " vs ".join("not recorded" if r is None else f"{r:.2f}" for r in rates)
    return text + (" (differ)" if clip_rates_differ(reference, baseline) else "")


def _parity_lines(rows: list[dict]) -> list[str]:
    lines = []
    for source in dict.fromkeys(p["source"] for p in rows):
        lines += _parity_table([p for p in rows if p["source"] == source])
    return lines


def _parity_table(rows: list[dict]) -> list[str]:
    table = []
    for p in rows:
        if "versus" not in p:
            table.append([p["env"], p["method"], "0", "-", "-", f"{_fmt(p['published'][0])} ± "
                          f"{_fmt(p['published'][1])}", "not yet measured"])
            continue
        training = p["training_return"]
        table.append([p["env"], p["method"], str(p["seeds"]),
                      f"{_fmt(training[0])} ± {_fmt(training[1])}" if training else "-",
                      f"{_fmt(p['final'][0])} ± {_fmt(p['final'][1])}",
                      f"{_fmt(p['published'][0])} ± {_fmt(p['published'][1])}", p["versus"]])
    what = (f"the training episodes' return, here each finished seed's last {LAST_TRAINING_EPISODES} training "
            "episodes (stochastic policy), beside the final deterministic evaluation" if rows[0]["metric"] == "training"
            else "the deterministic evaluation's return at the budget, here each finished seed's final evaluation")
    return _table(f"## Against the published table\n\n{rows[0]['source']}: mean ± std over seeds of {what}. "
                  f"*Versus published*: whether the mean of the {rows[0]['metric']} return lies within the published "
                  "mean ± std, above it or below it.",
                  ["env", "method", "seeds", "training return", "final evaluation", "published", "versus published"],
                  "llrrrrl", table) + [""]
