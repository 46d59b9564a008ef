"""``mabgrasp`` commands for clusters and jobs.

``cluster start|status|stop`` manage a local single-node Ray cluster (see
:mod:`mabgrasp.jobs.cluster`); ``submit``, ``jobs``, ``status``, ``logs``,
``cancel`` and ``result`` talk to a cluster's job server (see
:mod:`mabgrasp.jobs.client`). Every job command finds the cluster, and its token,
through the state file unless ``--address`` names another one.

Nothing heavy is imported here at module level: ``mabgrasp.cli.main`` registers these
commands for every invocation, ``mabgrasp plan`` included.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict

from mabgrasp.cli.argtypes import port as _port
from mabgrasp.cli.argtypes import positive_int as _count
from mabgrasp.cli.argtypes import seconds as _seconds
from mabgrasp.errors import ConfigError

# Ray's job SDK logs every package upload at INFO on stderr.
_CHATTY_RAY_LOGGERS = (
    "ray.dashboard.modules.dashboard_sdk",
    "ray.dashboard.modules.job.sdk",
    "ray._private.runtime_env.packaging",
)


def _add_state_file(p: argparse.ArgumentParser) -> None:
    p.add_argument("--state-file", default=None, metavar="PATH",
                   help="cluster state file (default: ~/.cache/mabgrasp/cluster.json)")


def _add_connection(p: argparse.ArgumentParser) -> None:
    p.add_argument("--address", default=None, metavar="URL",
                   help="job server (dashboard) URL; default: the recorded cluster, "
                        "else http://127.0.0.1:8265")
    _add_state_file(p)


def register(subparsers) -> None:
    """Add the cluster and job commands to ``mabgrasp``'s subparsers.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``parser.add_subparsers(...)``; new parsers get its parser class.
    """
    p = subparsers.add_parser("cluster", help="start, inspect or stop a local Ray cluster")
    csub = p.add_subparsers(dest="cluster_command", required=True, parser_class=type(p),
                            metavar="{start,status,stop}")

    s = csub.add_parser("start", help="start a single-node Ray cluster on 127.0.0.1")
    s.add_argument("--port", type=_port, default=None, help="GCS port (default: a free port)")
    s.add_argument("--dashboard-port", type=_port, default=None,
                   help="dashboard / job server port (default: a free port)")
    s.add_argument("--num-cpus", type=_count, default=2, help="CPUs of the cluster (default 2)")
    s.add_argument("--temp-dir", default=None,
                   help="Ray's temp dir, at most 42 characters (default: a new one in /tmp, "
                        "removed on stop)")
    _add_state_file(s)
    s.set_defaults(func=cmd_cluster_start)

    s = csub.add_parser("status", help="is the recorded cluster up; nodes, CPUs, jobs",
                        description="Exit status 0 when the cluster answers, 1 when it does "
                                    "not, 2 when none is recorded.")
    _add_state_file(s)
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_cluster_status)

    s = csub.add_parser("stop", help="stop the recorded cluster (only that one)")
    _add_state_file(s)
    s.set_defaults(func=cmd_cluster_stop)

    p = subparsers.add_parser(
        "submit", help="run `mabgrasp plan` as a Ray job",
        usage="mabgrasp submit [--address URL] [--wait] [options] -- plan SHAPE [plan options]",
        description="Everything after -- is passed to `mabgrasp plan` in the job; a local "
                    "SHAPE file or folder is shipped with it. Prints the job id, or with "
                    "--wait the plan's JSON (the id then goes to stderr).",
    )
    _add_connection(p)
    p.add_argument("--wait", action="store_true", help="wait and print the result JSON")
    p.add_argument("--timeout", type=_seconds, default=None, help="with --wait: give up after "
                   "this many seconds")
    p.add_argument("--num-cpus", type=float, default=None,
                   help="CPUs the job reserves (default 1, and 0 for a folder, whose objects "
                        "run as Ray tasks on all the cluster's CPUs; 0 for --parallel plans)")
    p.add_argument("plan_args", nargs=argparse.REMAINDER, help="-- plan SHAPE [plan options]")
    p.set_defaults(func=cmd_submit)

    p = subparsers.add_parser("jobs", help="list the jobs of a cluster")
    _add_connection(p)
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=cmd_jobs)

    p = subparsers.add_parser("status", help="status of a job")
    p.add_argument("job", metavar="JOB", help="job id (raysubmit_...)")
    _add_connection(p)
    p.set_defaults(func=cmd_status)

    p = subparsers.add_parser("logs", help="output of a job")
    p.add_argument("job", metavar="JOB", help="job id (raysubmit_...)")
    p.add_argument("--follow", "-f", action="store_true", help="stream until the job ends")
    _add_connection(p)
    p.set_defaults(func=cmd_logs)

    p = subparsers.add_parser("cancel", help="stop a job")
    p.add_argument("job", metavar="JOB", help="job id (raysubmit_...)")
    p.add_argument("--wait", action="store_true", help="wait until it has stopped")
    p.add_argument("--timeout", type=_seconds, default=60.0, help="with --wait (default 60)")
    _add_connection(p)
    p.set_defaults(func=cmd_cancel)

    p = subparsers.add_parser("result", help="print the plan JSON of a job (waits for it)")
    p.add_argument("job", metavar="JOB", help="job id (raysubmit_...)")
    p.add_argument("--timeout", type=_seconds, default=None, help="give up after this many "
                   "seconds")
    _add_connection(p)
    p.set_defaults(func=cmd_result)


# --------------------------------------------------------------------------- cluster


def cmd_cluster_start(args) -> int:
    from mabgrasp.jobs.cluster import start_cluster

    info = start_cluster(num_cpus=args.num_cpus, port=args.port,
                         dashboard_port=args.dashboard_port, temp_dir=args.temp_dir,
                         state_file=args.state_file)
    print(f"cluster up: {info.dashboard_url} (GCS {info.address}, {info.num_cpus} CPUs)")
    print(f"  state  {info.state_file}")
    print(f"  token  {info.token_file}")
    print(f"  logs   {info.session_dir or info.temp_dir}")
    return 0


def cmd_cluster_status(args) -> int:
    from mabgrasp.jobs.cluster import cluster_status

    st = cluster_status(args.state_file)
    if args.json:
        print(json.dumps(asdict(st)))
    elif st.reachable:
        print(f"up: {st.dashboard_url} (GCS {st.address}): {st.nodes} node(s), "
              f"{st.cpus:g} CPUs, {st.jobs} job(s), {st.alive_processes} processes")
    else:
        print(f"down: {st.dashboard_url}: {st.error} ({st.alive_processes} processes left)")
    return 0 if st.reachable else 1


def cmd_cluster_stop(args) -> int:
    from mabgrasp.jobs.cluster import load_cluster, stop_cluster

    info = load_cluster(args.state_file)
    report = stop_cluster(info if info is not None else args.state_file)
    forced = f", {len(report.forced)} killed" if report.forced else ""
    print(f"stopped {info.dashboard_url}: {len(report.stopped)} processes ended{forced}")
    return 0


# --------------------------------------------------------------------------- jobs


def _client(args):
    import logging

    from mabgrasp.jobs.client import Client

    client = Client(args.address, state_file=args.state_file)
    # After the client: Ray's SDK modules set their loggers' levels on import.
    for name in _CHATTY_RAY_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)
    return client


def cmd_submit(args) -> int:
    plan_args = list(args.plan_args)
    if plan_args[:1] == ["--"]:
        plan_args = plan_args[1:]
    if plan_args[:1] != ["plan"]:
        raise ConfigError("expected `-- plan SHAPE [options]` after the submit options")
    from mabgrasp.jobs.client import parse_plan_argv

    parse_plan_argv(plan_args[1:])  # a typo should not need a round trip to the cluster
    job = _client(args).submit_argv(plan_args[1:], num_cpus=args.num_cpus)
    if not args.wait:
        print(job.id)
        return 0
    print(f"submitted {job.id}", file=sys.stderr, flush=True)
    print(json.dumps(job.result_json(timeout=args.timeout)))
    return 0


def _when(t: float | None) -> str:
    import time

    return "-" if t is None else time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t))


def cmd_jobs(args) -> int:
    records = _client(args).jobs()
    if args.json:
        print(json.dumps([asdict(r) for r in records]))
        return 0
    for r in records:
        what = r.shape or r.entrypoint
        print(f"{r.id}  {r.status:<9}  {_when(r.submitted_at)}  {what}")
    return 0


def cmd_status(args) -> int:
    job = _client(args).job(args.job)
    status = job.status()
    print(f"{status}  {job.error()}" if status == "FAILED" else status)
    return 0


def cmd_logs(args) -> int:
    job = _client(args).job(args.job)
    if args.follow:
        for chunk in job.follow_logs():
            sys.stdout.write(chunk)
            sys.stdout.flush()
    else:
        sys.stdout.write(job.logs())
    return 0


def cmd_cancel(args) -> int:
    job = _client(args).job(args.job)
    if not job.cancel():
        print(f"{job.id} had already ended: {job.status()}")
        return 0
    print(f"{job.id}: {job.wait(args.timeout)}" if args.wait else f"{job.id}: stop requested")
    return 0


def cmd_result(args) -> int:
    job = _client(args).job(args.job)
    print(json.dumps(job.result_json(timeout=args.timeout)))
    return 0
