"""Measure the timings that README.md and docs/ state, and write each to the JSON file the docs point at.

    python scripts/measure_timings.py mlp-threads      # docs/evaluation.md, "Torch threads"
    python scripts/measure_timings.py blas-threads     # mvbench/diagnostics/probe.py, _one_blas_thread
    python scripts/measure_timings.py diffusion-fit    # mvbench/evaluation/policies/diffusion.py, "Sizes"
    python scripts/measure_timings.py quickstart       # README.md and docs/evaluation.md, the main job's time
    python scripts/measure_timings.py pretrain-threads # mvbench/__init__.py and mvbench/train/quick.py, threads

Each writes ``docs/evidence/timing-<name>.json`` (``--out`` to change the folder) with the machine, the load
average before and after, and what was measured. ``--busy`` keeps the other core busy with a spinning process
while the thread comparisons run (the condition of a shared 2-core machine that the docs describe).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mvbench.host import host_info

ROOT = Path(__file__).resolve().parents[1]


def _spin(stop) -> None:
    while not stop.is_set():
        pass


@contextmanager
def busy_core(enabled: bool, cores: int = 1):
    """``cores`` processes spinning while the block runs (nothing when ``enabled`` is false)."""
    if not enabled:
        yield
        return
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    procs = [ctx.Process(target=_spin, args=(stop,), daemon=True) for _ in range(cores)]
    for proc in procs:
        proc.start()
    time.sleep(0.5)
    try:
        yield
    finally:
        stop.set()
        for proc in procs:
            proc.join(5)


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def mlp_threads(args) -> dict:
    """One BC gradient step (the 768-256-256-4 MLP, batch 256) with 1 and 2 torch threads."""
    import torch

    from mvbench.evaluation.policies.bc import mlp

    net = mlp(768, (256, 256), 4)
    opt = torch.optim.AdamW(net.parameters(), 1e-3)
    x, y = torch.randn(256, 768), torch.randn(256, 4)

    def step():
        opt.zero_grad()
        torch.nn.functional.mse_loss(net(x), y).backward()
        opt.step()

    out = {}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        with busy_core(args.busy):
            out[f"{threads}_thread_ms"] = _median_ms(step, args.repeats)
    return {"what": "median ms per BC gradient step, MLP 768-256-256-4, batch 256", "repeats": args.repeats, **out}


def blas_threads(args) -> dict:
    """One SVD of a 230 x 768 matrix (the probe's size) with 1 and 2 BLAS threads."""
    from threadpoolctl import threadpool_info, threadpool_limits

    a = np.random.default_rng(0).normal(size=(230, 768))
    out = {}
    for threads in (1, 2):
        with threadpool_limits(threads, user_api="blas"), busy_core(args.busy):
            out[f"{threads}_thread_ms"] = _median_ms(lambda: np.linalg.svd(a, full_matrices=False), args.repeats)
    blas = [{k: i.get(k) for k in ("internal_api", "version", "architecture")} for i in threadpool_info()
            if i.get("user_api") == "blas"]  # fmt: skip
    return {"what": "median ms per np.linalg.svd of 230 x 768", "repeats": args.repeats, "blas": blas,
            "openblas_env": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}, **out}  # fmt: skip


def diffusion_fit(args) -> dict:
    """The diffusion policy's default fit (1500 steps) on 50 synthetic demos x 100 steps, features 128."""
    import torch

    from mvbench.evaluation.policies.base import EpisodeFeatures
    from mvbench.evaluation.policies.diffusion import DiffusionPolicy

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    eps = [EpisodeFeatures(rng.normal(size=(100, 128)).astype(np.float32), rng.normal(size=(100, 4)).astype(np.float32),
                           rng.uniform(-1, 1, size=(100, 4)).astype(np.float32)) for _ in range(50)]  # fmt: skip
    policy = DiffusionPolicy(obs_dim=128, proprio_dim=4, action_dim=4)
    steps = args.steps or policy.default_steps
    cpu0, wall0 = time.process_time(), time.perf_counter()
    policy.fit(eps, steps=steps, seed=0)
    return {"what": "DiffusionPolicy.fit at its defaults, one torch thread", "steps": steps,
            "cpu_s": time.process_time() - cpu0, "wall_s": time.perf_counter() - wall0}  # fmt: skip


def quickstart(args) -> dict:
    """The README's main job, ``mvbench evaluate --encoder vipila``, from an empty cache."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "MVBENCH_CACHE": str(Path(tmp) / "cache")}
        cmd = ["mvbench", "evaluate", "--encoder", "vipila", "--out", str(Path(tmp) / "eval")]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if res.returncode:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stderr[-2000:]}")
        from mvbench.evaluation.results import read_rows

        rows = read_rows([str(Path(tmp) / "eval")])
    stages = res.stdout.split("where the time went", 1)[-1].splitlines()[1:] if "where the time went" in res.stdout else []
    return {"what": "wall time of the README's main job from an empty $MVBENCH_CACHE", "command": " ".join(cmd[:4]),
            "wall_s": wall, "success": {r["eval_view"]: r["success"] for r in rows},
            "weights_hash": sorted({r["weights_hash"] for r in rows}),
            "cpu_capability": sorted({r["cpu_capability"] for r in rows}),  # the dispatch the job ran at
            "dispatch_pins": sorted({str(r["host"]["dispatch_pins"]) for r in rows}),
            "stages": [ln for ln in stages if ln.strip() and not ln.startswith("wrote ")]}  # fmt: skip


def pretrain_threads(args) -> dict:
    """``mvbench pretrain --encoder vipila`` for ``--steps`` (default 20) steps on 20 paired ButtonPress demos
    with one thread, and with two under OpenMP's PASSIVE (mvbench's default) and ACTIVE wait policies, on the
    idle machine and with every core kept busy (a sweep with as many workers as cores); wall time of each
    command, start-up included, and the SHA-256 of the weights (the thread count, not the policy, sets them)."""
    import hashlib

    steps = str(args.steps or 20)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        subprocess.run(["mvbench", "collect", "--env", "MultiView-ButtonPress-v0", "--views", "front,wrist", "--jitter",
                        "small", "--episodes", "20", "--out", str(data)], check=True, capture_output=True)  # fmt: skip
        runs = []
        for busy in (False, True):
            with busy_core(busy, cores=os.cpu_count() or 1):
                for threads, policy in (("1", "PASSIVE"), ("2", "PASSIVE"), ("2", "ACTIVE")):
                    out = Path(tmp) / f"ckpt-{busy}-{threads}-{policy}"
                    cmd = ["mvbench", "pretrain", "--encoder", "vipila", "--dataset", str(data), "--steps", steps,
                           "--threads", threads, "--out", str(out)]  # fmt: skip
                    t0 = time.perf_counter()
                    subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, "OMP_WAIT_POLICY": policy})
                    runs.append({"all_cores_busy": busy, "threads": int(threads), "omp_wait_policy": policy,
                                 "wall_s": round(time.perf_counter() - t0, 2),
                                 "weights_sha256": hashlib.sha256((out / "model.safetensors").read_bytes()).hexdigest()})  # fmt: skip
                    print(runs[-1], flush=True)
    return {"what": "mvbench pretrain --encoder vipila wall time by torch threads and OpenMP wait policy", "steps": int(steps),
            "runs": runs}  # fmt: skip


JOBS = {"pretrain-threads": pretrain_threads, "mlp-threads": mlp_threads, "blas-threads": blas_threads, "diffusion-fit": diffusion_fit, "quickstart": quickstart}


def git_sha() -> str:
    try:
        sha = subprocess.check_output(["git", "rev-parse", "HEAD"], cwd=ROOT, text=True).strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD"], cwd=ROOT).returncode != 0
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("job", choices=sorted(JOBS))
    ap.add_argument("--out", default=str(ROOT / "docs" / "evidence"))
    ap.add_argument("--busy", action="store_true", help="keep the other core busy during thread comparisons")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--steps", type=int, help="diffusion-fit: gradient steps (default: the policy's); "
                    "pretrain-threads: pretraining steps (default 20)")
    args = ap.parse_args(argv)
    load0, sha = os.getloadavg(), git_sha()  # the code that runs: read before, not after, a long job
    result = JOBS[args.job](args)
    record = {"job": args.job, "command": "python scripts/measure_timings.py " + " ".join(argv or sys.argv[1:]),
              "git_sha": sha, "date": time.strftime("%Y-%m-%d %H:%M:%S"), "machine": platform.machine(),
              "cpus": os.cpu_count(), "python": platform.python_version(), "host": host_info(), "busy_core": args.busy,
              "loadavg_before": load0, "loadavg_after": os.getloadavg(), **result}  # fmt: skip
    path = Path(args.out) / f"timing-{args.job}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))
    return record


if __name__ == "__main__":
    main()
