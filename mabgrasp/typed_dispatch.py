"""Numba functions whose implementation the class of their first argument picks.

The planning loops of :mod:`mabgrasp.planning.fused` are written once and
serve every fused policy and every grasp model. They call, for example,
``fused_decide(state, seed, n, alpha, beta)``, where ``state`` is a
``NamedTuple`` whose class was registered with an implementation
(:meth:`TypedDispatch.register`). Numba picks the implementation when it
compiles the caller and inlines it there (nothing is looked up at run time,
no call layer passes the state by value), and the caller's signature names only the
``NamedTuple`` class, so its compiled code is cached on disk as any other.

Why not pass the numba functions as arguments: numba types a dispatcher
argument by the dispatcher object's identity, so a loop taking one never finds
its on-disk cache in a new process (measured with numba 0.68: a cache miss at
every start, seconds of compilation in each ``mabgrasp plan``); passed as
first-class function pointers (``types.FunctionType``) they are cached, but a
call from Python then costs ~27 us more (typing and unboxing the pointers), at
the planner's 20 pulls a stretch ~1.3 us a pull, a quarter of a Thompson
pull (5 us of CPU on the 2-core machine it was measured on).
"""

from __future__ import annotations

from collections.abc import Callable

from numba.core import errors, types
from numba.extending import overload

__all__ = ["TypedDispatch"]


class TypedDispatch:
    """One numba-callable function, implemented per ``NamedTuple`` class.

    Parameters
    ----------
    name : str
        The function's name (in error messages).
    params : tuple of str
        The arguments after the state, named as every implementation takes
        them: ``("seed", "n", "alpha", "beta")``.
    returns : str
        What the implementations return, for the docs and errors.

    Attributes
    ----------
    fn : function
        The function to call from numba code: ``fn(state, *params)`` runs the
        implementation registered for ``type(state)``, inlined into the
        caller (no call layer passing the state by value). Not callable from
        Python.
    """

    def __init__(self, name: str, params: tuple[str, ...], returns: str = "None") -> None:
        if not all(p.isidentifier() for p in params):
            raise ValueError(f"parameter names must be identifiers, got {params!r}")
        self.name = name
        self.signature = f"(state, {', '.join(params)}) -> {returns}"
        self._impls: dict[type, Callable] = {}
        args = ", ".join(("state", *params))
        # Fixed arities, not *args: numba's inliner takes no star arguments.
        scope: dict = {"_dispatch": self}
        exec(f"def {name}({args}):\n"
             f"    raise NotImplementedError('{name} is callable from numba code only')\n"
             f"def typer({args}):\n"
             f"    impl = _dispatch._resolve(state)\n"
             f"    def call({args}):\n"
             f"        return impl({args})\n"
             f"    return call\n", scope)
        self.fn = scope[name]
        overload(self.fn, inline="always")(scope["typer"])

    def register(self, state_class: type, impl: Callable) -> None:
        """Implement the function for ``state_class`` with ``impl``, a numba
        function taking ``(state, *params)``; registering the same pair again is a no-op.

        Raises
        ------
        ValueError
            ``state_class`` already has another implementation.
        """
        known = self._impls.get(state_class)
        if known is not None and known is not impl:
            raise ValueError(f"{self.name} already has an implementation for "
                             f"{state_class.__qualname__}")
        self._impls[state_class] = impl

    def implementation(self, state_class: type) -> Callable | None:
        """The implementation registered for ``state_class``, or None."""
        return self._impls.get(state_class)

    def _resolve(self, state) -> Callable:
        impl = None
        if isinstance(state, types.BaseNamedTuple):
            impl = self._impls.get(state.instance_class)  # type: ignore[attr-defined]
        if impl is None:
            raise errors.TypingError(f"{self.name}{self.signature}: no implementation is "
                                     f"registered for {state}")
        return impl
