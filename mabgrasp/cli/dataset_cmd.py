"""``mabgrasp plan`` of many objects, and ``mabgrasp results summary``.

``mabgrasp plan DIR|FILE...`` with more than one object plans each object as a
Ray task (see :mod:`mabgrasp.distributed.objects`); this module turns the
command's options into a :class:`~mabgrasp.dataset.tasks.PlanConfig`, prints one line
per object (or one JSON object) and the closing summary. Ray is imported only
when a dataset is planned.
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
    from mabgrasp.distributed.objects import display_name

    if out.ok:
        d = dict(out.result)
    else:
        d = {"stop_reason": "failed", "error_type": out.error_type, "error": out.error}
    d.update(shape=display_name(out.task.path), path=out.task.path, node=out.node,
             object_s=out.wall_s)
    return d


def cmd_plan_many(args, specs: list[str], cfg) -> int:
    """Plan every object of ``specs`` (folders, files, built-in names) on Ray,
    each under ``cfg`` (a :class:`~mabgrasp.config.resolve.ResolvedConfig`).

    Returns 0 when every object was planned, 1 when some failed.
    """
    if args.plot:
        raise ConfigError("--plot draws one object; plan a single shape to plot it")
    if args.parallel != "none":
        raise ConfigError("--parallel splits one object's plan; with many objects each object "
                          "is already a Ray task (drop --parallel)")
    from mabgrasp.dataset.tasks import expand_paths
    from mabgrasp.distributed.objects import display_name, plan_many

    total = len(expand_paths(specs))
    progress = not args.no_progress and not args.json and sys.stderr.isatty()
    items = {}
    planned = failed = 0
    failures = []
    for out in plan_many(specs, _config(cfg), address=args.address, workers=args.workers,
                         store=args.out, progress=progress):
        if out.ok:
            planned += 1
        else:
            failed += 1
            failures.append((out.task.index,
                             f"{display_name(out.task.path)}: {out.error_type}: {out.error}"))
        if args.json:
            items[out.task.index] = _item(out)
        elif out.ok:
            d = out.result
            line = (f"{display_name(out.task.path)}: arm {d['best_arm']} p_f {d['p_f']:.3f} "
                    f"[{d['ci_low']:.3f}, {d['ci_high']:.3f}]")
            # Above the bar, not through it.
            _tqdm_write(line) if progress else print(line)
    failures = [f for _, f in sorted(failures)]  # input order, not completion order
    summary = f"{planned} planned, {failed} failed"
    skipped = total - planned - failed
    if skipped:
        summary += f", {skipped} already in {args.out}"
    if failures:
        summary += ": " + failures[0]
    lines = [summary, *(f"  failed: {f}" for f in failures[1:])]
    if args.json:
        print(json.dumps({"results": [items[i] for i in sorted(items)],
                          "planned": planned, "failed": failed}))
        for ln in lines:
            print(ln, file=sys.stderr)
    else:
        print("\n".join(lines))
    return 1 if failed else 0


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
    rsub = p.add_subparsers(dest="results_command", required=True, parser_class=type(p),
                            metavar="{summary}")
    s = rsub.add_parser("summary", help="counts, the P_F distribution and the failures")
    s.add_argument("file", metavar="RESULTS.jsonl", help="the --out file of `mabgrasp plan`")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_results_summary)
