"""``mvbench sweep``: a whole config of encoders x envs x views x seeds, on local processes or a Ray cluster.

    mvbench sweep leaderboard/sweeps/smoke.yaml --dry-run          # the units and cells, nothing run
    mvbench sweep leaderboard/sweeps/smoke.yaml --workers 2        # a spawn process pool on this machine
    mvbench sweep sweep.yaml --backend ray                         # a local Ray
    mvbench sweep sweep.yaml --backend ray --address HEAD:6379     # an existing Ray cluster
    mvbench leaderboard OUT --out OUT                              # the tables, derived as usual

The config (docs/sweeps.md; :mod:`mvbench.evaluation.sweep_config`) is validated, and every cell planned, before
any work. The unit of work is one (encoder, pretraining seed, pretraining budget, env): its worker pretrains (or finds
cached) the default checkpoint of that seed, then runs :func:`mvbench.evaluation.evaluate.evaluate` for every
(evaluation, protocol), all writing into the sweep's one ``out``. Both backends run the same
:func:`run_unit` and so write the same result files. A re-run skips finished cells (evaluate's
resume); a worker that dies has its unit redone (by a fresh local pool, or by Ray's task retries),
and its cell locks die with it, so no cell is computed twice. A unit that raises is reported as
failed with its error line, and the others go on.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

from mvbench import checks
from mvbench.cli_args import option
from mvbench.errors import MvbenchError, unknown
from mvbench.evaluation.sweep_config import Sweep, Unit, load_sweep

BACKENDS = ("local", "ray")
MAX_ATTEMPTS = 3
"""Tries per unit when its worker process dies (a unit that raises is not retried: it would raise again)."""
REFRESH_S = 2.0
"""How often the progress display is redrawn while no unit finishes."""


@dataclass
class UnitResult:
    unit: str
    ok: bool
    cells: int = 0
    """Result files of the unit's cells (finished now or by an earlier run)."""
    seconds: float = 0.0
    error: str | None = None
    """The unit's error, one line (the traceback is in ``OUT/failures/``)."""
    timing: dict | None = None
    """Where the unit's time went (:func:`mvbench.timing.snapshot` of its worker)."""
    cells_run: int = 0
    """Of ``cells``, those this run computed (the rest were finished before it started)."""


def _error_line(exc: BaseException) -> str:
    if isinstance(exc, MvbenchError):
        return str(exc)
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0] if lines else ''}".rstrip(": ")


def _failure_log(out: str, unit: Unit) -> Path:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in unit.name)
    return Path(out) / "failures" / f"{safe}.txt"


def run_unit(unit: Unit, cache: str) -> UnitResult:
    """Run one unit to the end in this process (a pool worker or a Ray task): its default checkpoint, then
    every EvalConfig. Never raises: a failure is returned with its error line."""
    os.environ["MVBENCH_CACHE"] = cache  # the driver's: every worker shares one cache of demos and checkpoints
    os.environ["MVBENCH_EPISODE_THREADS"] = "1"  # a unit has one core (a Ray task's num_cpus=1), as torch below
    import torch

    torch.set_num_threads(1)
    from mvbench import timing
    ev = importlib.import_module("mvbench.evaluation.evaluate")  # the module (the package exports its function)
    from mvbench.host import release_memory
    from mvbench.train.quick import default_checkpoint

    timing.reset()  # a pool worker runs several units: each reports its own

    t0 = time.perf_counter()
    written = ev.CELLS_WRITTEN[0]  # this process's count: what the unit adds to it, it computed
    log = _failure_log(unit.configs[0].out, unit)
    try:
        kept = _kept_cells(unit)
        if kept is not None:
            log.unlink(missing_ok=True)
            return UnitResult(unit.name, True, kept, time.perf_counter() - t0, timing=timing.snapshot())
        checkpoint = None
        if unit.pretrain_seed is not None:
            c = unit.configs[0]
            checkpoint = str(default_checkpoint(unit.encoder, unit.pretrain_on, c.width, c.quality, progress=False,
                                                seed=unit.pretrain_seed, steps=unit.pretrain_steps))  # fmt: skip
        release_memory()  # after pretraining (evaluate releases after each config itself)
        cells, todo, deferred = 0, deque(unit.configs), set()
        while todo:
            cfg = todo.popleft()
            if todo and id(cfg) not in deferred and _demos_busy(cfg):  # another worker is making its demos:
                deferred.add(id(cfg))  # do the rest first, once, rather than wait on its lock
                todo.append(cfg)
                continue
            cells += len(ev.evaluate(replace(cfg, checkpoint=checkpoint), progress=False))
    except Exception as exc:
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(traceback.format_exc())
        return UnitResult(unit.name, False, seconds=time.perf_counter() - t0, error=_error_line(exc),
                          timing=timing.snapshot())  # fmt: skip
    log.unlink(missing_ok=True)
    return UnitResult(unit.name, True, cells, time.perf_counter() - t0, timing=timing.snapshot(),
                      cells_run=ev.CELLS_WRITTEN[0] - written)  # fmt: skip


def _demos_busy(cfg) -> bool:
    """Whether another process holds the lock of the demo set ``cfg`` trains on (:func:`~mvbench.data.demo_sets.demo_set_busy`)."""
    from mvbench.data.demo_sets import demo_set_busy
    from mvbench.envs.registry import get_task
    from mvbench.evaluation.closed_loop import parse_view_sets

    sets = parse_view_sets(cfg.train_views or get_task(cfg.env).train_views)
    views = list(dict.fromkeys(v for vs in sets for v in vs.views))
    return demo_set_busy(cfg.env, cfg.demos, views, cfg.train_jitter, cfg.width, cfg.quality, cfg.train_scene)


def staggered(unit: Unit, i: int) -> Unit:
    """Unit ``i`` with its configs reordered to start at its ``i % n``-th env (of the ``n`` it evaluates on), the
    rest in turn. Units submitted together then make different demo sets first, where otherwise every worker
    would wait on the lock of the first env's while one of them collects it (a new machine's cache is empty);
    only the order of a unit's work changes, never a cell. Later, a unit whose next env's demos another worker
    is still making does its other envs first (:func:`run_unit`), once per env, then waits."""
    envs = list(dict.fromkeys(c.env for c in unit.configs))
    if len(envs) < 2:
        return unit
    k = i % len(envs)
    order = envs[k:] + envs[:k]
    return replace(unit, configs=sorted(unit.configs, key=lambda c: order.index(c.env)))


def _kept_cells(unit: Unit) -> int | None:
    """The number of the unit's cells when every one is already in its ``out`` although its checkpoint is not
    in the cache (a new machine given the kept cells of an earlier one); None when the unit has work to do.

    A cell's hash holds its checkpoint's weights hash, known only once the checkpoint exists. Rather than
    pretrain again, take it from the kept rows made with a checkpoint of the same cache name: that name
    hashes everything that fixes the weights (:func:`mvbench.train.quick.checkpoint_path`), which is what
    the checkpoint cache itself relies on. Any cell missing, or two weights hashes for one name: None."""
    if unit.pretrain_seed is None:
        return None  # nothing to pretrain: evaluate finds the finished cells at once
    from mvbench.encoders.registry import encoder_class
    from mvbench.evaluation.evaluate import cells, plan
    from mvbench.evaluation.results import cell_path, read_row, read_rows
    from mvbench.train.quick import checkpoint_path

    c = unit.configs[0]
    checkpoint = checkpoint_path(unit.encoder, unit.pretrain_on, c.width, c.quality, unit.pretrain_seed,
                                 unit.pretrain_steps)  # fmt: skip
    if (checkpoint / "config.json").exists():
        return None  # finished and cached: evaluate finds the cells at once (a part-trained one does not count)
    rows = read_rows([c.out])
    hashes = {r["weights_hash"] for r in rows if r.get("checkpoint") and Path(r["checkpoint"]).name == checkpoint.name}
    if len(hashes) != 1:
        return None
    (weights_hash,) = hashes
    cls = encoder_class(unit.encoder)
    planned = [(cfg.out, cell) for cfg in unit.configs for cell in cells(plan(cfg), cls, weights_hash)]
    if all(read_row(cell_path(out, cell.hash)) is not None for out, cell in planned):
        return len(planned)
    return None


# ------------------------------------------------------------------------------------ backends
class _LocalBackend:
    """A pool of ``workers`` processes started with "spawn" (GL contexts and torch do not survive a fork).

    A worker that dies breaks the whole pool (Python terminates the other workers too), so the pool is
    replaced and every unit that was in flight is submitted again."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor

        if self.workers > 1:
            # Workers share the cores, and default checkpoints pretrain on two threads: OpenMP's spinning
            # idle threads then made pretraining 2-6x slower (docs/sweeps.md); sleeping ones
            # cost nothing there and give the same weights. Spawned workers read this when they import torch.
            os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, unit: Unit, cache: str) -> Future:
        return self.pool.submit(run_unit, unit, cache)

    def worker_died(self, exc: BaseException) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> None:
        self.pool.shutdown(wait=True)  # joins the old workers: their cell locks are free before a unit restarts
        self.pool = self._new_pool()

    def close(self, interrupted: bool) -> None:
        if interrupted:  # stop the running units now: shutdown() alone lets them run to their end, and the
            # interpreter's exit waits for them (a unit can take an hour). Their finished cells are kept; the
            # cell in progress is redone by the next run. No public API for this before Python 3.14.
            for process in list((self.pool._processes or {}).values()):
                process.terminate()
        self.pool.shutdown(wait=not interrupted, cancel_futures=True)


class _RayBackend:
    """Ray tasks of one CPU each; Ray itself reruns a task whose worker or node died (``max_retries``).

    Connects to ``address`` (an existing cluster), else starts a local Ray with ``workers`` CPUs; it
    disconnects (a local Ray: shuts down) at the end, unless Ray was already initialised by the caller."""

    def __init__(self, workers: int | None, address: str | None):
        import ray

        self.ray, self.started = ray, not ray.is_initialized()
        if self.started:
            if address:
                try:
                    ray.init(address=address)
                except ConnectionError as exc:
                    raise MvbenchError(f"--address {address}: cannot connect to a Ray cluster there ({exc})") from None
            else:  # "local": a fresh Ray of our own, even where a cluster runs on this machine
                ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, include_dashboard=False)
        self.workers = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.task = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1)(run_unit)
        self.refs: list = []  # every task submitted, to cancel those still running when interrupted

    def submit(self, unit: Unit, cache: str) -> Future:
        ref = self.task.remote(unit, cache)
        self.refs.append(ref)
        return ref.future()

    def worker_died(self, exc: BaseException) -> bool:
        return False  # Ray has already retried it MAX_ATTEMPTS times

    def restart(self) -> None:
        pass

    def close(self, interrupted: bool) -> None:
        if interrupted:  # on a cluster that outlives this driver the tasks would run on
            for ref in self.refs:
                self.ray.cancel(ref, force=True)  # a finished task's cancel does nothing
        if self.started:
            self.ray.shutdown()


def check_backend(backend: str, workers: int | None, address: str | None) -> None:
    """Refuse a bad backend choice before any work."""
    if backend not in BACKENDS:
        raise MvbenchError(f"--backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    if workers is not None:
        checks.positive_int("--workers", workers)
    if address and backend != "ray":
        raise MvbenchError(f"--address {address} needs --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise MvbenchError("--backend ray needs Ray: pip install 'mvbench[ray]'") from None


# ------------------------------------------------------------------------------------ the run
def run_sweep(sweep: Sweep, backend: str = "local", workers: int | None = None, address: str | None = None,
              progress: bool = True, on_result=None) -> list[UnitResult]:  # fmt: skip
    """Run every unit of ``sweep`` (finishing what an earlier run left); returns one result per unit, in order.

    ``workers``: units run at once (default: local, one per core; Ray, the cluster's CPUs). ``on_result``
    is called with each :class:`UnitResult` as its unit ends (so an interrupted run knows what it did)."""
    from mvbench.storage import cache_root

    check_backend(backend, workers, address)
    from tqdm import tqdm

    units, cache = sweep.units, str(cache_root().absolute())
    if backend == "local":
        runner = _LocalBackend(workers or min(len(units), os.cpu_count() or 1))
    else:
        runner = _RayBackend(workers, address)
    todo, attempts = deque(range(len(units))), [0] * len(units)
    running: dict[Future, int] = {}
    results: dict[int, UnitResult] = {}
    bar = tqdm(total=len(units), desc="sweep", unit="unit", smoothing=0, disable=not progress, file=sys.stderr)

    def show(refresh: bool = True) -> None:
        failed = sum(not r.ok for r in results.values())
        bar.set_postfix_str(f"done {len(results) - failed}, running {len(running)}, failed {failed}, "
                            f"left {len(todo)}", refresh=refresh)  # fmt: skip

    def record(i: int, r: UnitResult) -> None:
        results[i] = r
        if on_result is not None:
            on_result(r)
        show(refresh=False)
        bar.update(1)
        if not r.ok and progress:
            bar.write(f"mvbench sweep: failed: {r.unit}: {r.error}")

    def settle(f: Future) -> bool:
        """Record a finished unit; True when its worker died (it is queued again while it has tries left)."""
        i = running.pop(f)
        try:
            r = f.result()
        except Exception as exc:
            died = runner.worker_died(exc)
            if died and attempts[i] < MAX_ATTEMPTS:
                todo.appendleft(i)
            else:
                why = f"its worker process died ({attempts[i]} tries)" if died else _error_line(exc)
                record(i, UnitResult(units[i].name, False, error=why))
            return died
        record(i, r)
        return False

    interrupted = True
    try:
        while todo or running:
            while todo and len(running) < runner.workers:
                i = todo.popleft()
                attempts[i] += 1
                running[runner.submit(staggered(units[i], i), cache)] = i
            show()
            done, _ = wait(list(running), timeout=REFRESH_S, return_when=FIRST_COMPLETED)
            if any([settle(f) for f in done]):  # a dead local worker: the pool is gone, with all of its units
                runner.restart()
                for f in list(running):
                    settle(f)
        show()
        interrupted = False
    finally:
        bar.close()
        runner.close(interrupted)
    return [results[i] for i in range(len(units))]


# ------------------------------------------------------------------------------------ the command
@dataclass
class SweepOptions:
    """What ``mvbench sweep`` is given; each field is one of its options (:mod:`mvbench.cli_args`)."""

    config: str = field(metadata=option(
        "a sweep config (YAML; docs/sweeps.md), e.g. leaderboard/sweeps/smoke.yaml", positional=True))  # fmt: skip
    backend: str = field(default="local", metadata=option(
        "local: a process pool on this machine (default); ray: Ray tasks", choices=BACKENDS))  # fmt: skip
    address: str | None = field(default=None, metadata=option(
        "with --backend ray: an existing cluster's address (default: start a local Ray)"))  # fmt: skip
    workers: int | None = field(default=None, metadata=option(
        "units run at once (default: local, one per core; ray, the cluster's CPUs)"))  # fmt: skip
    dry_run: bool = field(default=False, metadata=option("print the units and cells, run nothing"))
    cost: bool = field(default=False, metadata=option(
        "print what every run logged in OUT/sweep-cost.jsonl cost, and their sum; run nothing"))  # fmt: skip
    encoders: str | None = field(default=None, metadata=option(
        "only these encoders' units of the config, comma-separated (default: all): the same cells in the same OUT, "
        "e.g. the encoders a budget study does not hold up"))  # fmt: skip


def only_encoders(sweep: Sweep, encoders: str | None) -> Sweep:
    """The sweep with only the units of ``encoders`` (comma-separated; None or empty: all of them)."""
    if not encoders:
        return sweep
    names = [e.strip() for e in encoders.split(",") if e.strip()]
    known = list(dict.fromkeys(u.encoder for u in sweep.units))
    for name in names:
        if name not in known:
            raise unknown(f"encoder of {sweep.path}", name, known)
    return replace(sweep, units=[u for u in sweep.units if u.encoder in names])


def format_plan(sweep: Sweep) -> str:
    lines = [f"{sweep.path}: {len(sweep.units)} units, {sweep.cells} cells, results in {sweep.out}"]
    lines += [f"  {u.name}: {u.cells} cells" for u in sweep.units]
    return "\n".join(lines)


COST_LOG = "sweep-cost.jsonl"
"""One JSON line per sweep run in ``OUT``: its wall time and where the units' time went."""


def record_cost(sweep: Sweep, results: list[UnitResult], wall: float, backend: str, workers: int | None,
                interrupted: bool = False) -> dict:  # fmt: skip
    """Append this run's cost to ``OUT/sweep-cost.jsonl`` (a resumed sweep adds a line: nothing is lost).

    An ``interrupted`` run (Ctrl-C, SIGTERM) records its wall time so far and the units that ended in it;
    the time of the units it was running is in ``wall_s`` but in no stage. ``per_unit`` has each ended unit's
    encoder, seconds and stages, so that a cost can be read per encoder (:func:`encoder_costs`)."""
    import json

    from mvbench import timing
    from mvbench.evaluation.results import provenance

    encoder_of = {u.name: u.encoder for u in sweep.units}
    entry = {**provenance(), "config": str(sweep.path), "encoders": sorted({u.encoder for u in sweep.units}),
             "backend": backend, "workers": workers, "wall_s": wall,
             "units": len(results), "failed": sum(not r.ok for r in results), "interrupted": interrupted,
             "stages": timing.merge(r.timing or {} for r in results),
             "per_unit": [{"unit": r.unit, "encoder": encoder_of.get(r.unit), "ok": r.ok, "seconds": r.seconds,
                           "cells": r.cells, "cells_run": r.cells_run, "stages": r.timing or {}}
                          for r in results]}  # fmt: skip
    path = Path(sweep.out) / COST_LOG
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(entry) + "\n")
    return entry


def read_costs(out: str | Path) -> list[dict]:
    """The cost lines of every run logged in ``OUT/sweep-cost.jsonl`` (none when there is no log)."""
    import json

    path = Path(out) / COST_LOG
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def format_costs(costs: list[dict]) -> str:
    """A sweep resumed over several runs: each run's line, then their summed wall time and stages."""
    from mvbench import timing

    if not costs:
        return "no runs logged"
    lines = [f"{'date':<27}{'commit':<10}{'workers':>8}{'wall s':>10}{'units':>7}  config"]
    for c in costs:
        stop = " (interrupted)" if c.get("interrupted") else ""
        lines.append(f"{c['date']:<27}{c['git_sha'][:8]:<10}{c['workers'] or '-'!s:>8}{c['wall_s']:>10.0f}"
                     f"{c['units']:>7}  {c['config']}{stop}")  # fmt: skip
    wall = sum(c["wall_s"] for c in costs)
    lines.append(f"{len(costs)} runs, {wall:.0f} s ({wall / 3600:.2f} h) of wall time in all; where the time of the "
                 f"units that ended went (summed over workers):")  # fmt: skip
    lines.append(timing.format_report(timing.merge(c["stages"] for c in costs), wall=wall))
    per_encoder = encoder_costs(costs)
    if per_encoder:
        stages = sorted({k for e in per_encoder.values() for k in e["stages"]},
                        key=lambda k: -sum(e["stages"].get(k, 0.0) for e in per_encoder.values()))  # fmt: skip
        lines += ["", "per encoder (the units that ended in runs that logged them; seconds summed over workers):",
                  f"{'encoder':<24}{'units':>6}{'seconds':>10}" + "".join(f"{k:>17}" for k in stages)]  # fmt: skip
        for enc, e in sorted(per_encoder.items(), key=lambda kv: -kv[1]["seconds"]):
            lines.append(f"{enc:<24}{e['units']:>6}{e['seconds']:>10.0f}"
                         + "".join(f"{e['stages'].get(k, 0.0):>17.0f}" for k in stages))  # fmt: skip
    return "\n".join(lines)


def encoder_costs(costs: list[dict]) -> dict[str, dict]:
    """encoder -> {units, seconds, stages: {top stage: seconds}} over the ended units of every cost line that has
    ``per_unit`` (lines written before it existed have none and are left out)."""
    out: dict[str, dict] = {}
    for c in costs:
        for u in c.get("per_unit") or []:
            e = out.setdefault(u["encoder"] or "?", {"units": 0, "seconds": 0.0, "stages": {}})
            e["units"] += 1
            e["seconds"] += float(u["seconds"])
            for k, v in u["stages"].items():
                if "/" not in k:
                    e["stages"][k] = e["stages"].get(k, 0.0) + float(v["s"])
    return out


def cost_projection(sweep: Sweep, costs: list[dict], kept: dict[str, int], workers: int) -> dict:
    """What the rest of ``sweep`` will take at the cost per cell its ended units measured.

    Per encoder, the worker-seconds per computed cell are the seconds of the ended units that computed cells
    (``cells_run`` of their cost lines; lines written before it was recorded are left out) over those cells;
    the cells left (planned minus ``kept``, the encoder's result files in ``OUT``) cost that much each, and the
    sum over encoders divided by ``workers`` is the wall time left. A unit resumed from a part-trained
    checkpoint costs less than a whole one, so the projection leans low while such units dominate; an encoder
    none of whose units has ended is not priced (named in ``unpriced``)."""
    measured: dict[str, list[float]] = {}
    for c in costs:
        for u in c.get("per_unit") or []:
            if u.get("cells_run"):
                m = measured.setdefault(u["encoder"], [0.0, 0])
                m[0] += float(u["seconds"])
                m[1] += int(u["cells_run"])
    rows = []
    for enc in dict.fromkeys(u.encoder for u in sweep.units):
        planned = sum(u.cells for u in sweep.units if u.encoder == enc)
        left = max(planned - kept.get(enc, 0), 0)
        seconds, n = measured.get(enc, (0.0, 0))
        per_cell = seconds / n if n else None
        rows.append({"encoder": enc, "planned": planned, "left": left, "s_per_cell": per_cell,
                     "left_s": None if per_cell is None else left * per_cell})  # fmt: skip
    return {"workers": workers, "rows": rows, "wall_so_far_s": sum(c["wall_s"] for c in costs),
            "left_wall_s": sum(r["left_s"] for r in rows if r["left_s"] is not None) / workers,
            "unpriced": [r["encoder"] for r in rows if r["left"] and r["s_per_cell"] is None]}  # fmt: skip


def format_projection(proj: dict) -> str:
    lines = [f"projection (the worker-seconds per cell measured so far, {proj['workers']} workers):",
             f"{'encoder':<24}{'planned':>8}{'left':>7}{'s/cell':>9}{'left h':>9}"]  # fmt: skip
    for r in proj["rows"]:
        per, left = r["s_per_cell"], r["left_s"]
        lines.append(f"{r['encoder']:<24}{r['planned']:>8}{r['left']:>7}" + (f"{per:>9.0f}" if per is not None else
                     f"{'-':>9}") + (f"{left / 3600 / proj['workers']:>9.2f}" if left is not None else f"{'-':>9}"))  # fmt: skip
    so_far, more = proj["wall_so_far_s"] / 3600, proj["left_wall_s"] / 3600
    tail = f"{so_far:.2f} h logged; the priced rest about {more:.2f} h more, {so_far + more:.2f} h in all"
    if proj["unpriced"]:
        cells = sum(r["left"] for r in proj["rows"] if r["encoder"] in proj["unpriced"])
        tail += f"; not yet priced: {', '.join(proj['unpriced'])} ({cells} cells left)"
    return "\n".join(lines + [tail])


@contextmanager
def _sigterm_interrupts():
    """Within the block, SIGTERM (a session or job scheduler ending the process) raises KeyboardInterrupt, as
    Ctrl-C does, so that the run's cost is recorded before it stops (on the main thread only). Only the first:
    ``timeout`` sends its signal to the command and then to the command's whole process group, so the sweep
    gets it twice, and a second KeyboardInterrupt raised while the first is being handled lost the run's cost
    line; later ones are ignored until the block ends."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one interruption: the cost line is written undisturbed
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def cmd_sweep(args: SweepOptions) -> int:
    """``mvbench sweep``: 0 when every unit finished, 1 when one failed (bad input raises MvbenchError)."""
    from mvbench import timing

    check_backend(args.backend, args.workers, args.address)
    sweep = only_encoders(load_sweep(args.config), args.encoders)
    if args.cost:
        costs = read_costs(sweep.out)
        print(format_costs(costs))
        if costs:
            from mvbench.evaluation.results import read_rows

            kept: dict[str, int] = {}
            for r in read_rows([sweep.out]):
                kept[r["encoder"]] = kept.get(r["encoder"], 0) + 1
            print("\n" + format_projection(cost_projection(sweep, costs, kept, costs[-1].get("workers") or 1)))
        return 0
    print(format_plan(sweep))
    if args.dry_run:
        return 0
    t0 = time.perf_counter()
    ended: list[UnitResult] = []
    with _sigterm_interrupts():
        try:
            results = run_sweep(sweep, args.backend, args.workers, args.address, on_result=ended.append)
        except KeyboardInterrupt:  # a sweep that runs for days is stopped and resumed: keep its cost so far
            record_cost(sweep, ended, time.perf_counter() - t0, args.backend, args.workers, interrupted=True)
            raise
    cost = record_cost(sweep, results, time.perf_counter() - t0, args.backend, args.workers)
    print("where the time went (summed over workers; cached work costs nothing):")
    print(timing.format_report(cost["stages"], wall=cost["wall_s"]))
    failed = [r for r in results if not r.ok]
    for r in failed:
        print(f"failed: {r.unit}: {r.error}")
    cells = sum(r.cells for r in results)
    print(f"{len(results) - len(failed)} of {len(results)} units done, {len(failed)} failed; "
          f"{cells} of {sweep.cells} cells in {Path(sweep.out) / 'cells'}")  # fmt: skip
    print(f"tables: mvbench leaderboard {sweep.out} --out {sweep.out}")
    if failed:
        print(f"tracebacks in {Path(sweep.out) / 'failures'}; re-run the same command to retry the failed units")
    return 1 if failed else 0
