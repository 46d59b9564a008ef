"""Griffe extensions for mabgrasp's API reference.

:class:`LazyNames` documents the names a package loads lazily;
:class:`SphinxRoles` turns the docstrings' Sphinx roles into Markdown.


``mabgrasp`` and ``mabgrasp.bandits`` import their public names on first use
(PEP 562 ``__getattr__`` over a ``_LAZY`` table of name -> module), so a
static reading of their ``__init__.py`` sees none of them. This extension reads
each ``_LAZY`` table and adds every name as an alias of the object it stands
for, so ``::: mabgrasp.plan`` documents ``mabgrasp.planner.plan`` (or wherever
the table says it lives) without importing the package.
"""

from __future__ import annotations

import ast
import re

from griffe import Alias, Extension, Module, Object

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const|term):`(~?)([^`<]+?)`")


class LazyNames(Extension):
    """Add the entries of a module's ``_LAZY`` table as aliases."""

    def on_module_members(self, *, mod: Module, **kwargs) -> None:
        lazy = mod.members.get("_LAZY")
        if lazy is None or lazy.is_alias or lazy.value is None:
            return
        try:
            table = ast.literal_eval(str(lazy.value))
        except (ValueError, SyntaxError):
            return
        for name, module in table.items():
            if name in mod.members:
                continue
            # Top-level tables name full modules; a subpackage's, its submodules.
            target = module if module.startswith("mabgrasp") else f"{mod.path}.{module}"
            mod.set_member(name, Alias(name, f"{target}.{name}", parent=mod))


class SphinxRoles(Extension):
    """Show ``:class:`~a.b.C``` as ``C`` and ``:func:`a.b``` as ``a.b``, in code.

    The docstrings are written for Sphinx; mkdocstrings renders Markdown,
    where the roles would appear verbatim. A role becomes an inline code span
    of the name Sphinx would show (the last component after ``~``).
    """

    def on_instance(self, *, obj: Object, **kwargs) -> None:
        doc = obj.docstring
        if doc is None or ":`" not in doc.value:
            return
        doc.value = _ROLE.sub(
            lambda m: "`" + (m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2)) + "`",
            doc.value)
