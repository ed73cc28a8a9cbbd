"""The ``mvbench`` command.

    mvbench ls envs|views|jitter|quality|encoders
    mvbench render --env MultiView-PickPlace-v0 --jitter small --out runs/views.png --video runs/rollout.mp4
    mvbench bench --env MultiView-PickPlace-v0 --views front,left,right,top
    mvbench bench-encoders [--encoders pixels,random-cnn] [--batch 256]
    mvbench collect --env MultiView-PickPlace-v0 --episodes 50 --out data/pickplace [--mode unpaired]
    mvbench rerender --dataset data/pickplace --out data/pickplace-left --views left --jitter medium
    mvbench pretrain --encoder mae --dataset data/pickplace --steps 1500 --out runs/mae
    mvbench evaluate --encoder vipila            # the quick preset (docs/evaluation.md)
    mvbench evaluate --encoder random-cnn --env MultiView-ButtonPress-v0 --train-views front \
        --eval-views front,front@+30,left --protocol bc --seeds 0,1 --out runs/eval
    mvbench leaderboard runs/eval --out leaderboard/
    mvbench evaluate --encoder vipila --pretrain-seeds 0,1,2    # replicate over pretraining seeds
    mvbench sweep leaderboard/sweeps/smoke.yaml [--backend local|ray] [--address ADDR] [--workers N] [--dry-run]
    mvbench probe --encoder random-cnn --views front,left,wrist

Every subcommand builds a typed config and calls a library function, so tests call those without
argv. Bad input prints one line (``mvbench: error: ...``) and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mvbench import checks
from mvbench.errors import MvbenchError


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (``mvbench: error: ...``) like every other bad input.

    argparse's default prints the whole usage block before the error, which buries the one line
    that says what was wrong; ``--help`` still shows the usage.
    """

    def error(self, message: str):
        sub = self.prog.partition(" ")[2]  # "render" for "mvbench render"; "" for the top level
        self.exit(2, f"mvbench: error: {sub + ': ' if sub else ''}{message} (see `{self.prog} --help`)\n")


def _views(text: str | None) -> list[str] | None:
    return None if text is None else [v.strip() for v in text.split(",") if v.strip()]


def _json_path(path: str | None) -> None:
    """``--json`` is written after minutes of measuring: refuse a directory or an unwritable place first."""
    if path:
        checks.out_file("--json", path)


def _write_json(path: str | None, obj) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(obj, indent=2))


def cmd_ls(args) -> int:
    from mvbench.envs.registry import TASKS, get_task
    from mvbench.sim.jitter import PRESETS
    from mvbench.sim.render import QUALITIES

    if args.what == "encoders":
        from mvbench.encoders.registry import BUILTIN, known_encoders

        for name, target in known_encoders().items():
            print(f"{name:14s} {'built-in' if name in BUILTIN else 'plugin  '} {target}")
        return 0
    if args.what == "envs":
        for spec in TASKS.values():
            print(f"{spec.env_id:28s} {spec.backend:10s} {spec.task:18s} {spec.instruction}")
    elif args.what == "views":
        for v in get_task(args.env).views.values():
            print(f"{v.name:8s} {json.dumps(v.to_dict())}")
    elif args.what == "jitter":
        for name, j in PRESETS.items():
            print(f"{name:16s} {json.dumps(j.to_dict())}")
    else:
        for name, q in QUALITIES.items():
            print(f"{name:6s} {q}")
    return 0


def cmd_render(args) -> int:
    from mvbench.diagnostics.rollout import RenderConfig, render_views_and_rollout

    # what rollout.py does not check itself: a video of -1 steps, a negative seed, an unwritable path
    if args.steps is not None:
        checks.positive_int("--steps", args.steps)
    checks.seed("--seed", args.seed)
    checks.out_file("--out", args.out)
    if args.video:
        checks.out_file("--video", args.video)
    cfg = RenderConfig(env=args.env, views=_views(args.views), jitter=args.jitter, seed=args.seed,
                       quality=args.quality, out=args.out, video=args.video or None, steps=args.steps,
                       width=args.width, height=args.height)  # fmt: skip
    for path in render_views_and_rollout(cfg):
        print(f"wrote {path}")
    return 0


def cmd_bench(args) -> int:
    from mvbench.diagnostics.bench import BenchConfig, run_bench

    cfg = BenchConfig(env=args.env, views=_views(args.views), width=args.width, height=args.height,
                      steps=args.steps, baseline_steps=args.baseline_steps, rounds=args.rounds,
                      quality=args.quality, seed=args.seed, render_threads=args.threads)  # fmt: skip
    _json_path(args.json)
    res = run_bench(cfg)
    print(f"{res['env']}, {len(res['views'].split(','))} views ({res['views']}) at {res['resolution']}, "
          f"quality={res['quality']}, MUJOCO_GL={res['gl_backend']}, "
          f"{res['render_threads']} render thread(s) on {res['cpu_count']} cores")  # fmt: skip
    print(f"  mvbench : {res['mvbench_steps_per_s']:8.1f} env steps/s  ({res['mvbench_steps']} steps)")
    if res["baseline"] is not None:
        print(f"  baseline: {res['baseline_steps_per_s']:8.2f} env steps/s  ({res['baseline_steps']} steps, "
              f"{res['baseline']})")  # fmt: skip
        print(f"  ratio   : {res['ratio']:.1f}x")
    ms = res["mvbench_ms_per_step"]
    theirs = "" if res["baseline"] is None else f"; the baseline's: {res['baseline_ms_per_step']:.0f} ms"
    print(f"  mvbench's step: {sum(ms.values()):.1f} ms = physics {ms['physics']:.1f} + render {ms['render']:.1f} "
          f"+ other {ms['other']:.1f}{theirs}")  # fmt: skip
    _write_json(args.json, res)
    return 0


def cmd_bench_encoders(args) -> int:
    from mvbench.diagnostics.encoder_bench import run

    _json_path(args.json)
    rows = run(_views(args.encoders), batch=args.batch, repeats=args.repeats, device=args.device)
    print(f"{'encoder':14s} {'frames/s':>10s}  (64x64, batch {args.batch}, {rows[0]['device']}, "
          f"{rows[0]['torch_threads']} torch threads)")  # fmt: skip
    for r in rows:
        print(f"{r['encoder']:14s} {r['frames_per_s']:10.0f}")
    _write_json(args.json, rows)
    return 0


def cmd_collect(args) -> int:
    from mvbench.data.collect import CollectConfig, collect

    cfg = CollectConfig(env=args.env, episodes=args.episodes, out=args.out, views=_views(args.views),
                        jitter=args.jitter, mode=args.mode, seed=args.seed, width=args.width,
                        height=args.height, quality=args.quality, shake=args.shake)  # fmt: skip
    root = collect(cfg)
    print(f"wrote {root / 'demos.hdf5'}")
    return 0


def parse_settings(items: list[str]) -> dict:
    """``["depth=8", "terms=all", "channels=[64,128]"]`` -> a dict; values are JSON where they parse, else strings."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise MvbenchError(f"--set takes KEY=VALUE, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def cmd_pretrain(args) -> int:
    from mvbench.train.pretrain import PretrainConfig, pretrain

    cfg = PretrainConfig(encoder=args.encoder, dataset=args.dataset, out=args.out, steps=args.steps, seed=args.seed,
                         device=args.device, batch_size=args.batch_size, lr=args.lr,
                         checkpoint_every=args.checkpoint_every, preset=args.preset, threads=args.threads,
                         snapshots=tuple(_seeds(args.snapshots, "--snapshots")),
                         encoder_config=parse_settings(args.set))  # fmt: skip
    out = pretrain(cfg)
    print(f"wrote {out} (model.safetensors, config.json, loss.csv, loss.png)")
    return 0


def cmd_rerender(args) -> int:
    from mvbench.data.collect import rerender

    root = rerender(args.dataset, args.out, views=_views(args.views), jitter=args.jitter, seed=args.seed)
    print(f"wrote {root / 'demos.hdf5'}")
    return 0


def _seeds(text: str, flag: str = "--seeds") -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise MvbenchError(f"{flag} must be comma-separated integers, got {text!r}") from None


def _pretrain_seeds(encoder: str, checkpoints: list[str] | None, text: str | None) -> list[int] | None:
    """The pretraining seeds of default checkpoints to evaluate, or None (given checkpoints, or nothing to pretrain)."""
    from mvbench.train.quick import needs_checkpoint

    if text is None:
        return None if checkpoints or not needs_checkpoint(encoder) else [0]
    if checkpoints:
        raise MvbenchError("give --checkpoint or --pretrain-seeds, not both: --pretrain-seeds picks default checkpoints")
    if not needs_checkpoint(encoder):
        raise MvbenchError(f"--pretrain-seeds: encoder {encoder!r} has nothing to pretrain; leave the flag out")
    return checks.seed_list("--pretrain-seeds", _seeds(text, "--pretrain-seeds"))


def _checkpoint(encoder: str, checkpoint: str | None, env: str, width: int, quality: str) -> str | None:
    """The given checkpoint, or for a pretrainable encoder without one, its cached default."""
    from mvbench.train.quick import default_checkpoint, needs_checkpoint

    if checkpoint or not needs_checkpoint(encoder):
        return checkpoint
    return str(default_checkpoint(encoder, env, width, quality))


def cmd_evaluate(args) -> int:
    import dataclasses

    from mvbench import timing
    from mvbench.evaluation.evaluate import EvalConfig, evaluate, plan
    from mvbench.reports.leaderboard import format_table, write_leaderboard
    from mvbench.train.quick import default_checkpoint

    t0 = time.perf_counter()
    timing.reset()
    given = args.checkpoint or [None]
    if len(set(given)) < len(given):
        raise MvbenchError(f"--checkpoint repeats a directory in {' '.join(given)}; give each once")
    cfg = EvalConfig(encoder=args.encoder, checkpoint=given[0], env=args.env, train_views=args.train_views,
                     eval_views=args.eval_views, train_jitter=args.train_jitter, eval_jitter=args.eval_jitter,
                     protocol=args.protocol, demos=args.demos, episodes=args.episodes, seeds=_seeds(args.seeds),
                     budget=args.budget, curve=args.curve, prompt_views=args.prompt_views, prompt_k=args.prompt_k, width=args.width,
                     quality=args.quality, out=args.out, threads=args.threads)  # fmt: skip
    seeds = _pretrain_seeds(cfg.encoder, args.checkpoint, args.pretrain_seeds)
    runs = [dataclasses.replace(cfg, checkpoint=c) for c in given]
    for run in runs:
        plan(run)  # every id, number and given checkpoint checked before any work
    rows = []
    if seeds is None:
        for run in runs:
            rows += evaluate(run)
    else:  # one default checkpoint per pretraining seed, each pretrained (or found cached) just before its cells
        for s in seeds:
            ckpt = default_checkpoint(cfg.encoder, cfg.env, cfg.width, cfg.quality, seed=s)
            rows += evaluate(dataclasses.replace(cfg, checkpoint=str(ckpt)))
    print(format_table(rows))
    draws = len({r["weights_hash"] for r in rows}), len(cfg.seeds)
    if draws[0] * draws[1] == 1:
        what = "pretraining seed and one policy seed" if seeds or args.checkpoint else "policy seed"
        print(f"note: one draw (one {what}): a ranking from one draw is not a verdict; replicate with "
              f"{'--pretrain-seeds 0,1,2 and ' if seeds or args.checkpoint else ''}--seeds 0,1,2, "
              "or run mvbench sweep (docs/sweeps.md); the published leaderboard over 5 pretraining seeds is "
              "leaderboard/published.md")  # fmt: skip
    print("where the time went (this process; cached work costs nothing):")
    print(timing.format_report(timing.snapshot(), wall=time.perf_counter() - t0))
    paths = write_leaderboard([cfg.out], cfg.out)
    print(f"wrote {len(rows)} cells to {Path(cfg.out) / 'cells'}; tables: {', '.join(str(p) for p in paths[:3])}")
    return 0


def _check_probe(cfg) -> None:
    """Everything the probe will refuse, and what it does not check itself (seed, --json, the encoder's
    views and image size), before any pretraining or collection."""
    from mvbench.diagnostics.probe import _validate
    from mvbench.evaluation.frozen import check_input

    views = _validate(cfg)
    checks.seed("--seed", cfg.seed)
    _json_path(cfg.out)
    check_input(cfg.encoder, cfg.checkpoint, views, None)  # any size: the probe renders at the encoder's


def cmd_probe(args) -> int:
    from mvbench.diagnostics.probe import ProbeConfig, format_probe, run_probe

    cfg = ProbeConfig(encoder=args.encoder, checkpoint=args.checkpoint, env=args.env, views=_views(args.views),
                      episodes=args.episodes, jitter=args.jitter, seed=args.seed, frames=args.frames, out=args.json)  # fmt: skip
    _check_probe(cfg)  # before a default checkpoint is pretrained
    cfg.checkpoint = _checkpoint(cfg.encoder, cfg.checkpoint, cfg.env, 64, "fast")
    print(format_probe(run_probe(cfg)))
    if args.json:
        print(f"wrote {args.json}")
    return 0


def cmd_leaderboard(args) -> int:
    from mvbench.reports.leaderboard import format_table, load_rows, write_leaderboard

    paths = write_leaderboard(args.dirs, args.out, name=args.name)
    print(format_table(load_rows(args.dirs)))
    for path in paths:
        print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from mvbench.envs.registry import DEFAULT_ENV

    p = _Parser(prog="mvbench", description="Does your encoder still work when the camera moves?")
    sub = p.add_subparsers(dest="command", required=True)

    def env_args(sp, views_help="comma-separated view names (default: all of the env's)"):
        sp.add_argument("--env", default=DEFAULT_ENV, help=f"env id (default {DEFAULT_ENV}; see `mvbench ls envs`)")
        sp.add_argument("--views", default=None, help=views_help)
        sp.add_argument("--width", type=int, default=64)
        sp.add_argument("--height", type=int, default=64)
        sp.add_argument("--quality", default="fast", help="render quality: fast (default) or full")
        sp.add_argument("--seed", type=int, default=0)

    sp = sub.add_parser("ls", help="list envs, views, jitter presets, render qualities or encoders")
    sp.add_argument("what", choices=["envs", "views", "jitter", "quality", "encoders"])
    sp.add_argument("--env", default=DEFAULT_ENV, help=f"whose views `ls views` lists (default {DEFAULT_ENV})")
    sp.set_defaults(fn=cmd_ls)

    sp = sub.add_parser("render", help="write a labelled grid of an env's views and an expert rollout video")
    env_args(sp)
    sp.add_argument("--jitter", default="none", help="preset (`mvbench ls jitter`) or 'azimuth=-10:10,...'")
    sp.add_argument("--out", default="runs/views.png", help="PNG of the views after reset")
    sp.add_argument("--video", default="runs/rollout.mp4", help="MP4 or GIF of an expert rollout ('' to skip)")
    sp.add_argument("--steps", type=int, default=None, help="rollout length cap (default: the env's horizon)")
    sp.set_defaults(fn=cmd_render)

    sp = sub.add_parser("bench", help="env steps/s against the backend's own observation path, side by side")
    env_args(sp, "comma-separated orbit views (default front,left,right,top)")
    sp.add_argument("--steps", type=int, default=200, help="mvbench steps per round")
    sp.add_argument("--baseline-steps", type=int, default=20, help="baseline steps per round")
    sp.add_argument("--rounds", type=int, default=3)
    sp.add_argument(
        "--threads", type=int, default=None, help="mvbench render threads (default: one per view, up to the cores)"
    )
    sp.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    sp.set_defaults(fn=cmd_bench)

    sp = sub.add_parser("bench-encoders", help="frozen feature-extraction throughput of every encoder")
    sp.add_argument("--encoders", default=None, help="comma-separated ids (default: all registered)")
    sp.add_argument("--batch", type=int, default=256)
    sp.add_argument("--repeats", type=int, default=5)
    sp.add_argument("--device", default="cpu")
    sp.add_argument("--json", default=None)
    sp.set_defaults(fn=cmd_bench_encoders)

    sp = sub.add_parser("collect", help="record expert demonstrations (robomimic HDF5 layout)")
    env_args(sp)
    sp.add_argument("--episodes", type=int, default=10)
    sp.add_argument("--out", required=True)
    sp.add_argument("--jitter", default="none")
    sp.add_argument("--mode", default="paired", help="paired (all views every step) or unpaired (one view per episode)")
    sp.add_argument("--shake", type=float, default=0.0, help="per-step random walk std (deg) of mounted cameras")
    sp.set_defaults(fn=cmd_collect)

    sp = sub.add_parser("pretrain", help="train an encoder on demonstrations (resumable, seeded)")
    sp.add_argument("--encoder", required=True, help="encoder id (`mvbench ls encoders`)")
    sp.add_argument("--dataset", required=True, help="a directory written by mvbench collect")
    sp.add_argument("--out", required=True, help="checkpoint directory")
    sp.add_argument("--steps", type=int, default=None, help="default: the method's CPU default")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--batch-size", type=int, default=None)
    sp.add_argument("--lr", type=float, default=None)
    sp.add_argument("--checkpoint-every", type=int, default=250)
    sp.add_argument("--device", default="auto", help="auto (a GPU when present), cpu or cuda")
    sp.add_argument("--preset", default="cpu", help="cpu (the defaults: minutes on 2 cores) or gpu (closer to the paper)")
    sp.add_argument("--threads", type=int, default=None,
                    help="torch threads (default: torch's, one per core); the weights depend on it")
    sp.add_argument("--snapshots", default="", metavar="STEPS",
                    help="comma-separated steps at which OUT/step-N is also written: the checkpoint an N-step run "
                    "ends with (a pretraining-budget curve from one run)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an encoder constructor argument, e.g. --set depth=8 (repeatable; JSON values)")
    sp.set_defaults(fn=cmd_pretrain)

    sp = sub.add_parser("rerender", help="re-render a dataset from its stored states, from any viewpoint")
    sp.add_argument("--dataset", required=True)
    sp.add_argument("--out", required=True)
    sp.add_argument("--views", default=None, help="new views (default: the dataset's own, exactly reproduced)")
    sp.add_argument("--jitter", default=None, help="jitter for the new views, sampled once per episode")
    sp.add_argument("--seed", type=int, default=0)
    sp.set_defaults(fn=cmd_rerender)

    from mvbench.evaluation.evaluate import EvalConfig
    from mvbench.evaluation.policies import PROTOCOLS

    d = EvalConfig(encoder="")
    sp = sub.add_parser("evaluate", help="train policies on frozen features from some views, test them on others")
    sp.add_argument(
        "--encoder", required=True, help="encoder id (`mvbench ls encoders`), module:Class or file.py:Class"
    )
    sp.add_argument(
        "--checkpoint",
        nargs="+",
        default=None,
        metavar="DIR",
        help="encoder checkpoint dir(s), each evaluated in turn (default for pretrainable encoders: pretrain one "
        "with the CPU defaults, cached)",
    )
    sp.add_argument(
        "--pretrain-seeds",
        default=None,
        help="comma-separated pretraining seeds of the default checkpoint, each pretrained (cached) and evaluated: "
        "the unit of replication (default 0)",
    )
    sp.add_argument("--env", default=d.env, help=f"env id (default {d.env})")
    sp.add_argument("--train-views", default=None, help="view sets to train on (default: the task's, e.g. front)")
    sp.add_argument(
        "--eval-views",
        default=None,
        help="view sets to evaluate on, one cell each; v@+30 turns view v by 30 deg (default: the task's, e.g. "
        "front,front@+10,front@+20,front@+30,left; navigation ego,ego@+10,ego@+20,ego@+30)",
    )
    sp.add_argument("--train-jitter", default=d.train_jitter)
    sp.add_argument("--eval-jitter", default=d.eval_jitter)
    sp.add_argument("--protocol", default=d.protocol, help=f"one of {', '.join(PROTOCOLS)} (default {d.protocol})")
    sp.add_argument("--demos", type=int, default=d.demos, help=f"expert demos to train on (default {d.demos})")
    sp.add_argument(
        "--episodes", type=int, default=d.episodes, help=f"evaluation episodes per cell (default {d.episodes})"
    )
    sp.add_argument("--seeds", default=",".join(map(str, d.seeds)), help="comma-separated run seeds (default 0)")
    sp.add_argument("--budget", type=int, default=None, help="policy gradient steps (default: the protocol's)")
    sp.add_argument("--curve", type=int, default=0, help="also evaluate N policy checkpoints (AUC, max, last-4)")
    sp.add_argument("--prompt-views", default=d.prompt_views, help="latent-prompt: prompt views (first: training)")
    sp.add_argument("--prompt-k", type=int, default=d.prompt_k,
                    help=f"latent-prompt: frames between the two prompt frames of a latent action (default {d.prompt_k})")
    sp.add_argument("--width", type=int, default=d.width, help="square image size")
    sp.add_argument("--quality", default=d.quality)
    sp.add_argument("--threads", type=int, default=d.threads, help="torch threads (default 1)")
    sp.add_argument("--out", default=d.out, help=f"results directory (default {d.out})")
    sp.set_defaults(fn=cmd_evaluate)

    from mvbench.diagnostics.probe import ProbeConfig

    pd_ = ProbeConfig(encoder="")
    sp = sub.add_parser("probe", help="policy-free cross-view diagnostics of a frozen encoder (seconds to minutes)")
    sp.add_argument(
        "--encoder", required=True, help="encoder id (`mvbench ls encoders`), module:Class or file.py:Class"
    )
    sp.add_argument("--checkpoint", default=None, help="encoder checkpoint dir (default as for evaluate)")
    sp.add_argument("--env", default=pd_.env, help=f"env id (default {pd_.env})")
    sp.add_argument("--views", default=None, help="comma-separated views (default: all of the env's)")
    sp.add_argument("--episodes", type=int, default=pd_.episodes, help="paired expert episodes (cached)")
    sp.add_argument("--jitter", default=pd_.jitter)
    sp.add_argument("--seed", type=int, default=pd_.seed)
    sp.add_argument("--frames", type=int, default=pd_.frames, help="frames subsampled for the metrics")
    sp.add_argument("--json", default=None, help="also write the results to this JSON file")
    sp.set_defaults(fn=cmd_probe)

    sp = sub.add_parser("leaderboard", help="CSV, Markdown and plots from result directories")
    sp.add_argument("dirs", nargs="+", help="results directories written by mvbench evaluate")
    sp.add_argument("--out", default="leaderboard", help="where to write the tables (default leaderboard/)")
    sp.add_argument("--name", default="results", help="file name stem (default results)")
    sp.set_defaults(fn=cmd_leaderboard)

    from mvbench.evaluation.sweep import add_parser as add_sweep_parser

    add_sweep_parser(sub)
    return p


INLINE_RASTER_COMMANDS = ("collect", "rerender", "pretrain", "evaluate", "probe", "sweep")
"""Commands that render many small frames, where llvmpipe draws faster on the rendering thread
(:func:`mvbench.sim.gl.rasterize_inline`)."""


def main(argv: list[str] | None = None) -> int:
    try:
        try:
            args = build_parser().parse_args(argv)  # builds from config defaults: imports mvbench's modules
        except SystemExit as exc:  # --help (0) or a bad argument (2, already printed): a status, not an exit
            return exc.code if isinstance(exc.code, int) else 2
        if args.command in INLINE_RASTER_COMMANDS:
            from mvbench.sim.gl import rasterize_inline

            rasterize_inline()
        return args.fn(args)
    except MvbenchError as exc:  # also a bad MUJOCO_GL, raised when the renderer is first imported
        print(f"mvbench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mvbench: interrupted; re-run the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
