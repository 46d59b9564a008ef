"""Physics check of planned grasps in MuJoCo (issue 24): lift-and-shake trials.

Importing this package does not import MuJoCo (an optional extra,
``pip install "mabgrasp[sim]"``); the functions that need it raise
:class:`~mabgrasp.errors.MissingExtraError` naming the extra when it is missing.
"""
