"""A small mutation-testing driver on mutmut 3's mutation operators (issue 26).

mutmut 3 does not mutate decorated functions, so it never touches the numba
kernels (``@numba.njit``), which hold most of the core's maths. This driver
makes the same mutants as mutmut 3 (its libcst operators, on every function and
method, decorated or not; module-level code is left alone, as mutmut 3 does)
and runs the given tests on each, one mutant at a time:

* the package and the tests are copied to a scratch directory, and only the
  copy is mutated (the worktree is never written);
* the mutated module's ``njit`` functions run as plain Python (given the
  ``py_func`` attribute of numba's dispatchers), so a mutant costs the tests'
  run time, not a recompile; the rest of the package is compiled as usual
  (cached after the first, unmutated run). Tests that reach the module from
  other compiled code cannot run this way: the unmutated run must pass.
  ``--jit`` compiles the mutated module too, for modules whose plain-Python
  run differs (``thompson_index``: its uint64 stream seeds cross into
  compiled code as Python ints), at a recompile per mutant;
* a mutant on a line the tests never execute is "no tests" (not run, not
  killed); one whose tests run past ``--timeout`` seconds is killed by timeout.

Usage (from the repository root)::

    nice python tools/mutate.py mabgrasp/bandits/_beta.py \\
        --tests tests/bandits/test_beta_exact.py --out /tmp/beta.json

The kill rate is killed / all mutants (timeouts and import errors count as
killed, "no tests" as not killed). ``--show survived`` prints the survivors'
diffs from a saved ``--out`` file.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

os.environ["PYTHONDONTWRITEBYTECODE"] = "1"
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
# GNU OpenMP raises SIGTERM in a forked child of a process that used it.
os.environ["NUMBA_THREADING_LAYER"] = "workqueue"
sys.dont_write_bytecode = True

import libcst as cst  # noqa: E402
from libcst.metadata import MetadataWrapper  # noqa: E402
from mutmut.mutation import file_mutation as fm  # noqa: E402


class _Visitor(fm.MutationVisitor):
    """mutmut 3's visitor, except that decorated functions are mutated too."""

    def _skip_node_and_children(self, node: cst.CSTNode) -> bool:
        if isinstance(node, cst.FunctionDef) and node.decorators:
            return False
        return super()._skip_node_and_children(node)


def make_mutants(path: Path) -> list[dict]:
    """Every mutant of ``path`` inside a function: line, old and new line, code."""
    code = path.read_text()
    module = cst.parse_module(code)
    wrapper = MetadataWrapper(module)
    ignored = fm.get_ignored_lines(str(path), code, wrapper, None)
    visitor = _Visitor(fm.mutation_operators, ignored, None)
    module = wrapper.visit(visitor)
    lines = code.splitlines()
    out = []
    for m in visitor.mutations:
        if m.contained_by_top_level_function is None:
            continue
        new = module.deep_replace(m.original_node, m.mutated_node)
        new_code = new.code
        if new_code == code:
            continue
        line = m.source_span.start_line if m.source_span else 0
        new_lines = new_code.splitlines()
        # The changed lines, for the report.
        lo = next((i for i, (a, b) in enumerate(zip(lines, new_lines, strict=False)) if a != b), 0)
        tail = 0
        while (
            tail < min(len(lines), len(new_lines)) - lo - 1
            and lines[-1 - tail] == new_lines[-1 - tail]
        ):
            tail += 1
        out.append(
            {
                "id": len(out) + 1,
                "line": line,
                "old": "\n".join(lines[lo : len(lines) - tail]),
                "new": "\n".join(new_lines[lo : len(new_lines) - tail]),
                "code": new_code,
            }
        )
    return out


def _patch_numba(module_name: str) -> None:
    """``numba.njit`` leaves the functions of ``module_name`` as plain Python
    (with the ``py_func`` attribute of numba's dispatchers) and compiles all
    others: the mutated module then needs no recompile, and the rest of the
    package keeps numba's integer semantics (its random streams rely on them)."""
    import numba

    real_njit, real_jit = numba.njit, numba.jit

    def _wrap(real):
        def jit(*args, **kwargs):
            def deco(f):
                if getattr(f, "__module__", None) == module_name:
                    f.py_func = f
                    return f
                return real(*args, **kwargs)(f) if not direct else real(f)

            direct = len(args) == 1 and callable(args[0]) and not kwargs
            if direct:
                f, args = args[0], ()
                return deco(f)
            return deco

        return jit

    numba.njit = _wrap(real_njit)
    numba.jit = _wrap(real_jit)


def _module_names(work: Path) -> dict[str, Path]:
    out = {}
    for f in (work / "mabgrasp").rglob("*.py"):
        parts = f.relative_to(work).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def dependents(work: Path, target: str) -> set[str]:
    """``target`` and every package module that imports it, directly or not
    (any import statement, anywhere in the file, or a string naming it), and
    every package (their lazy ``__getattr__`` may hold names of it)."""
    import ast

    mods = _module_names(work)
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for name, f in mods.items():
        is_pkg = f.name == "__init__.py"
        for node in ast.walk(ast.parse(f.read_text())):
            found = []
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".")
                    pkg = pkg if is_pkg else pkg[:-1]
                    pkg = pkg[: len(pkg) - node.level + 1]
                    base = ".".join([*pkg, base] if base else pkg)
                found = [base] + [f"{base}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                found = [node.value]
            edges[name].update(x for x in found if x in mods)
    hit = {target}
    grew = True
    while grew:
        grew = False
        for name, deps in edges.items():
            if name not in hit and deps & hit:
                hit.add(name)
                grew = True
    return hit | {m for m, f in mods.items() if f.name == "__init__.py"}


def _purge(work: Path, target: str) -> None:
    """Drop the modules a mutant of ``target`` could change from ``sys.modules``
    (and the tests'): the forks import them afresh, and reuse the rest, numba's
    compiled functions included."""
    gone = dependents(work, target)
    tests = str(work / "tests")
    for name, mod in list(sys.modules.items()):
        if name in gone or str(getattr(mod, "__file__", None) or "").startswith(tests):
            del sys.modules[name]


def _child(work: Path, tests: list[str], cov_target: Path | None) -> int:
    os.chdir(work)
    sys.path.insert(0, str(work))
    if not os.environ.get("MUTATE_VERBOSE"):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
    import pytest

    args = [*tests, "-x", "-q", "-p", "no:cacheprovider", "-o", "addopts=", "-m", "not ray"]
    if cov_target is None:
        return int(pytest.main(args))
    import coverage

    cov = coverage.Coverage(include=[str(cov_target)], data_file=None)
    cov.start()
    rc = int(pytest.main(args))
    cov.stop()
    lines = cov.get_data().lines(str(cov_target)) or []
    (work / ".covered.json").write_text(json.dumps(sorted(lines)))
    return rc


def _run(work: Path, tests: list[str], timeout: float, cov_target=None) -> tuple[str, float]:
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        try:
            rc = _child(work, tests, cov_target)
        except BaseException:
            import traceback

            traceback.print_exc()
            rc = 99
        os._exit(rc)
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - t0 > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.monotonic() - t0
        time.sleep(0.02)
    rc = os.waitstatus_to_exitcode(status)
    verdict = {0: "survived", 1: "killed"}.get(rc, f"error{rc}")
    return verdict, time.monotonic() - t0


def _wilson(k: int, n: int, z: float = 1.96) -> str:
    """The Wilson score interval of a kill rate from a sample, in percent."""
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return f"{100 * (c - h):.1f}-{100 * (c + h):.1f}%"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("module", type=Path, help="source file to mutate (repository-relative)")
    ap.add_argument("--tests", nargs="+", default=[], help="pytest node ids to run")
    ap.add_argument("--out", type=Path, help="JSON results file")
    ap.add_argument(
        "--timeout",
        type=float,
        default=0.0,
        help="seconds (default 5x baseline + 5, at least 3x + 5)",
    )
    ap.add_argument("--only", type=int, nargs="*", help="run only these mutant ids")
    ap.add_argument(
        "--jit",
        action="store_true",
        help="compile the mutated module too (for modules whose plain-Python run differs)",
    )
    ap.add_argument("--sample", type=int, default=0, help="run a random sample of this size")
    ap.add_argument("--seed", type=int, default=0, help="seed of --sample")
    ap.add_argument("--show", choices=["survived", "no tests", "all"], help="print from --out")
    a = ap.parse_args(argv)
    if a.show:
        res = json.loads(a.out.read_text())
        for r in res["mutants"]:
            if a.show == "all" or r["status"] == a.show:
                print(f"--- #{r['id']} line {r['line']} [{r['status']}]")
                print("\n".join("- " + s for s in r["old"].splitlines()))
                print("\n".join("+ " + s for s in r["new"].splitlines()))
        print(res["summary"])
        return 0
    root = Path.cwd()
    mutants = make_mutants(root / a.module)
    n_all = len(mutants)
    if a.only:
        mutants = [m for m in mutants if m["id"] in set(a.only)]
    if a.sample and a.sample < len(mutants):
        import random

        pick = sorted(random.Random(a.seed).sample(range(len(mutants)), a.sample))
        mutants = [mutants[i] for i in pick]
    _patch_numba("" if a.jit else ".".join(a.module.with_suffix("").parts))
    assert "mabgrasp" not in sys.modules
    import numpy  # noqa: F401  (imported once, before the forks)
    import pytest  # noqa: F401
    import scipy.stats  # noqa: F401

    try:
        import hypothesis  # noqa: F401
    except ImportError:
        pass
    work = Path(tempfile.mkdtemp(prefix="mutate-"))
    try:
        ign = shutil.ignore_patterns("__pycache__", "*.pyc")
        for d in ("mabgrasp", "tests"):
            shutil.copytree(root / d, work / d, ignore=ign)
        shutil.copy(root / "pyproject.toml", work / "pyproject.toml")
        target = work / a.module
        original = target.read_text()
        module_name = ".".join(a.module.with_suffix("").parts)
        # Warm up in this process (compiles and loads everything once), then
        # forget what a mutant can change.
        here = os.getcwd()
        os.chdir(work)
        sys.path.insert(0, str(work))
        import pytest

        t0 = time.monotonic()
        rc = pytest.main(
            [*a.tests, "-q", "-p", "no:cacheprovider", "-o", "addopts=", "-m", "not ray"]
        )
        print(f"warm-up run: exit {int(rc)}, {time.monotonic() - t0:.1f} s", flush=True)
        os.chdir(here)
        _purge(work, module_name)
        verdict, base = _run(work, a.tests, 1e9, cov_target=target)
        if verdict != "survived":
            print(f"the tests fail on the unmutated code ({verdict})", file=sys.stderr)
            return 2
        covered = set(json.loads((work / ".covered.json").read_text()))
        if a.jit:  # compiled code is not traced: every line counts as run
            covered = set(range(1, original.count("\n") + 2))
        if not covered:
            print(f"the tests never run {a.module} (imported from elsewhere?)", file=sys.stderr)
            return 2
        # Never below 3x the unmutated run: a slow survivor must not pass for a kill.
        timeout = max(a.timeout, 3.0 * base + 5.0) if a.timeout else 5.0 * base + 5.0
        print(
            f"{len(mutants)} of {n_all} mutants; baseline {base:.1f} s; timeout {timeout:.0f} s",
            flush=True,
        )
        results = []
        for m in mutants:
            lines = set(range(m["line"], m["line"] + max(1, m["old"].count("\n") + 1)))
            if not lines & covered:
                status, dt = "no tests", 0.0
            else:
                target.write_text(m["code"])
                # numba's cache of the module (keyed by its file's stamp) goes too.
                for f in target.parent.glob(f"__pycache__/{target.stem}.*.nb[ic]"):
                    f.unlink()
                status, dt = _run(work, a.tests, timeout)
                target.write_text(original)
            results.append({k: m[k] for k in ("id", "line", "old", "new")} | {"status": status})
            print(f"#{m['id']:4d} line {m['line']:4d} {status:9s} {dt:5.1f} s", flush=True)
        counts: dict[str, int] = {}
        for r in results:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        n = len(results)
        killed = n - counts.get("survived", 0) - counts.get("no tests", 0)
        summary = (
            f"{a.module}: {killed}/{n} killed ({100.0 * killed / max(n, 1):.1f}%"
            + (f", 95% CI {_wilson(killed, n)}" if n < n_all else "")
            + f"; {n} of {n_all} mutants), "
            + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        )
        print(summary)
        if a.out:
            a.out.write_text(
                json.dumps({"summary": summary, "tests": a.tests, "mutants": results}, indent=1)
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
