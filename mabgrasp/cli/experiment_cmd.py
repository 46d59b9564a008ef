"""``mabgrasp experiment NAME``: the paper's experiments from the command line."""

from __future__ import annotations


def register(sub) -> None:
    from mabgrasp.experiments.paper import add_arguments

    p = sub.add_parser("experiment", help="reproduce the paper's figures (see experiments/)")
    add_arguments(p)  # with --protocol (default original)
    p.add_argument("--address", default=None,
                   help="Ray cluster to run the runs on (default: a local Ray instance "
                        "started and stopped by mabgrasp)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    """The experiments, inside a Ray session at ``--address`` when given: the
    study pool's tasks then reuse that connection (see StudyPool)."""
    from mabgrasp.experiments.paper import run_from_args

    if args.address is None:
        return run_from_args(args)
    from mabgrasp.distributed.session import ray_session

    with ray_session(args.address):
        return run_from_args(args)
