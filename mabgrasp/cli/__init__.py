"""The ``mabgrasp`` command line: one module per group of subcommands."""
