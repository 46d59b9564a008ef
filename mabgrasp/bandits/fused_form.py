"""The declared form of a policy that decides inside numba (a fused policy).

The planner's fused loops (:mod:`mabgrasp.planning.fused`) run whole stretches
of decisions in numba and never call the policy's Python methods. A policy
offers that by subclassing :class:`FusedPolicy`, which asks for two things:

* ``fused_state(posterior)``: its run state as one ``NamedTuple`` of arrays
  and numbers (views of the policy's own arrays, so what the loop updates is
  the policy's state: :meth:`Policy.state_dict` keeps working);
* ``fused_form``: a :class:`FusedForm`, that ``NamedTuple``'s class and three
  numba functions, each taking the state first:

  - ``start(state, key, alpha, beta) -> seed``: bring the state in line with
    the posterior ``alpha, beta`` ((K,) float64) and return the stream seed of
    a stretch keyed ``key`` (uint64);
  - ``decide(state, seed, n, alpha, beta) -> (arm, n)``: one decision from
    position ``n`` (int64) of the stream ``seed``, and the next position;
  - ``update(state, arm, r, alpha, beta)``: learn reward ``r`` of ``arm``,
    the posterior already counted (:func:`~mabgrasp.bandits.posterior.add_reward`).

``update`` must do what ``observe`` does: both should call the same numba
function on one pull (as :mod:`mabgrasp.bandits._correlated`'s ``corr_pull``),
so the fused and the Python paths agree by construction; with one decision a
stretch they then give the same run pull for pull (tested for every fused
policy). A new fused policy is its module and one line in
:mod:`mabgrasp.bandits.registry`.

The loops' compiled code is cached on disk per state class, and loading the
cache's index imports every class it names: a state class must be importable
under its module's name in every process that plans (define it in a module,
not in a script or a test; ``tests/planning/test_fused_form.py`` compiles in
memory), and is best kept in a light module beside its numba functions (as
:class:`~mabgrasp.bandits._correlated.CorrelatedIndex`).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.typed_dispatch import TypedDispatch

__all__ = ["FusedForm", "FusedPolicy", "fused_decide", "fused_start", "fused_update"]

#: ``fused_start.fn(state, key, alpha, beta) -> seed`` in numba code.
fused_start = TypedDispatch("fused_start", ("key", "alpha", "beta"), "seed")
#: ``fused_decide.fn(state, seed, n, alpha, beta) -> (arm, n)`` in numba code.
fused_decide = TypedDispatch("fused_decide", ("seed", "n", "alpha", "beta"), "(arm, n)")
#: ``fused_update.fn(state, arm, r, alpha, beta)`` in numba code.
fused_update = TypedDispatch("fused_update", ("arm", "r", "alpha", "beta"))


class FusedForm(NamedTuple):
    """A fused policy's state class and its numba functions (see the module).

    Attributes
    ----------
    state : type
        The ``NamedTuple`` class that ``fused_state`` returns.
    start, decide, update : numba functions
        As the module describes, each taking the state first.
    """

    state: type
    start: Callable
    decide: Callable
    update: Callable

    def register(self) -> None:
        """Make the fused loops call these functions on ``state``'s class."""
        fused_start.register(self.state, self.start)
        fused_decide.register(self.state, self.decide)
        fused_update.register(self.state, self.update)


class FusedPolicy(Policy, abc.ABC):
    """A policy whose decisions and updates the fused loops run in numba.

    Subclasses set :attr:`fused_form` (registered when the class is defined)
    and implement :meth:`fused_state`; see the module for the contract.
    """

    fused_form: ClassVar[FusedForm]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        form = cls.__dict__.get("fused_form")
        if form is not None:
            form.register()

    @abc.abstractmethod
    def fused_state(self, posterior: BetaPosterior) -> tuple:
        """The run state as ``fused_form.state``, in line with ``posterior``:
        views of the policy's arrays, updated in place by the fused loops."""
