"""The ``mabgrasp`` command line.

Errors from mabgrasp (bad shape file, bad parameter, unreachable cluster, ...)
print one line ``mabgrasp: error: ...`` on stderr and exit with code 2, without a
traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Sequence

from mabgrasp.cli.argtypes import open_unit as _open_unit
from mabgrasp.cli.argtypes import positive_int as _positive_int
from mabgrasp.cli.config_cmd import add_model_arguments
from mabgrasp.cli.plan_args import ArgumentParser as _Parser
from mabgrasp.cli.plan_args import add_plan_arguments
from mabgrasp.errors import ConfigError, MabgraspError


def cmd_plan(args) -> int:
    from pathlib import Path

    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.planning.output import describe_frames, plan_json, shortfall_notice

    cfg = resolve_args(args, default_protocol="stated")
    if args.simulate:
        from mabgrasp.cli.simulate_cmd import check_simulate_option

        check_simulate_option(args, cfg.execution.scheme)
    if args.top is not None and cfg.execution.scheme != "serial":
        raise ConfigError("--top needs the posterior of every arm: use it without --parallel")
    _policy_notice(cfg)
    progress = not args.no_progress and not args.json and sys.stderr.isatty()
    if args.retry_failed and args.out is None:
        raise ConfigError("--retry-failed retries the failures stored in an --out file: give --out")
    specs = [args.shape, *args.more_shapes]
    if len(specs) > 1 or Path(args.shape).is_dir() or args.out is not None:
        from mabgrasp.cli.dataset_cmd import cmd_plan_many

        return cmd_plan_many(args, specs, cfg)
    from mabgrasp.config.build import plan_spec

    problem, result, posterior = plan_spec(cfg, args.shape, progress=progress, address=args.address)
    d = plan_json(problem, result, posterior, top=args.top, pixel_size=args.pixel_size)
    if (notice := shortfall_notice(d, problem.name)) is not None:
        print(notice, file=sys.stderr, flush=True)
    if args.simulate:
        from mabgrasp.cli.simulate_cmd import simulate_after_plan

        simulate_after_plan(args, problem, result, d)
    if args.plot:
        problem.plot(args.plot, result, d, args.shape)
    if args.json:
        from mabgrasp.physics.plans import provenance

        d["shape"] = args.shape
        d.update(provenance(cfg, args.shape))  # what mabgrasp simulate rebuilds it from
        print(json.dumps(d))
    else:
        g = result.grasp or {}
        print(f"shape {problem.name}: best grasp {result.best_arm} of {problem.n_arms}")
        print(
            f"  P_F {result.p_f:.3f}  95% CI [{result.ci_low:.3f}, {result.ci_high:.3f}]"
            " (its own pulls)"
        )
        v = result.verified
        if v is not None:
            print(
                f"  verified P_F {v.p_f:.3f}  {100 * v.level:.0f}% CI [{v.ci_low:.3f}, "
                f"{v.ci_high:.3f}] from {v.pulls} fresh samples (Clopper-Pearson)"
            )
        for line in _grasp_lines(g):
            print(f"  {line}")
        print(
            f"  {result.pulls} pulls by {result.policy} in {result.wall_s:.2f} s "
            f"(stopped by {result.stop_reason})"
        )
        for line in describe_frames(d):
            print(f"  {line}")
        if args.plot:
            print(f"  picture: {args.plot}")
        if args.simulate:
            from mabgrasp.cli.simulate_cmd import describe

            print(f"  {describe(d['simulated'])}")
    return 0


def _policy_notice(cfg) -> None:
    """Say up front when preparing the policy will take long (its own notice)."""
    from mabgrasp.config.build import configured_policy

    msg = configured_policy(cfg).notice()
    if msg:
        print(f"mabgrasp: {msg}", file=sys.stderr, flush=True)


def _gittins_notice(gamma: float, max_n: int | None = None, cache_dir: str | None = None) -> None:
    """Say up front when a Gittins table will take long to build."""
    from mabgrasp.bandits.gittins.cache import build_notice

    msg = build_notice(gamma, max_n, cache_dir)
    if msg:
        print(f"mabgrasp: {msg}", file=sys.stderr, flush=True)


def _grasp_lines(g: dict) -> list[str]:
    """The chosen grasp's geometry as text: planar jaws and contacts (grid
    cells), a 3D gripper pose (metres), or another model's keys as it gives them."""
    if "center" in g and "quaternion" in g:
        q = ", ".join(f"{v:.3f}" for v in g["quaternion"])
        c = ", ".join(f"{1e3 * v:.1f}" for v in g["center"])
        return [
            f"gripper centre ({c}) mm  quaternion [w, x, y, z] [{q}]  "
            f"width {1e3 * g['width']:.1f} mm"
        ]
    if g and not {"j1", "j2", "contacts"} & set(g):
        # Another model's own geometry (the contract's grasp()), as it gives it.
        return ["grasp " + "  ".join(f"{k} {json.dumps(v)}" for k, v in g.items())]
    contacts = [_fmt(c) for c in g["contacts"]] if g.get("contacts") else "none on mean shape"
    return [f"jaws {_fmt(g.get('j1'))} -> {_fmt(g.get('j2'))}  contacts {contacts}"]


def _fmt(p) -> str:
    return "none" if p is None else f"({p[0]:.1f}, {p[1]:.1f})"


def cmd_evaluate(args) -> int:
    import time

    import numpy as np

    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.config.build import configured_problem

    cfg = resolve_args(args)
    proto = cfg.protocol
    problem = configured_problem(cfg, args.shape)
    t = time.perf_counter()
    sampler = problem.sampler(proto.problem.seed, crn=proto.sampling.crn)
    bf = sampler.brute_force(args.samples)
    dt = time.perf_counter() - t
    order = np.argsort(-bf.p_f)[: args.top]
    rows = [
        {"arm": int(k), "p_f": float(bf.p_f[k]), "std_err": float(bf.std_err[k])} for k in order
    ]
    if args.json:
        print(
            json.dumps(
                {
                    "shape": args.shape,
                    "protocol": proto.name,
                    "samples": args.samples,
                    "seconds": dt,
                    "top": rows,
                }
            )
        )
    else:
        print(
            f"{problem.n_arms} grasps x {args.samples} samples in {dt:.2f} s "
            f"({problem.n_arms * args.samples / dt:,.0f} samples/s, protocol {proto.name})"
        )
        for r in rows:
            print(f"  arm {r['arm']:5d}  P_F {r['p_f']:.3f} +- {r['std_err']:.3f}")
    return 0


def cmd_shapes(args) -> int:
    from mabgrasp.planar.shapes import builtin_names

    print("\n".join(builtin_names()))
    return 0


def cmd_blur(args) -> int:
    import dataclasses

    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.config.build import configured_problem

    cfg = resolve_args(args)
    if args.grasps is None:
        # The picture is of the GPIS alone: one candidate is enough to build it.
        proto = cfg.protocol
        proto = proto.replace(problem=dataclasses.replace(proto.problem, n_grasps=1))
        cfg = dataclasses.replace(cfg, protocol=proto)
    problem = configured_problem(cfg, args.shape)
    problem.gpis.save_blur(args.out, title=problem.shape.name)
    print(args.out)
    return 0


def cmd_gittins(args) -> int:
    import time

    from mabgrasp.bandits.gittins.cache import load_table

    for g in args.gamma:
        _gittins_notice(g, args.max_n, args.cache_dir)
        t = time.perf_counter()
        table = load_table(
            g, args.max_n, progress=False if args.no_progress else None, cache_dir=args.cache_dir
        )
        print(
            f"gamma {g}: states alpha+beta <= {table.max_n} ready in "
            f"{time.perf_counter() - t:.1f} s"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mabgrasp", description="Bandit grasp planning under uncertainty.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("plan", help="plan a grasp for one shape (or a folder of shapes)")
    add_plan_arguments(p)
    p.add_argument(
        "--simulate",
        metavar="N",
        type=_positive_int,
        default=None,
        help="also run N lift-and-shake trials of the grasp in MuJoCo "
        '(pip install "mabgrasp[sim]")',
    )
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("evaluate", help="brute-force P_F of every candidate grasp")
    p.add_argument("shape", help="image file or built-in shape name")
    p.add_argument(
        "--samples", type=_positive_int, default=100, help="shape samples per grasp (default 100)"
    )
    p.add_argument(
        "--top", type=_positive_int, default=5, help="grasps of highest P_F to print (default 5)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_model_arguments(p)
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("shapes", help="list the built-in shapes")
    p.set_defaults(func=cmd_shapes)

    p = sub.add_parser("blur", help="save the GPIS-Blur picture of a shape")
    p.add_argument("shape", help="image file or built-in shape name")
    p.add_argument("out", help="PNG file to write")
    add_model_arguments(p)
    p.set_defaults(func=cmd_blur)

    p = sub.add_parser("gittins", help="prebuild and cache Gittins-index tables")
    p.add_argument(
        "--gamma",
        type=_open_unit,
        nargs="+",
        default=[0.98],
        help="discounts to build tables for (default 0.98)",
    )
    p.add_argument(
        "--max-n",
        type=_positive_int,
        default=None,
        help="largest alpha + beta tabulated exactly (default 1000 for gamma <= 0.99)",
    )
    p.add_argument(
        "--cache-dir",
        default=None,
        help="where the tables are cached (default: mabgrasp's cache folder)",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_gittins)

    from mabgrasp.cli.config_cmd import register as register_config

    register_config(sub)
    _add_layer_commands(sub)
    return parser


def _add_layer_commands(sub) -> None:
    """Commands of the job and experiment layers (they import their heavy parts lazily)."""
    from mabgrasp.cli.dataset_cmd import register as register_results
    from mabgrasp.cli.experiment_cmd import register as register_experiments
    from mabgrasp.jobs.commands import register as register_jobs

    register_jobs(sub)
    register_results(sub)
    register_experiments(sub)
    from mabgrasp.cli.simulate_cmd import register as register_physics

    register_physics(sub)


#: Commands that may compile numba kernels (the others never import numba).
_COMPILING = frozenset({"plan", "evaluate", "blur", "gittins", "experiment", "simulate"})


def _stdout_closed() -> int:
    """The reader of stdout went away (``mabgrasp ... | head``): end quietly, as
    Unix tools do, with 128 + SIGPIPE. Later writes, and the flush at exit, go
    to /dev/null instead of raising again."""
    import os

    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    return 141


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mabgrasp`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command in _COMPILING:
            from mabgrasp.cli.compilation import compile_notice, plan_compile_seconds

            with compile_notice(plan_compile_seconds(args)):
                return int(args.func(args) or 0)
        return int(args.func(args) or 0)
    except BrokenPipeError:
        return _stdout_closed()
    except (MabgraspError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"mabgrasp: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mabgrasp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
