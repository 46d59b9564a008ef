"""``mabgrasp experiment NAME``: the paper's experiments from the command line."""

from __future__ import annotations


def register(sub) -> None:
    from mabgrasp.experiments.paper import add_arguments, run_from_args

    p = sub.add_parser("experiment", help="reproduce the paper's figures (see experiments/)")
    add_arguments(p)  # with --protocol (default original)
    p.set_defaults(func=run_from_args)
