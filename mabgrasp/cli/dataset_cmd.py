"""``mabgrasp plan`` of many objects, and ``mabgrasp results summary``.

``mabgrasp plan DIR|FILE...`` with more than one object plans each object as a
Ray task (see :mod:`mabgrasp.dataset.run`); this module turns the command's
options into a :class:`~mabgrasp.dataset.tasks.PlanConfig`, prints one line per
object (or one JSON object) and the closing summary. Ray is imported only when
more than one object is left to plan (or ``--address`` names a cluster).
"""

from __future__ import annotations

import json
import sys

from mabgrasp.errors import ConfigError

__all__ = ["cmd_plan_many", "register"]


def _config(cfg):
    from mabgrasp.dataset.tasks import PlanConfig

    return PlanConfig.from_resolved(cfg)


def _item(out) -> dict:
    from mabgrasp.dataset.run import display_name

    if out.ok:
        d = dict(out.result)
    else:
        d = {"stop_reason": "failed", "error_type": out.error_type, "error": out.error}
    d.update(
        shape=display_name(out.task.path), path=out.task.path, node=out.node, object_s=out.wall_s
    )
    return d


def cmd_plan_many(args, specs: list[str], cfg) -> int:
    """Plan every object of ``specs`` (folders, files, built-in names) on Ray,
    each under ``cfg`` (a :class:`~mabgrasp.config.resolve.ResolvedConfig`).

    Returns 0 when every object was planned, 1 when some failed, in this run
    or in an earlier one whose failure was not retried (``--retry-failed``).
    """
    if args.plot:
        raise ConfigError("--plot draws one object; plan a single shape to plot it")
    if cfg.execution.scheme != "serial":
        raise ConfigError(
            "--parallel (execution.scheme) splits one object's plan; with many "
            "objects each object is already a Ray task (drop --parallel)"
        )
    import contextlib

    from mabgrasp.dataset.run import RunCounts, display_name, plan_many
    from mabgrasp.planning.output import shortfall_notice

    progress = not args.no_progress and not args.json and sys.stderr.isatty()
    items = {}
    failures = []
    counts = RunCounts()
    planned = 0
    run = plan_many(
        specs,
        _config(cfg),
        address=args.address,
        workers=args.workers,
        store=args.out,
        progress=progress,
        retry_failed=args.retry_failed,
        counts=counts,
    )
    # Closed on any way out (Ctrl-C, SIGTERM's SystemExit): Ray and its temp dir first.
    with contextlib.closing(run):
        for out in run:
            name = display_name(out.task.path)
            if out.ok:
                planned += 1
                if (notice := shortfall_notice(out.result, name)) is not None:
                    print(notice, file=sys.stderr, flush=True)
            else:
                failures.append((out.task.index, f"{name}: {out.error_type}: {out.error}"))
            if args.json:
                items[out.task.index] = _item(out)
            elif out.ok:
                d = out.result
                line = (
                    f"{name}: arm {d['best_arm']} p_f {d['p_f']:.3f} "
                    f"[{d['ci_low']:.3f}, {d['ci_high']:.3f}]"
                )
                # Above the bar, not through it.
                _tqdm_write(line) if progress else print(line)
    failed = len(failures)
    failures = [f for _, f in sorted(failures)]  # input order, not completion order
    summary = f"{planned} planned, {failed} failed"
    if counts.skipped:
        summary += f", {counts.skipped} already in {args.out}"
    if failures:
        summary += ": " + failures[0]
    lines = [summary, *(f"  failed: {f}" for f in failures[1:])]
    if counts.stored_failures:
        n = counts.stored_failures
        lines.append(
            f"{n} object{'s' if n != 1 else ''} failed in an earlier run and "
            f"{'were' if n != 1 else 'was'} not planned again: `mabgrasp results "
            f"summary {args.out}` lists them, --retry-failed plans them again"
        )
    if args.json:
        print(
            json.dumps(
                {
                    "results": [items[i] for i in sorted(items)],
                    "planned": planned,
                    "failed": failed,
                    "skipped": counts.skipped,
                    "stored_failures": counts.stored_failures,
                }
            )
        )
        for ln in lines:
            print(ln, file=sys.stderr)
    else:
        print("\n".join(lines))
    return 1 if failed or counts.stored_failures else 0


def _tqdm_write(line: str) -> None:
    from tqdm.auto import tqdm

    tqdm.write(line)


def cmd_results_summary(args) -> int:
    from mabgrasp.dataset.store import summarize

    s = summarize(args.file)
    if args.json:
        from dataclasses import asdict

        print(json.dumps(asdict(s)))
    else:
        print("\n".join(s.lines()))
    return 0


def register(sub) -> None:
    """Add ``mabgrasp results summary FILE``."""
    p = sub.add_parser("results", help="inspect a --out result file of `mabgrasp plan`")
    rsub = p.add_subparsers(
        dest="results_command", required=True, parser_class=type(p), metavar="{summary}"
    )
    s = rsub.add_parser("summary", help="counts, the P_F distribution and the failures")
    s.add_argument("file", metavar="RESULTS.jsonl", help="the --out file of `mabgrasp plan`")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_results_summary)
