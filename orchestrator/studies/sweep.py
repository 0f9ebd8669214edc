"""The sweep runner: every variant of a scenario as a normal `cosim run` into its own folder, on
a local process pool (concurrent.futures.ProcessPoolExecutor) or on a Dask cluster
(dask.distributed.Client's executor), with a progress bar and one table row per variant.

Each variant folder holds what `cosim run --out FOLDER` writes (run.mcap, scenario.toml,
summary.json) plus run.log (the run's printout) and variant.json (varied values, status,
error, scenario hash). A variant is reused, not rerun, when its folder holds a completed run
whose resolved scenario hashes to the same value as the variant's (output.dir left out of
the hash, so a moved sweep folder still matches); a folder whose stored scenario differs was
made by an earlier sweep and is replaced.

How a variant runs:
- on the local pool, in a fresh worker process (one task per process), through
  orchestrator.commands.run, the module behind `cosim run`;
- on Dask, as a `python -m orchestrator.cli run ...` subprocess of the worker: Dask runs tasks
  in worker threads, while a run owns process-wide state (stdout, the collector), so each
  gets a process of its own.
Workers must see the scenario file and the output folder at the same paths (a shared file
system on a real cluster).

Cores: a variant whose fluid model is OpenFOAM reserves the ranks `fluid.processes` gives it
(1 by default; "auto" as many as the run will start on this machine), any other variant one;
variants are started while the reserved cores fit the budget (--workers, or the Dask
cluster's threads).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from orchestrator.studies.variants import Variant, scenario_hash
from services.scene.errors import ScenarioError

VARIANT_FILE = "variant.json"
LOG_FILE = "run.log"
TABLE_STEM = "sweep"
DASK_CONNECT_TIMEOUT_S = 20.0
COSIM_RUN = "orchestrator.studies.sweep:run_cosim"  # the default task: one `cosim run`


# ----------------------------------------------------------------------------- resolution
@dataclass
class Resolved:
    """A variant checked in the parent before it is sent anywhere."""

    variant: Variant
    folder: Path
    hash: str = ""
    cores: int = 1
    model: str = ""
    error: str = ""  # the scenario cannot be built: the variant fails without running


def _blank_dir(overrides: list[str]) -> list[str]:
    return [*overrides, 'output.dir=""']


def stored_hash(folder: Path) -> str | None:
    """Hash of the resolved scenario a run stored in `folder` (None: none readable)."""
    from services.scene.load import parse_scenario_text, scenario_to_toml

    p = folder / "scenario.toml"
    if not p.is_file():
        return None
    try:
        sc = parse_scenario_text(p.read_text(encoding="utf-8"), str(p), _blank_dir([]))
    except (ScenarioError, OSError, UnicodeDecodeError):
        return None
    return scenario_hash(scenario_to_toml(sc))


def fluid_cores(scene) -> tuple[str, int]:
    """(fluid model the run will use, cores it reserves): OpenFOAM the interFoam ranks that
    fluid.processes starts (for "auto" from the mesh's estimated cells), every other model
    one core."""
    from services.fluid.models.validity import choose_model

    fs = scene.scenario.fluid
    model = choose_model(scene) if fs.model == "auto" else fs.model
    if model != "openfoam":
        return model, 1
    from services.fluid.models.openfoam import parallel
    from services.fluid.models.validity import openfoam_grid

    cells = openfoam_grid(scene)[0] if fs.processes == "auto" else 0
    return model, max(1, parallel.ranks(fs.processes, cells))


def resolve(scenario_path: Path, base_text: str, variants: Iterable[Variant],
            out: Path) -> list[Resolved]:
    """Hash, fluid model and cores of every variant; a variant whose scenario is invalid
    carries its error (it is reported as failed, the others still run)."""
    from services.scene.builder import build_scene
    from services.scene.load import parse_scenario_text, scenario_to_toml

    rows = []
    for v in variants:
        r = Resolved(v, out / v.name)
        try:
            sc = parse_scenario_text(base_text, str(scenario_path), _blank_dir(v.overrides))
            r.hash = scenario_hash(scenario_to_toml(sc))
            r.model, r.cores = fluid_cores(build_scene(sc, base_text))
        except ScenarioError as exc:
            r.error = str(exc)
        rows.append(r)
    return rows


def completed(r: Resolved, options: dict[str, Any] | None = None,
              task: str | None = None) -> bool:
    """The folder holds a completed run of exactly this variant's scenario (and task
    options): for a `cosim run`, the hash of the scenario.toml the run stored there is the
    variant's; a task that adds settings of its own (the stability maps) is judged by the
    hash its variant.json recorded."""
    run = (task or COSIM_RUN) == COSIM_RUN
    if r.error or (run and stored_hash(r.folder) != r.hash):
        return False
    try:
        record = json.loads((r.folder / VARIANT_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    # a cosim run is judged by the scenario it stored, read with today's schema (the hash
    # its variant.json recorded goes stale when the schema gains a key with a default)
    return (record.get("status") == "completed" and (run or record.get("hash") == r.hash)
            and record.get("options", {}) == (options or {})
            and (r.folder / "summary.json").is_file())


# ----------------------------------------------------------------------------- one variant


@dataclass
class Spec:
    """What a worker needs to run one variant (plain data: it travels to other processes)."""

    scenario: str  # absolute path
    overrides: list[str]
    folder: str  # absolute path
    values: dict[str, Any]
    hash: str
    isolate: bool = False  # a cosim run goes to a subprocess (Dask workers)
    task: str = COSIM_RUN  # "module:function" taking a Spec, returning (ok, error, log)
    options: dict[str, Any] = field(default_factory=dict)  # the task's own settings


def _cosim_argv(spec: Spec) -> list[str]:
    argv = [spec.scenario, "--out", spec.folder, "--no-progress"]
    for o in spec.overrides:
        argv += ["--set", o]
    return argv


def _run_outcome(code: int, log: str, folder: Path) -> tuple[bool, str, str]:
    summary: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    ok = code == 0 and summary.get("status") == "completed"
    return ok, "" if ok else _error_line(code, log, summary), log


def run_cosim(spec: Spec) -> tuple[bool, str, str]:
    """`cosim run SCENARIO --out FOLDER --set ...` in this process."""
    import argparse

    from orchestrator.cli import UserError
    from orchestrator.commands import run as run_cmd

    parser = argparse.ArgumentParser(prog="cosim run")
    run_cmd.add_arguments(parser)
    args = parser.parse_args(_cosim_argv(spec))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            code = int(run_cmd.run(args) or 0)
        except (ScenarioError, UserError) as exc:  # what `cosim` prints and exits 2 for
            print(f"cosim run: error: {exc}")
            code = 2
    return _run_outcome(code, buf.getvalue(), Path(spec.folder))


def run_cosim_subprocess(spec: Spec) -> tuple[bool, str, str]:
    """The same run as `python -m orchestrator.cli run ...` in a child process."""
    argv = [sys.executable, "-m", "orchestrator.cli", "run", *_cosim_argv(spec)]
    proc = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          check=False)
    return _run_outcome(proc.returncode, proc.stdout, Path(spec.folder))


def _error_line(code: int, log: str, summary: dict[str, Any]) -> str:
    if summary.get("status") not in (None, "completed") and summary.get("message"):
        return str(summary["message"])
    lines = [ln.strip() for ln in log.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if "error" in ln.lower() or "failed" in ln.lower():
            return ln.removeprefix("cosim run: ").removeprefix("error: ")
    return lines[-1] if lines else f"exit status {code}"


def _task(name: str) -> Callable[[Spec], tuple[bool, str, str]]:
    import importlib

    module, func = name.split(":")
    return getattr(importlib.import_module(module), func)


def execute(spec: Spec) -> dict[str, Any]:
    """Run one variant in a worker; never raises (a failure is a row with its error)."""
    t0 = time.perf_counter()
    code = code_version()  # the code the run starts with (a commit landing during it is not)
    folder = Path(spec.folder)
    fn = run_cosim_subprocess if spec.isolate and spec.task == COSIM_RUN else _task(spec.task)
    try:
        ok, error, log = fn(spec)
    except Exception as exc:  # a crash of the task itself: reported, the sweep goes on
        ok, error, log = False, f"{type(exc).__name__}: {exc}", ""
    wall = time.perf_counter() - t0
    folder.mkdir(parents=True, exist_ok=True)
    (folder / LOG_FILE).write_text(log, encoding="utf-8")
    summary: dict[str, Any] = {}
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    record = {"values": spec.values, "hash": spec.hash, "options": spec.options,
              "status": "completed" if ok else "failed", "error": error, "wall_s": wall,
              "code": code}
    (folder / VARIANT_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return {**record, "summary": summary}


# ----------------------------------------------------------------------------- the table
def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested summary -> dotted columns; lists of named dicts by name (armour.unit2.dx_m)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                name = str(x.get("name", i))
                out.update(flatten({kk: vv for kk, vv in x.items() if kk != "name"},
                                   f"{key}.{name}."))
        elif isinstance(v, list):
            out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def make_row(r: Resolved, result: dict[str, Any], reused: bool) -> dict[str, Any]:
    row: dict[str, Any] = {"variant": r.variant.index, "folder": r.folder.name}
    row.update(r.variant.parsed())
    row["status"] = result["status"]
    row["error"] = result.get("error", "")
    row["reused"] = reused
    row["fluid_model"] = r.model
    row["cores"] = r.cores
    row["wall_s_variant"] = result.get("wall_s")
    row["code"] = result.get("code", "")
    for k, v in flatten(result.get("summary") or {}).items():
        row.setdefault(k, v)
    return row


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    cols: list[str] = []
    for row in rows:
        cols += [k for k in row if k not in cols]
    return cols


def _homogeneous(values: list[Any]) -> list[Any]:
    """One type per column for Parquet: numbers stay numbers, anything mixed becomes text."""
    present = [v for v in values if v is not None]
    if all(isinstance(v, bool) for v in present):
        return values
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return [None if v is None else float(v) for v in values]
    return [None if v is None else (v if isinstance(v, str) else json.dumps(v))
            for v in values]


def write_table(rows: list[dict[str, Any]], out: Path, meta: dict[str, Any]) -> list[Path]:
    """sweep.csv, sweep.json and, when pyarrow is installed, sweep.parquet."""
    import csv

    cols = _columns(rows)
    paths = [out / f"{TABLE_STEM}.csv", out / f"{TABLE_STEM}.json"]
    with open(paths[0], "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})

    def clean(v: Any) -> Any:
        return None if isinstance(v, float) and not math.isfinite(v) else v

    paths[1].write_text(json.dumps({**meta, "columns": cols,
                                    "rows": [{k: clean(v) for k, v in r.items()} for r in rows]},
                                   indent=1) + "\n", encoding="utf-8")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    table = pa.table({c: _homogeneous([r.get(c) for r in rows]) for c in cols})
    pq.write_table(table, out / f"{TABLE_STEM}.parquet")
    return [*paths, out / f"{TABLE_STEM}.parquet"]


# ----------------------------------------------------------------------------- executors
@dataclass
class Pool:
    """An executor with a core budget and whether its variants run as subprocesses."""

    executor: Executor
    budget: int
    isolate: bool
    label: str
    closers: list[Callable[[], None]] = field(default_factory=list)

    def close(self) -> None:
        try:
            self.executor.shutdown(wait=True, cancel_futures=True)
        except TypeError:  # distributed's ClientExecutor.shutdown takes only `wait`
            self.executor.shutdown(wait=True)
        for c in self.closers:
            with contextlib.suppress(Exception):
                c()


def local_pool(workers: int) -> Pool:
    """ProcessPoolExecutor, one variant per fresh process (forkserver with the run modules
    preloaded, so a worker starts in a fraction of a second)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["orchestrator.studies.sweep", "orchestrator.commands.run",
                                "orchestrator.runner", "services.scene.builder"])
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, max_tasks_per_child=1)
    return Pool(ex, workers, False, f"local pool of {workers}")


def dask_pool(address: str, workers: int | None) -> Pool:
    """The executor of a dask.distributed.Client connected to `address`. The client accepts
    only msgpack from the cluster (deserializers=["msgpack"]): a variant's row is plain data,
    and nothing a scheduler or worker sends over the network is unpickled here (a pickled
    reply is refused, logged by distributed as "Failed to deserialize")."""
    from orchestrator.cli import UserError

    try:
        from distributed import Client
    except ImportError:
        raise UserError("--dask needs dask.distributed: pip install "
                        "'breakwater-cosim[dask]' (or dask[distributed])") from None
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S, set_as_default=False,
                        deserializers=["msgpack"])
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--dask: cannot reach the Dask scheduler at {address} within "
                        f"{DASK_CONNECT_TIMEOUT_S:g} s: {exc}") from None
    threads = sum(w.get("nthreads", 1)
                  for w in client.scheduler_info().get("workers", {}).values())
    budget = workers or max(1, threads)
    return Pool(client.get_executor(pure=False), budget, True,
                f"Dask cluster at {address} ({budget} cores)", [client.close])


# ----------------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    rows: list[dict[str, Any]]
    tables: list[Path]
    wall_s: float

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] != "completed"]


def _prepare(r: Resolved, log: Callable[[str], None]) -> None:
    """Clear a folder an earlier sweep left for this variant with a failed or unfinished run,
    so the run starts in an empty folder; a completed run of another scenario is moved
    aside (FOLDER.replaced-N), never deleted: it is computed work. A folder the sweep did not
    make is refused."""
    if not r.folder.exists():
        return
    if not (r.folder / VARIANT_FILE).is_file():
        raise ScenarioError("--out", f"{r.folder} exists and was not made by cosim sweep; "
                            "choose another --out or move it away")
    try:
        status = json.loads((r.folder / VARIANT_FILE).read_text(encoding="utf-8")).get("status")
    except (OSError, ValueError):
        status = None
    if status == "completed":
        n = 1
        while (aside := r.folder.with_name(f"{r.folder.name}.replaced-{n}")).exists():
            n += 1
        r.folder.rename(aside)
        log(f"rerunning {r.folder.name}: its completed run is of another scenario, kept as "
            f"{aside.name}")
        return
    log(f"rerunning {r.folder.name} (its stored run is failed or unfinished)")
    shutil.rmtree(r.folder)


def _mark_started(spec: Spec) -> None:
    """The variant folder with a variant.json saying "started", before the run: a sweep
    stopped mid-variant leaves a folder the next one knows as its own and replaces."""
    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    record = {"values": spec.values, "hash": spec.hash, "options": spec.options,
              "status": "started", "error": ""}
    (folder / VARIANT_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")


def run_sweep(scenario: str | Path, variants: list[Variant], out: str | Path, pool: Pool,
              task: str = COSIM_RUN, options: dict[str, Any] | None = None,
              progress: bool | None = None, meta: dict[str, Any] | None = None,
              log: Callable[[str], None] | None = None) -> SweepResult:
    """Run every variant not already completed in `out`, write the table, return its rows.

    `task` ("module:function") runs one variant into its folder: by default `cosim run`; the
    stability maps pass their own. `options` (plain data) reach the task and are part of
    what a reused variant must match."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from services.scene.load import read_scenario_text

    t0 = time.perf_counter()
    console = Console(stderr=True)
    say = log or (lambda s: console.print(s, highlight=False, markup=False))
    scenario = Path(scenario).resolve()
    out = Path(out).resolve()
    base_text = read_scenario_text(scenario)
    out.mkdir(parents=True, exist_ok=True)
    resolved = resolve(scenario, base_text, variants, out)
    rows: dict[int, dict[str, Any]] = {}
    todo: list[Resolved] = []
    for r in resolved:
        if not r.folder.resolve().is_relative_to(out):
            raise ScenarioError("--vary", f"variant folder {r.folder} leaves {out}")
        if r.error:
            rows[r.variant.index] = make_row(r, {"status": "failed", "error": r.error}, False)
        elif completed(r, options, task):
            rec = json.loads((r.folder / VARIANT_FILE).read_text(encoding="utf-8"))
            summ = json.loads((r.folder / "summary.json").read_text(encoding="utf-8"))
            rows[r.variant.index] = make_row(r, {**rec, "summary": summ}, True)
        else:
            _prepare(r, say)
            todo.append(r)
    n_reused = sum(1 for row in rows.values() if row["reused"])
    say(f"sweep of {len(variants)} variants into {out}: {n_reused} already completed, "
        f"{len(todo)} to run on the {pool.label}")
    over = [r for r in todo if r.cores > pool.budget]
    for r in over:
        say(f"{r.folder.name} asks for {r.cores} cores, more than the {pool.budget} available: "
            "it runs alone")
    enabled = console.is_terminal if progress is None else progress
    bar = Progress(TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                   console=console, disable=not enabled)
    pending = list(todo)
    running: dict[Future, Resolved] = {}
    used = 0
    try:
        with bar:
            tid = bar.add_task("sweep", total=len(variants), completed=len(rows),
                               failed=sum(1 for x in rows.values() if x["status"] != "completed"))
            while pending or running:
                while pending:
                    r = pending[0]
                    need = min(r.cores, pool.budget)
                    if running and used + need > pool.budget:
                        break
                    pending.pop(0)
                    spec = Spec(str(scenario), r.variant.overrides, str(r.folder),
                                r.variant.parsed(), r.hash, isolate=pool.isolate, task=task,
                                options=dict(options or {}))
                    _mark_started(spec)
                    running[pool.executor.submit(execute, spec)] = r
                    used += need
                done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in done:
                    r = running.pop(fut)
                    used -= min(r.cores, pool.budget)
                    try:
                        result = fut.result()
                    except Exception as exc:  # the worker itself died
                        result = {"status": "failed", "error": f"worker: {type(exc).__name__}: "
                                  f"{exc}", "summary": {}}
                    rows[r.variant.index] = make_row(r, result, False)
                    if result["status"] != "completed":
                        say(f"failed {r.folder.name}: {result['error']}")
                    bar.update(tid, completed=len(rows),
                               failed=sum(1 for x in rows.values()
                                          if x["status"] != "completed"))
    finally:
        for fut in running:
            fut.cancel()
    ordered = [rows[i] for i in sorted(rows)]
    wall = time.perf_counter() - t0
    info = {"scenario": str(scenario), "variants": len(variants), "wall_s": wall,
            "executor": pool.label, **(meta or {})}
    tables = write_table(ordered, out, info)
    return SweepResult(ordered, tables, wall)


def cost(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """What a sweep's runs cost: how many, how many were reused from an earlier invocation,
    and the sum of every run's own wall time (a reused run counts with the time it took when
    it ran), s."""
    return {"runs": len(rows), "reused": sum(1 for r in rows if r.get("reused")),
            "runs_wall_s": round(sum(float(r.get("wall_s_variant") or 0.0) for r in rows), 1)}


def code_version() -> str:
    """The checkout's commit (short hash, '+' when files outside docs/results differ from
    it), or '' outside a git checkout. Recorded with each variant for traceability; reuse
    is decided by the scenario hash alone, so a rerun after a code change reuses old runs
    unless their folders are removed."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                ".", ":!docs/results"], capture_output=True, text=True,
                               timeout=10, cwd=Path(__file__).resolve().parents[2]).stdout
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+" if dirty.strip() else "")


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))
