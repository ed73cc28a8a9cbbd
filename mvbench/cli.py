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
argv. A config's fields are its command's options (:mod:`mvbench.cli_args`: one line in the dataclass
is the flag, its help, its default and its conversion); the few options that are not config fields
are written out below, each with a comment. Bad input prints one line (``mvbench: error: ...``) and
exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mvbench import checks
from mvbench.cli_args import INTS, NAMES, add_options, to_config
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
    return None if text is None else NAMES.parse(text)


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

        rows = [(name, "built-in" if name in BUILTIN else "plugin", to) for name, to in known_encoders().items()]
    elif args.what == "envs":
        rows = [(s.env_id, s.backend, s.task, s.instruction) for s in TASKS.values()]
    elif args.what == "views":
        rows = [(v.name, json.dumps(v.to_dict())) for v in get_task(args.env).views.values()]
    elif args.what == "jitter":
        rows = [(name, json.dumps(j.to_dict())) for name, j in PRESETS.items()]
    else:
        rows = [(name, str(q)) for name, q in QUALITIES.items()]
    for line in _columns(rows):
        print(line)
    return 0


def _columns(rows: list[tuple[str, ...]]) -> list[str]:
    """Rows of cells as lines, each column but the last as wide as its longest cell (plus one space)."""
    widths = [max(len(cell) for cell in column) for column in zip(*rows)]
    return [" ".join(cell.ljust(w) for cell, w in zip(row[:-1], widths)) + " " + row[-1] for row in rows]


def cmd_render(args) -> int:
    from mvbench.diagnostics.rollout import RenderConfig, render_views_and_rollout

    cfg = to_config(RenderConfig, args)
    # what rollout.py does not check itself: a video of -1 steps, a negative seed, an unwritable path
    if cfg.steps is not None:
        checks.positive_int("--steps", cfg.steps)
    checks.seed("--seed", cfg.seed)
    checks.out_file("--out", cfg.out)
    if cfg.video:
        checks.out_file("--video", cfg.video)
    for path in render_views_and_rollout(cfg):
        print(f"wrote {path}")
    return 0


def cmd_bench(args) -> int:
    from mvbench.diagnostics.bench import BenchConfig, run_bench

    cfg = to_config(BenchConfig, args)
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
    w = max(len(r["encoder"]) for r in [*rows, {"encoder": "encoder"}])
    print(f"{'encoder':{w}s} {'frames/s':>10s}  (64x64, batch {args.batch}, {rows[0]['device']}, "
          f"{rows[0]['torch_threads']} torch threads)")  # fmt: skip
    for r in rows:
        print(f"{r['encoder']:{w}s} {r['frames_per_s']:10.0f}")
    _write_json(args.json, rows)
    return 0


def cmd_collect(args) -> int:
    from mvbench.data.collect import CollectConfig, collect

    root = collect(to_config(CollectConfig, args))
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

    cfg = to_config(PretrainConfig, args)  # --snapshots read first, then --set (as before)
    cfg.encoder_config = parse_settings(args.set)
    out = pretrain(cfg)
    print(f"wrote {out} (model.safetensors, config.json, loss.csv, loss.png)")
    return 0


def cmd_rerender(args) -> int:
    from mvbench.data.collect import rerender

    root = rerender(args.dataset, args.out, views=_views(args.views), jitter=args.jitter, seed=args.seed)
    print(f"wrote {root / 'demos.hdf5'}")
    return 0


def _pretrain_seeds(encoder: str, checkpoints: list[str] | None, text: str | None) -> list[int] | None:
    """The pretraining seeds of default checkpoints to evaluate, or None (given checkpoints, or nothing to pretrain)."""
    from mvbench.train.quick import needs_checkpoint

    if text is None:
        return None if checkpoints or not needs_checkpoint(encoder) else [0]
    if checkpoints:
        raise MvbenchError("give --checkpoint or --pretrain-seeds, not both: --pretrain-seeds picks default checkpoints")
    if not needs_checkpoint(encoder):
        raise MvbenchError(f"--pretrain-seeds: encoder {encoder!r} has nothing to pretrain; leave the flag out")
    return checks.seed_list("--pretrain-seeds", INTS("--pretrain-seeds", text))


def _pretrain_envs(cfg, seeds: list[int] | None, text: str | None) -> str | list[str]:
    """The envs a default checkpoint pretrains on: the evaluated env, or ``--pretrain-envs`` (multi-task)."""
    from mvbench.train.quick import pretrain_envs

    if text is None:
        return cfg.env
    if seeds is None:
        raise MvbenchError("--pretrain-envs picks the data of default checkpoints: leave it out with --checkpoint "
                           f"or an encoder with nothing to pretrain ({cfg.encoder!r})")  # fmt: skip
    return pretrain_envs(cfg.encoder, [e.strip() for e in text.split(",")])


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
    cfg = to_config(EvalConfig, args, checkpoint=given[0])
    seeds = _pretrain_seeds(cfg.encoder, args.checkpoint, args.pretrain_seeds)
    pretrain_on = _pretrain_envs(cfg, seeds, args.pretrain_envs)
    runs = [dataclasses.replace(cfg, checkpoint=c) for c in given]
    for run in runs:
        plan(run)  # every id, number and given checkpoint checked before any work
    rows = []
    if seeds is None:
        for run in runs:
            rows += evaluate(run)
    else:  # one default checkpoint per pretraining seed, each pretrained (or found cached) just before its cells
        for s in seeds:
            ckpt = default_checkpoint(cfg.encoder, pretrain_on, cfg.width, cfg.quality, seed=s)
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

    cfg = to_config(ProbeConfig, args)
    _check_probe(cfg)  # before a default checkpoint is pretrained
    cfg.checkpoint = _checkpoint(cfg.encoder, cfg.checkpoint, cfg.env, 64, "fast")
    print(format_probe(run_probe(cfg)))
    if cfg.out:
        print(f"wrote {cfg.out}")
    return 0


def cmd_leaderboard(args) -> int:
    from mvbench.reports.leaderboard import format_table, load_rows, write_leaderboard

    paths = write_leaderboard(args.dirs, args.out, name=args.name)
    print(format_table(load_rows(args.dirs)))
    for path in paths:
        print(f"wrote {path}")
    return 0


def cmd_claims(args) -> int:
    from mvbench.reports.claims import write_claims

    table, paths = write_claims(args.config, args.out, name=args.name)
    for r in table.to_dict("records"):
        print(f"{r['id']}: {r['verdict']} ({r['reason']})")
    for path in paths:
        print(f"wrote {path}")
    return 0


def cmd_sweep(args) -> int:
    from mvbench.evaluation import sweep

    return sweep.cmd_sweep(to_config(sweep.SweepOptions, args))


def cmd_tasks(args) -> int:
    from mvbench.diagnostics import admission

    return admission.cmd_tasks(to_config(admission.TasksOptions, args))


def build_parser() -> argparse.ArgumentParser:
    """The parser: a command's options are its config's fields (:func:`mvbench.cli_args.add_options`), and the
    options that are not config fields (each marked "explicit") are added here by hand."""
    from mvbench.data.collect import CollectConfig
    from mvbench.diagnostics.admission import TasksOptions
    from mvbench.diagnostics.bench import BenchConfig
    from mvbench.diagnostics.probe import ProbeConfig
    from mvbench.diagnostics.rollout import RenderConfig
    from mvbench.envs.registry import DEFAULT_ENV
    from mvbench.evaluation.evaluate import EvalConfig
    from mvbench.evaluation.sweep import SweepOptions
    from mvbench.train.pretrain import PretrainConfig

    p = _Parser(prog="mvbench", description="Does your encoder still work when the camera moves?")
    sub = p.add_subparsers(dest="command", required=True)

    def command(name: str, help: str, fn, config=None, explicit=None) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help)
        if config is not None:
            add_options(sp, config, explicit)
        sp.set_defaults(fn=fn)
        return sp

    # explicit: ls, bench-encoders, rerender and leaderboard have no config dataclass
    sp = command("ls", "list envs, views, jitter presets, render qualities or encoders", cmd_ls)
    sp.add_argument("what", choices=["envs", "views", "jitter", "quality", "encoders"])
    sp.add_argument("--env", default=DEFAULT_ENV, help=f"whose views `ls views` lists (default {DEFAULT_ENV})")

    command("render", "write a labelled grid of an env's views and an expert rollout video", cmd_render, RenderConfig)

    sp = command("bench", "env steps/s against the backend's own observation path, side by side", cmd_bench,
                 BenchConfig)  # fmt: skip
    sp.add_argument("--json", default=None, help="also write the numbers to this JSON file")  # explicit: output only

    sp = command("bench-encoders", "frozen feature-extraction throughput of every encoder", cmd_bench_encoders)
    sp.add_argument("--encoders", default=None, help="comma-separated ids (default: all registered)")
    sp.add_argument("--batch", type=int, default=256)
    sp.add_argument("--repeats", type=int, default=5)
    sp.add_argument("--device", default="cpu")
    sp.add_argument("--json", default=None)

    command("collect", "record expert demonstrations (robomimic HDF5 layout)", cmd_collect, CollectConfig)

    sp = command("pretrain", "train an encoder on demonstrations (resumable, seeded)", cmd_pretrain, PretrainConfig)
    # explicit: repeatable KEY=VALUE pairs, read into PretrainConfig.encoder_config by parse_settings
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an encoder constructor argument, e.g. --set depth=8 (repeatable; JSON values)")  # fmt: skip

    sp = command("rerender", "re-render a dataset from its stored states, from any viewpoint", cmd_rerender)
    sp.add_argument("--dataset", required=True)
    sp.add_argument("--out", required=True)
    sp.add_argument("--views", default=None, help="new views (default: the dataset's own, exactly reproduced)")
    sp.add_argument("--jitter", default=None, help="jitter for the new views, sampled once per episode")
    sp.add_argument("--seed", type=int, default=0)

    def checkpoints(sp):
        # explicit: several checkpoints (EvalConfig has one; cmd_evaluate runs one config per checkpoint)
        sp.add_argument("--checkpoint", nargs="+", default=None, metavar="DIR",
                        help="encoder checkpoint dir(s), each evaluated in turn (default for pretrainable encoders: "
                        "pretrain one with the CPU defaults, cached)")  # fmt: skip
        # explicit: not a field either; cmd_evaluate picks one default checkpoint per pretraining seed
        sp.add_argument("--pretrain-seeds", default=None,
                        help="comma-separated pretraining seeds of the default checkpoint, each pretrained (cached) "
                        "and evaluated: the unit of replication (default 0)")  # fmt: skip
        sp.add_argument("--pretrain-envs", default=None, metavar="ENV,ENV,...",
                        help="pretrain the default checkpoint once on every listed env's demos (multi-task; "
                        "default: the evaluated env's only)")  # fmt: skip

    command("evaluate", "train policies on frozen features from some views, test them on others", cmd_evaluate,
            EvalConfig, explicit={"checkpoint": checkpoints})  # fmt: skip

    command("probe", "policy-free cross-view diagnostics of a frozen encoder (seconds to minutes)", cmd_probe,
            ProbeConfig)  # fmt: skip

    sp = command("leaderboard", "CSV, Markdown and plots from result directories", cmd_leaderboard)
    sp.add_argument("dirs", nargs="+", help="results directories written by mvbench evaluate")
    sp.add_argument("--out", default="leaderboard", help="where to write the tables (default leaderboard/)")
    sp.add_argument("--name", default="results", help="file name stem (default results)")

    sp = command("claims", "each paper's headline claim against kept result files: claims.md and claims.csv",
                 cmd_claims)  # fmt: skip
    sp.add_argument("config", nargs="?", default="leaderboard/claims.yaml",
                    help="the claims file (default leaderboard/claims.yaml; docs/claims.md)")  # fmt: skip
    sp.add_argument("--out", default="leaderboard", help="where to write claims.md and claims.csv (default leaderboard/)")
    sp.add_argument("--name", default="claims", help="file name stem (default claims)")

    command("sweep", "a config of encoders x envs x views x seeds, local or on Ray", cmd_sweep, SweepOptions)
    command("tasks", "which tasks need the image and can be solved from it: the admission table", cmd_tasks,
            TasksOptions)  # fmt: skip
    return p


INLINE_RASTER_COMMANDS = ("collect", "rerender", "pretrain", "evaluate", "probe", "sweep", "tasks")
"""Commands that render many small frames, where llvmpipe draws faster on the rendering thread
(:func:`mvbench.sim.gl.rasterize_inline`)."""


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv`` None: ``sys.argv``, as the ``mvbench`` command runs it)."""
    if argv is None:  # the process is the mvbench command: pin the kernels before torch runs one (mvbench.host)
        from mvbench.host import pin_dispatch

        pin_dispatch()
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
