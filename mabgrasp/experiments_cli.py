"""``mabgrasp experiment NAME``: the paper's experiments from the command line."""

from __future__ import annotations


def register(sub) -> None:
    from mabgrasp.config_cli import protocol_name
    from mabgrasp.experiments.paper import add_arguments, run_from_args
    from mabgrasp.protocols import PROTOCOL_NAMES

    p = sub.add_parser("experiment", help="reproduce the paper's figures (see experiments/)")
    add_arguments(p)
    # Experiments default to the code's protocol: the one the paper's figures came from.
    p.add_argument("--protocol", type=protocol_name, default="original",
                   help=f"{' or '.join(PROTOCOL_NAMES)} (default original)")
    p.set_defaults(func=run_from_args)
