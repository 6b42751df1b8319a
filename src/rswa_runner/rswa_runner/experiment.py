"""`rswa experiment SPEC.yaml`: a grid of training runs (any config keys, crossed in `grid:` and
varied one at a time in `vary:`), resumable, with one progress view over the whole grid: N cells at a
time on this machine, or (--ray) each cell wherever a Ray cluster has the resources it asks for.

Each cell is a local run (`rswa_runner.local`, as `rswa train --local`) in its own process and
run directory. A finished cell (summary.json says finished) is never rerun; an unfinished one
continues from its checkpoint, also when Ray restarts it on another node because its node died.
--recorded REPORT_DIR: a cell that a report of this experiment holds finished (its runs.json) is not
run either, so that a grid goes on where its earlier run directories are gone.
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from rswa_analysis.labels import setting_text, value_text
from rswa_analysis.records import config_key, read_records
from rswa_core.config import ConfigError, load_config, merge, overrides_from_items, resolve_shipped, set_dotted, to_dict
from rswa_core.options import default
from rswa_core.run.run_dir import CELL_LOG, CHECKPOINT, EXPERIMENT_SPEC, new_run_dir, read_progress, read_summary
from rswa_core.signals import stop_on_signals
from rswa_runner import local
from rswa_runner.placement import Local, RayCluster, Resources, connect, resources_from, stop_together

SPEC_DIR = Path(__file__).resolve().parent / "experiments"
SPEC_KEYS = ("name", "description", "config", "set", "grid", "vary", "parallel", "resources", "checkpoint_every",
             "reference", "threshold", "published")
KEY_ALIASES = {"weighting": "ensemble.weighting", "k": "ensemble.k"}  # grid and vary may use the short names
CELL_FIELDS = {"env": "env", "algo": "algo", "ensemble.weighting": "weighting", "seed": "seed"}  # in every path
CELL_STOP_TIMEOUT_S = 120  # a stopped PPO cell first ends its rollout: seconds on a slow CPU, never a lost checkpoint


@dataclass
class ExperimentSpec:
    name: str
    description: str
    config: str  # base run config: a shipped name or a path, may use {env} {algo} {weighting} {seed}
    overrides: dict  # applied to every cell (nested, from the spec's `set:`)
    grid: dict[str, list]  # dotted config key -> values; the cells are their product (seed is required)
    vary: dict[str, list] = field(default_factory=dict)  # one factor at a time: each value is a variant of the base
    # (a value may be a mapping of several settings that change together; its key then only names them)
    parallel: int = 1  # cells at a time on this machine
    resources: Resources = Resources()  # what each cell asks a Ray cluster for
    checkpoint_every: int = default("checkpoint_every")
    reference: str = "rswa"  # the weighting (or the label) the report compares with each other method
    threshold: float | dict[str, float] | None = None  # the return the report times each run to
    published: list[dict] | None = None  # published tables to hold a method to: [{source, method, scores, metric}]

    def threshold_for(self, env: str) -> float | None:
        return self.threshold.get(env) if isinstance(self.threshold, dict) else self.threshold


def resolve_spec_path(name_or_path: str) -> Path:
    return resolve_shipped(name_or_path, SPEC_DIR, "experiment spec")


def _factor_lists(path: Path, section: str, data) -> dict[str, list]:
    """grid: / vary: as {dotted config key: non-empty list of values}."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: {section} must be a mapping of config keys to lists of values")
    out = {}
    for key, values in data.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{path}: {section}.{key} must be a non-empty list")
        out[KEY_ALIASES.get(key, key)] = values
    return out


def _threshold(path: Path, value):
    if value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)):
        return value
    if isinstance(value, dict) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value.values()):
        return {str(k): float(v) for k, v in value.items()}
    raise ConfigError(f"{path}: threshold must be a number or a mapping env -> number, not {value!r}")


PUBLISHED_METRICS = ("training", "evaluation")  # what a published table scores: rswa_analysis.statistics.parity


def _published(path: Path, value) -> list[dict] | None:
    """published: a table {source: TEXT, method: WEIGHTING, scores: {ENV: [MEAN, STD]}, metric:
    training|evaluation}, or a list of such tables."""
    if value is None:
        return None
    return [_published_table(path, table) for table in (value if isinstance(value, list) else [value])]


def _published_table(path: Path, value) -> dict:
    scores = value.get("scores") if isinstance(value, dict) else None
    if not (isinstance(value, dict) and isinstance(value.get("source"), str) and isinstance(value.get("method"), str)
            and isinstance(scores, dict) and scores
            and all(isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)
                    for v in scores.values())
            and value.get("metric", "training") in PUBLISHED_METRICS and set(value) <= {"source", "method", "scores",
                                                                                       "metric"}):
        raise ConfigError(f"{path}: published must be "
                          "{source: TEXT, method: WEIGHTING, scores: {ENV: [MEAN, STD]}, metric: training|evaluation}")
    return {"source": value["source"], "method": value["method"], "metric": value.get("metric", "training"),
            "scores": {str(env): [float(m), float(sd)] for env, (m, sd) in scores.items()}}


def load_spec(name_or_path: str) -> ExperimentSpec:
    path = resolve_spec_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping")
    unknown = set(data) - set(SPEC_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown keys {sorted(unknown)}; a spec has {', '.join(SPEC_KEYS)}")
    grid = _factor_lists(path, "grid", data.get("grid") or {})
    if "seed" not in grid:
        raise ConfigError(f"{path}: grid needs seed (a list of seeds); it has {sorted(grid)}")
    vary = _factor_lists(path, "vary", data.get("vary") or {})
    both = sorted(set(grid) & set(vary))
    if both:
        raise ConfigError(f"{path}: {both[0]} is in both grid and vary; a factor is crossed or varied, not both")
    settings = data.get("set") or {}
    if not isinstance(settings, dict):
        raise ConfigError(f"{path}: set must be a mapping of config keys (dotted keys allowed)")
    overrides = overrides_from_items(f"{k}={json.dumps(v)}" for k, v in settings.items())
    spec = ExperimentSpec(name=str(data.get("name") or path.stem), description=str(data.get("description", "")),
                          config=str(data.get("config", "default")), overrides=overrides, grid=grid, vary=vary,
                          parallel=int(data.get("parallel", 1)),
                          resources=resources_from(data.get("resources", {}), str(path)),
                          checkpoint_every=int(data.get("checkpoint_every", default("checkpoint_every"))),
                          reference=str(data.get("reference", "rswa")),
                          threshold=_threshold(path, data.get("threshold")),
                          published=_published(path, data.get("published")))
    if spec.parallel < 1 or spec.checkpoint_every < 1:
        raise ConfigError(f"{path}: parallel and checkpoint_every must be >= 1")
    seen: dict[str, Cell] = {}
    for cell in cells(spec):  # every cell's config is checked before anything runs
        key = config_key(to_dict(cell_config(spec, cell)))
        if key in seen:
            raise ConfigError(f"{path}: cells {seen[key]} and {cell} are the same run")
        seen[key] = cell
    return spec


@dataclass(frozen=True)
class Cell:
    env: str
    algo: str
    weighting: str
    seed: int
    extra: tuple[tuple[str, str], ...] = ()  # (dotted key, JSON value): what the cell sets beyond the four

    @property
    def settings(self) -> dict:
        return {key: json.loads(value) for key, value in self.extra}

    @property
    def path(self) -> Path:
        parts = [self.env.replace(":", "_").replace("/", "_"), f"{self.algo}-{self.weighting}"]
        if self.extra:
            parts.append(",".join(f"{k}={value_text(v)}" for k, v in self.settings.items()).replace("/", "_"))
        return Path(*parts) / f"seed{self.seed}"

    def short(self) -> str:
        extra = "".join(f" {setting_text(k, v)}" for k, v in self.settings.items())
        return f"{self.algo}+{self.weighting}{extra}"

    def __str__(self) -> str:
        return f"{self.env} {self.short()} seed {self.seed}"


def cells(spec: ExperimentSpec) -> list[Cell]:
    """The grid's product, each point once as the base and once per varied value (one factor at a time)."""
    variants = [{}] + [_variant(key, value) for key, values in spec.vary.items() for value in values]
    out = []
    for point in itertools.product(*spec.grid.values()):
        for variant in variants:
            chosen = {**dict(zip(spec.grid, point)), **variant}
            base = _base_settings(spec, chosen)
            fixed = {name: chosen[key] if key in chosen else base[key] for key, name in CELL_FIELDS.items()}
            extra = tuple((k, json.dumps(v)) for k, v in chosen.items() if k not in CELL_FIELDS)
            out.append(Cell(str(fixed["env"]), str(fixed["algo"]), str(fixed["weighting"]), int(fixed["seed"]), extra))
    return out


def _variant(key: str, value) -> dict:
    """vary: {network.hidden: [[64, 64]]} -> {network.hidden: [64, 64]}; vary: {lr: [{td3.actor_lr: 1e-3,
    td3.critic_lr: 1e-3}]} -> both settings."""
    if isinstance(value, dict):
        return {KEY_ALIASES.get(k, k): v for k, v in value.items()}
    return {key: value}


def _base_settings(spec: ExperimentSpec, chosen: dict) -> dict:
    """The four path fields as the spec's config and set give them, where the cell does not choose them."""
    missing = [k for k in CELL_FIELDS if k not in chosen]
    if not missing:
        return {}
    try:
        cfg = load_config(_config_name(spec, chosen), spec.overrides)
    except (ConfigError, KeyError):
        cfg = None
    if cfg is None:
        raise ConfigError(f"the spec's config and set give no valid {', '.join(missing)}; put them in grid")
    return {"env": cfg.env, "algo": cfg.algo, "ensemble.weighting": cfg.ensemble.weighting, "seed": cfg.seed}


def _config_name(spec: ExperimentSpec, chosen: dict) -> str:
    """config may name the cell's fields, e.g. "{algo}-{weighting}" for the paper-scale configs."""
    return spec.config.format(**{name: chosen[key] for key, name in CELL_FIELDS.items() if key in chosen})


def cell_config(spec: ExperimentSpec, cell: Cell):
    over = spec.overrides
    chosen = {"env": cell.env, "algo": cell.algo, "ensemble.weighting": cell.weighting, "seed": cell.seed,
              **cell.settings}
    if cell.weighting == "none" and "ensemble.k" not in chosen:  # the plain algorithm has no ensemble
        chosen["ensemble.k"] = 1
    for key, value in chosen.items():
        over = merge(over, set_dotted({}, key, value))
    try:
        cfg = load_config(_config_name(spec, chosen), over)
    except (ConfigError, KeyError) as e:
        raise ConfigError(f"cell {cell}: {e}") from None
    if cfg.seed_from:  # relative to where the experiment runs; every cell reads the same bag
        cfg.seed_from = str(Path(cfg.seed_from).resolve())
    return cfg


def method_configs(spec: ExperimentSpec) -> list[tuple[str, object]]:
    """One config per method and env of the spec (its first seed's cell), labelled "ENV METHOD"."""
    grid = cells(spec)
    first_seed = min(c.seed for c in grid)
    seen, methods = set(), []
    for cell in grid:
        label = f"{cell.env} {cell.short()}"
        if cell.seed == first_seed and label not in seen:
            seen.add(label)
            methods.append((label, cell_config(spec, cell)))
    return methods


def planned_runs(exp_dir: Path) -> dict[Path, dict]:
    """Every run the spec copied into exp_dir plans: its run directory -> its config ({} without a spec)."""
    spec_copy = Path(exp_dir) / EXPERIMENT_SPEC
    if not spec_copy.exists():
        return {}
    spec = load_spec(str(spec_copy))
    return {Path(exp_dir) / cell.path: to_dict(cell_config(spec, cell)) for cell in cells(spec)}


def cell_state(run_dir: Path) -> str:
    """done | partial (a checkpoint to continue from) | new."""
    if read_summary(run_dir, missing={}).get("finished"):
        return "done"
    return "partial" if (run_dir / CHECKPOINT).exists() else "new"


def _progress_of(run_dir: Path) -> float:
    p = read_progress(run_dir) or {}
    return p.get("env_steps", 0) / max(p.get("total_env_steps", 1), 1)


def run_experiment(spec_name: str, out: Path | None = None, parallel: int | None = None,
                   log=print, progress_every: float = 10.0, ray: str | None = None,
                   recorded: Path | None = None) -> int:
    """Runs the grid; returns 0 when every cell finished, 1 when some failed, 130 on Ctrl-C.
    ray: None runs `parallel` cells at a time here; an address (or '' for a local cluster) runs
    every cell as a Ray actor with the spec's resources. recorded: a report directory whose runs
    count as finished cells."""
    spec = load_spec(spec_name)
    text = resolve_spec_path(spec_name).read_text()
    try:
        done_elsewhere = {config_key(r.config) for r in read_records(recorded, yaml.safe_load(text) or {})} \
            if recorded is not None else set()
    except ValueError as e:
        raise ConfigError(f"--recorded {e}") from None
    if ray is not None and parallel is not None:
        raise ConfigError("--parallel and --ray: on Ray, the cluster's free resources decide how many cells run "
                          "at once (the spec's resources: per cell)")
    missing = sorted({cfg.seed_from for cfg in (cell_config(spec, cell) for cell in cells(spec))
                      if cfg.seed_from and not Path(cfg.seed_from).exists()})
    if missing:
        raise ConfigError(f"seed_from {missing[0]}: no such bag (make it first: see the spec's comments)")
    out = Path(out) if out else Path("runs") / "experiments" / spec.name
    out.mkdir(parents=True, exist_ok=True)
    spec_copy = out / EXPERIMENT_SPEC
    if spec_copy.exists():  # the grid may grow (more seeds, envs); the runs' settings may not change
        before, now = yaml.safe_load(spec_copy.read_text()) or {}, yaml.safe_load(text) or {}
        if any(before.get(k) != now.get(k) for k in ("config", "set")):
            raise ConfigError(f"{out} holds runs made with other settings (config/set in {spec_copy}); "
                              f"use another --out, or delete it to start over")
    grid = cells(spec)
    todo: list[Cell] = []
    for cell in grid:
        run_dir = out / cell.path
        state = cell_state(run_dir)
        if state != "done" and config_key(to_dict(cell_config(spec, cell))) in done_elsewhere:
            log(f"  {cell}: finished in {recorded}; not run again")
            continue
        if state == "new":  # written here, so that a bad spec fails before any cell runs
            run_dir.mkdir(parents=True, exist_ok=True)
            new_run_dir(run_dir, cell_config(spec, cell))
        if state != "done":
            todo.append(cell)
    hosts = connect(ray)
    try:
        if isinstance(hosts, RayCluster):
            hosts.refuse_unmeetable({"each cell": spec.resources})
            hosts.refuse_unshared(out)
        spec_copy.write_text(text)
        return _run_cells(spec, out, grid, todo, hosts, parallel or spec.parallel, log, progress_every)
    finally:
        hosts.close()


def _run_cells(spec: ExperimentSpec, out: Path, grid: list[Cell], todo: list[Cell], hosts: Local | RayCluster,
               parallel: int, log, progress_every: float) -> int:
    on_ray = isinstance(hosts, RayCluster)
    done_before = len(grid) - len(todo)
    at_once = f"{spec.resources} per cell on the {hosts.describe()}" if on_ray else f"{parallel} at a time"
    log(f"rswa experiment {spec.name}: {len(grid)} cells ({done_before} already finished, "
        f"{sum(cell_state(out / c.path) == 'partial' for c in todo)} to continue from a checkpoint), "
        f"{at_once} -> {out}")
    limit = len(todo) if on_ray else parallel  # Ray queues what does not fit yet
    running: dict[Cell, tuple[object, float]] = {}
    failed: list[tuple[Cell, int]] = []
    finished_times: list[float] = []
    interrupted = stop_on_signals()
    start, printed = time.monotonic(), 0.0
    try:
        while (todo or running) and not interrupted.is_set():
            while todo and len(running) < limit:
                cell = todo.pop(0)
                run_dir = out / cell.path
                cmd = local.command(run_dir.resolve(), spec.checkpoint_every)
                running[cell] = (hosts.start(str(cell), cmd, run_dir / CELL_LOG, resources=spec.resources,
                                             append=True), time.monotonic())
            for cell, (proc, t0) in list(running.items()):
                code = proc.poll()
                if code is None:
                    continue
                del running[cell]
                if code == 0 and cell_state(out / cell.path) == "done":
                    finished_times.append(time.monotonic() - t0)
                else:
                    failed.append((cell, code))
                    log(f"  cell {cell} failed (exit {code}); its log: {out / cell.path / CELL_LOG}")
            now = time.monotonic()
            if now - printed >= progress_every or not (todo or running):
                printed = now
                log(_progress_line(out, len(grid), done_before + len(finished_times), running, failed, todo,
                                   finished_times, parallel, now - start, on_ray))
            time.sleep(0.2)
    finally:  # each cell ends its rollout and checkpoints, and a rerun continues
        stop_together([proc for proc, _ in running.values()], CELL_STOP_TIMEOUT_S)
    if interrupted.is_set():
        log(f"rswa experiment: interrupted; run it again to continue ({out})")
        return 130
    log(f"rswa experiment {spec.name}: {len(grid) - len(failed)}/{len(grid)} cells finished in "
        f"{(time.monotonic() - start) / 60:.1f} min; report: rswa report {out}")
    return 1 if failed else 0


def _progress_line(out, total, done, running, failed, todo, finished_times, parallel, elapsed, on_ray) -> str:
    parts = [f"[{time.strftime('%H:%M:%S')}] {done}/{total} done"]
    if failed:
        parts.append(f"{len(failed)} failed")
    where = {cell: proc.where() for cell, (proc, _) in running.items()} if on_ray else {}
    placed = [c for c in running if where.get(c) != "queued"]
    cells_now = ", ".join(f"{c.env} {c.short()} s{c.seed} {100 * _progress_of(out / c.path):.0f}%"
                          + (f" on {where[c]}" if on_ray else "") for c in placed)
    if cells_now:
        parts.append(f"running: {cells_now}")
    if len(placed) < len(running):
        parts.append(f"{len(running) - len(placed)} queued")
    if on_ray:
        parallel = max(len(placed), 1)
    if finished_times:
        per_cell = sum(finished_times) / len(finished_times)
        left = len(todo) + sum(1 - _progress_of(out / c.path) for c in running)
        parts.append(f"ETA {left * per_cell / parallel / 60:.0f} min")
    parts.append(f"elapsed {elapsed / 60:.1f} min")
    return " | ".join(parts)
