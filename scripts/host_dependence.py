"""What makes mvbench's numbers host-dependent, measured on one host by forcing the dispatch levels.

    python scripts/host_dependence.py                 # writes docs/evidence/host-dependence.json
    python scripts/host_dependence.py --steps 20      # a shorter pretraining

torch, oneDNN and MKL each pick vectorised kernels by the CPU's instruction set, and llvmpipe (Mesa's software
renderer) compiles its shaders for the host CPU. Another host is another set of choices, so the same code gives
other bits there. This script cannot borrow a second host; it forces the choices one at a time on this one
and records which change the numbers, at what cost:

- ``pretrain``: ViPILA pretrained ``--steps`` steps on two threads (``mvbench pretrain``): sha256 of the weights;
- ``policy``: a behaviour-cloning policy trained on frozen ``random-cnn`` features (``mvbench evaluate``): sha256
  of the policy's weights and the success it gets;
- ``render``: sha256 of the frames of one expert episode rendered from two views.

Each setting runs in a fresh process with its own empty ``MVBENCH_CACHE`` (features and demos are recomputed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = "MultiView-ButtonPress-v0"

#: The settings compared: name -> environment variables. ``portable`` is mvbench.host.PORTABLE_DISPATCH.
SETTINGS = {
    "native": {},
    "native-again": {},
    "aten-avx2": {"ATEN_CPU_CAPABILITY": "avx2"},
    "aten-onednn-avx2": {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"},
    "portable": None,  # filled from mvbench.host below
    "portable-again": None,
    "llvmpipe-128": {"LP_NATIVE_VECTOR_WIDTH": "128"},
}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def child(steps: int, out: Path) -> dict:
    """The three workloads in this process (its environment is the setting); returns their hashes and times."""
    import gymnasium as gym
    import numpy as np

    import mvbench  # noqa: F401
    from mvbench.data.collect import CollectConfig, collect
    from mvbench.evaluation.evaluate import EvalConfig, evaluate
    from mvbench.host import host_info
    from mvbench.train.pretrain import PretrainConfig, pretrain

    res = {"host": host_info()}
    env = gym.make(ENV, views=["front", "wrist"], jitter="small")
    from mvbench.envs.spec import expert_for

    obs, info = env.reset(seed=0)
    h, expert, done, t0 = hashlib.sha256(), expert_for(env), False, time.perf_counter()
    while not done:
        for v in ("front", "wrist"):
            h.update(np.ascontiguousarray(obs["pixels"][v]).tobytes())
        obs, _, term, trunc, info = env.step(expert(obs, info))
        done = term or trunc
    env.close()
    res["render"] = {"frames_sha": h.hexdigest()[:16], "wall_s": time.perf_counter() - t0}

    data = out / "demos"
    collect(CollectConfig(env=ENV, episodes=4, out=str(data), views=["front", "wrist"], jitter="small"), progress=False)
    t0 = time.perf_counter()
    ckpt = pretrain(PretrainConfig(encoder="vipila", dataset=str(data), out=str(out / "vipila"), steps=steps, seed=0,
                                   device="cpu", threads=2), progress=False)  # fmt: skip
    res["pretrain"] = {"weights_sha": _sha(ckpt / "model.safetensors"), "wall_s": time.perf_counter() - t0,
                       "steps": steps}  # fmt: skip

    t0 = time.perf_counter()
    rows = evaluate(EvalConfig(encoder="random-cnn", env=ENV, train_views="front", eval_views="front", demos=5,
                               episodes=5, budget=300, out=str(out / "eval")))  # fmt: skip
    policies = sorted((out / "eval").rglob("*.safetensors"))
    res["policy"] = {"weights_sha": hashlib.sha256(b"".join(p.read_bytes() for p in policies)).hexdigest()[:16],
                     "files": len(policies), "success": rows[0]["success"], "wall_s": time.perf_counter() - t0}  # fmt: skip
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10, help="ViPILA pretraining steps (default 10)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "evidence" / "host-dependence.json"))
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print("RESULT " + json.dumps(child(args.steps, Path(args.child))))
        return {}

    from mvbench.evaluation.results import git_sha
    from mvbench.host import PORTABLE_DISPATCH

    SETTINGS["portable"] = SETTINGS["portable-again"] = dict(PORTABLE_DISPATCH)
    runs = {}
    for name, extra in SETTINGS.items():
        with tempfile.TemporaryDirectory() as tmp:
            env = {k: v for k, v in os.environ.items() if k not in (*PORTABLE_DISPATCH, "LP_NATIVE_VECTOR_WIDTH")}
            env.update(extra, MVBENCH_CACHE=str(Path(tmp) / "cache"))
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, __file__, "--steps", str(args.steps), "--child", tmp], env=env,
                                  capture_output=True, text=True)  # fmt: skip
            line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
            if proc.returncode != 0 or not line:
                raise SystemExit(f"setting {name} failed:\n{proc.stderr[-3000:]}")
            runs[name] = {"env": extra, **json.loads(line[-1][7:]), "process_wall_s": time.perf_counter() - t0}
            r = runs[name]
            print(f"{name:18s} capability {r['host']['cpu_capability']:8s} render {r['render']['frames_sha']} "
                  f"pretrain {r['pretrain']['weights_sha']} ({r['pretrain']['wall_s']:.1f} s) policy "
                  f"{r['policy']['weights_sha']} success {r['policy']['success']:.2f} ({r['policy']['wall_s']:.1f} s)")

    def same(a: str, b: str, what: str) -> bool:
        key = "frames_sha" if what == "render" else "weights_sha"
        return runs[a][what][key] == runs[b][what][key]

    verdict = {what: {name: same("native", name, what) for name in runs if name != "native"}
               for what in ("render", "pretrain", "policy")}  # fmt: skip
    verdict["portable_repeats"] = {w: same("portable", "portable-again", w) for w in ("render", "pretrain", "policy")}

    def wall(name: str, what: str) -> float:  # the mean of a setting and its repeat
        return (runs[name][what]["wall_s"] + runs[f"{name}-again"][what]["wall_s"]) / 2

    cost = {w: wall("portable", w) / wall("native", w) for w in ("pretrain", "policy")}
    record = {"command": "python scripts/host_dependence.py " + " ".join(argv or sys.argv[1:]), "git_sha": git_sha(),
              "date": time.strftime("%Y-%m-%d %H:%M:%S"), "host": runs["native"]["host"], "env": ENV,
              "same_as_native": verdict, "portable_over_native_wall": cost,
              "loadavg_after": os.getloadavg(), "runs": runs}  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps({"same_as_native": verdict, "portable_over_native_wall": cost}, indent=2))
    print(f"wrote {args.out}")
    return record


if __name__ == "__main__":
    main()
