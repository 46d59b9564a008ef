"""Tests of mabgrasp.bandits.gittins: published values, two independent
cross-checks (table vs. per-state Newton, and a certified bracket from a plain
numpy recursion), structure of the index, the disk cache and parameter checks."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.special import betainc

from mabgrasp.bandits.gittins import (
    ALGORITHM_VERSION,
    GittinsTable,
    brezzi_lai_index,
    build_table,
    cache,
    default_cache_dir,
    default_max_n,
    gittins_index,
    load_table,
)
from mabgrasp.errors import ConfigError, GittinsError

# Gittins, Glazebrook & Weber (2011), Bernoulli/Beta tables: (alpha, beta) -> index.
PUBLISHED = {
    0.9: {(1, 1): 0.7029, (2, 1): 0.8001, (1, 2): 0.5001, (2, 2): 0.6346, (3, 3): 0.6010,
          (10, 2): 0.8695},
    0.99: {(1, 1): 0.8699},
}  # fmt: skip


@pytest.fixture(scope="module")
def table_09() -> GittinsTable:
    return build_table(0.9, 40, n_lambda=4096)


@pytest.fixture(scope="module")
def table_099() -> GittinsTable:
    return build_table(0.99, 25, n_lambda=4096)


def _states(max_n: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.meshgrid(np.arange(1, max_n), np.arange(1, max_n), indexing="ij")
    keep = a + b <= max_n
    return a[keep].astype(float), b[keep].astype(float)


def _numpy_advantage(
    alpha: float, beta: float, gamma: float, lam: float, depth: int, *, upper: bool
) -> float:
    """``D(lam)`` at ``(alpha, beta)`` by a plain numpy backward induction.

    Independent of the numba kernels. With ``upper=False`` learning stops at
    ``depth`` (a restriction of the policies: a lower bound on the exact ``D``);
    with ``upper=True`` the terminal value is the full-information value
    ``E[(P - lam)^+] / (1 - gamma)``, an upper bound.
    """
    i = np.arange(depth + 1)
    a = alpha + i
    b = beta + depth - i
    mu = a / (a + b)
    if upper:
        e = mu * (1 - betainc(a + 1, b, lam)) - lam * (1 - betainc(a, b, lam))
        w = np.maximum(np.maximum(e, mu - lam), 0.0) / (1 - gamma)
    else:
        w = np.maximum(mu - lam, 0.0) / (1 - gamma)
    d = w
    for k in range(depth - 1, -1, -1):
        p = (alpha + np.arange(k + 1)) / (alpha + beta + k)
        d = p - lam + gamma * (p * w[1:] + (1 - p) * w[:-1])
        w = np.maximum(d, 0.0)
    return float(d[0])


# --------------------------------------------------------------------------- values


@pytest.mark.parametrize(
    ("gamma", "state", "value"),
    [(g, s, v) for g, tab in PUBLISHED.items() for s, v in tab.items()],
)
def test_published_values_scalar(gamma: float, state: tuple[int, int], value: float) -> None:
    got = gittins_index(*state, gamma)
    assert isinstance(got, float)
    # Agrees with the published value to its rounding (4 decimals).
    assert abs(got - value) <= 5.001e-5


def test_published_values_table(table_09: GittinsTable, table_099: GittinsTable) -> None:
    for gamma, tab in ((0.9, table_09), (0.99, table_099)):
        for (a, b), value in PUBLISHED[gamma].items():
            assert abs(tab.table[a, b] - value) <= 5.001e-5
            assert abs(float(tab.index(a, b)) - value) <= 5.001e-5


@pytest.mark.parametrize("which", ["table_09", "table_099"])
def test_table_matches_scalar(which: str, request: pytest.FixtureRequest) -> None:
    tab: GittinsTable = request.getfixturevalue(which)
    a, b = _states(tab.max_n)
    exact = gittins_index(a, b, tab.gamma, tol=1e-9)
    got = tab.index(a, b)
    assert np.max(np.abs(got - exact)) < 2e-6
    assert tab.error_estimate < 1e-5
    assert 0.0 <= tab.error_bound < 1e-3


@pytest.mark.parametrize(
    ("gamma", "alpha", "beta", "depth"),
    [
        (0.9, 1.0, 1.0, 250),
        (0.9, 10.0, 2.0, 250),
        (0.9, 0.5, 0.5, 250),
        (0.95, 2.5, 7.25, 400),
        (0.99, 1.0, 1.0, 1300),
        (0.99, 3.0, 30.0, 1300),
    ],
)
def test_certified_bracket_independent(gamma: float, alpha: float, beta: float, depth: int) -> None:
    # G is the root of the exact D; the numpy lower/upper recursions bracket D,
    # so D_lo(G - eps) > 0 and D_up(G + eps) < 0 prove |G - computed| < eps.
    g = gittins_index(alpha, beta, gamma)
    eps = 1e-5
    assert _numpy_advantage(alpha, beta, gamma, g - eps, depth, upper=False) > 0
    assert _numpy_advantage(alpha, beta, gamma, g + eps, depth, upper=True) < 0


@pytest.mark.parametrize("gamma", [0.5, 0.9, 0.99])
def test_truncation_depth_is_enough(gamma: float) -> None:
    a = np.array([1.0, 5.0, 20.0, 0.3])
    b = np.array([1.0, 20.0, 5.0, 2.0])
    coarse = gittins_index(a, b, gamma, tol=1e-6)
    fine = gittins_index(a, b, gamma, tol=1e-10)  # much deeper lattice
    assert np.max(np.abs(fine - coarse)) < 1e-6
    # Truncation restricts the policies, so deeper lattices can only raise G.
    assert np.all(fine >= coarse - 1e-12)


# --------------------------------------------------------------------------- structure


@pytest.mark.parametrize("which", ["table_09", "table_099"])
def test_monotone_and_above_mean(which: str, request: pytest.FixtureRequest) -> None:
    tab: GittinsTable = request.getfixturevalue(which)
    t = tab.table
    n = tab.max_n
    a, b = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    valid = (a >= 1) & (b >= 1) & (a + b <= n)
    assert np.all(np.isfinite(t[valid])) and np.all(np.isnan(t[~valid]))
    both_a = valid[1:, :] & valid[:-1, :]
    assert np.all(np.diff(t, axis=0)[both_a] > 0)  # increasing in alpha
    both_b = valid[:, 1:] & valid[:, :-1]
    assert np.all(np.diff(t, axis=1)[both_b] < 0)  # decreasing in beta
    mean = a / np.maximum(a + b, 1)
    assert np.all(t[valid] > mean[valid])
    assert np.all(t[valid] < 1)


def test_scalar_real_parameters_monotone() -> None:
    g = gittins_index([2.0, 2.5, 3.0], [3.0, 3.0, 3.0], 0.9)
    assert np.all(np.diff(g) > 0)
    g = gittins_index(2.0, [3.0, 3.5, 4.0], 0.9)
    assert np.all(np.diff(g) < 0)
    a, b = np.array([0.2, 1.5, 40.0]), np.array([0.7, 0.4, 3.3])
    assert np.all(gittins_index(a, b, 0.95) > a / (a + b))


def test_scalar_broadcasting() -> None:
    out = gittins_index(np.array([[1.0], [2.0]]), np.array([1.0, 2.0, 3.0]), 0.9)
    assert isinstance(out, np.ndarray) and out.shape == (2, 3)
    assert out[0, 0] == pytest.approx(gittins_index(1, 1, 0.9), abs=1e-12)
    assert gittins_index(np.array([]), np.array([]), 0.9).shape == (0,)


def test_index_lookup_and_approximation(table_09: GittinsTable) -> None:
    tab = table_09
    a = np.array([[1.0, 3.0], [7.0, 39.0]])
    b = np.array([[1.0, 5.0], [2.0, 1.0]])
    out = tab.index(a, b)
    assert out.shape == (2, 2)
    np.testing.assert_array_equal(out, tab.table[a.astype(int), b.astype(int)])
    assert np.all(tab.in_table(a, b))
    # Outside the table or non-integer: the Brezzi & Lai (2002) closed form.
    oa, ob = np.array([30.0, 2.5, 100.0]), np.array([30.0, 3.0, 7.0])
    assert not np.any(tab.in_table(oa, ob))
    np.testing.assert_array_equal(tab.index(oa, ob), brezzi_lai_index(oa, ob, 0.9))
    assert tab.index(2, 2).shape == ()


def test_brezzi_lai_is_a_reasonable_approximation() -> None:
    a, b = _states(40)
    far = a + b >= 10
    exact = gittins_index(a[far], b[far], 0.9)
    approx = brezzi_lai_index(a[far], b[far], 0.9)
    assert np.max(np.abs(approx - exact)) < 0.03
    mu = a / (a + b)
    bl = brezzi_lai_index(a, b, 0.999)
    assert np.all((bl >= mu) & (bl <= 1.0))


def test_table_is_frozen(table_09: GittinsTable) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        table_09.gamma = 0.5  # type: ignore[misc]
    with pytest.raises(ValueError):
        table_09.table[1, 1] = 0.0
    assert table_09.gamma == 0.9 and table_09.max_n == 40
    assert table_09.table.shape == (40, 40)
    assert table_09.horizon > 0 and table_09.n_lambda == 4096
    assert table_09.version == ALGORITHM_VERSION


def test_default_max_n() -> None:
    assert default_max_n(0.5) == 1000
    assert default_max_n(0.9) == 1000
    assert default_max_n(0.99) == 1000
    assert default_max_n(0.999) == 300
    gammas = [0.99, 0.995, 0.999, 0.9995, 0.9999]
    ns = [default_max_n(g) for g in gammas]
    assert ns == sorted(ns, reverse=True) and min(ns) >= 20


def test_progress_bar_runs(capsys: pytest.CaptureFixture[str]) -> None:
    tab = build_table(0.8, 10, progress=True, n_lambda=256)
    assert np.isfinite(tab.table[1, 1])
    assert "Gittins" in capsys.readouterr().err


# --------------------------------------------------------------------------- cache


def _npz_files(d: Path) -> list[Path]:
    return sorted(d.glob("*.npz"))


def test_cache_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = load_table(0.9, 12, cache_dir=tmp_path)
    files = _npz_files(tmp_path)
    assert len(files) == 1
    name = files[0].name
    assert f"v{ALGORITHM_VERSION}" in name and "0.9" in name and "n12" in name
    assert not list(tmp_path.glob("*.tmp"))

    def no_build(*args: object, **kwargs: object) -> GittinsTable:
        raise AssertionError("cached table should have been loaded")

    monkeypatch.setattr(cache, "build_table", no_build)
    second = load_table(0.9, 12, cache_dir=tmp_path, build=False)
    np.testing.assert_array_equal(first.table, second.table)
    assert second.error_bound == first.error_bound
    assert second.error_estimate == first.error_estimate
    assert (second.horizon, second.n_lambda) == (first.horizon, first.n_lambda)
    # Other parameters live in other files.
    with pytest.raises(GittinsError):
        load_table(0.9, 13, cache_dir=tmp_path, build=False)
    with pytest.raises(GittinsError):
        load_table(0.91, 12, cache_dir=tmp_path, build=False)


def test_default_cache_dir_follows_xdg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / "mabgrasp" / "gittins"
    load_table(0.8, 8)
    assert len(_npz_files(tmp_path / "mabgrasp" / "gittins")) == 1
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")
    assert default_cache_dir() == Path.home() / ".cache" / "mabgrasp" / "gittins"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == Path.home() / ".cache" / "mabgrasp" / "gittins"


def test_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    moves: list[tuple[str, str]] = []
    real_replace = os.replace

    def recording_replace(src: str, dst: str) -> None:
        moves.append((str(src), str(dst)))
        assert Path(dst).parent.exists() and not Path(dst).exists()
        real_replace(src, dst)

    monkeypatch.setattr(cache.os, "replace", recording_replace)
    load_table(0.8, 8, cache_dir=tmp_path)
    ((src, dst),) = moves
    assert Path(src).parent == Path(dst).parent == tmp_path
    assert Path(dst).exists() and not Path(src).exists()


def test_failed_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_savez = np.savez

    def failing_savez(fh: object, **arrays: object) -> None:
        real_savez(fh, **arrays)  # the temp file is complete ...
        raise OSError("disk full")  # ... but the write still fails

    monkeypatch.setattr(cache.np, "savez", failing_savez)
    with pytest.warns(UserWarning, match="disk full"):
        tab = load_table(0.8, 8, cache_dir=tmp_path)
    assert np.isfinite(tab.table[1, 1])  # still usable
    assert list(tmp_path.iterdir()) == []  # neither a partial file nor a temp file


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "bad_values"])
def test_corrupt_file_is_rebuilt(tmp_path: Path, damage: str) -> None:
    good = load_table(0.8, 10, cache_dir=tmp_path)
    (path,) = _npz_files(tmp_path)
    raw = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not an npz file at all")
    elif damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        bad = good.table.copy()
        bad[1, 1] = np.nan
        np.savez(path, version=ALGORITHM_VERSION, gamma=0.8, max_n=10, table=bad,
                 error_bound=0.0, error_estimate=0.0, horizon=1, n_lambda=8)  # fmt: skip
    with pytest.raises(GittinsError):
        load_table(0.8, 10, cache_dir=tmp_path, build=False)
    rebuilt = load_table(0.8, 10, cache_dir=tmp_path)
    np.testing.assert_array_equal(rebuilt.table, good.table)
    again = load_table(0.8, 10, cache_dir=tmp_path, build=False)
    np.testing.assert_array_equal(again.table, good.table)
    assert _npz_files(tmp_path) == [path]


def test_missing_file_without_build(tmp_path: Path) -> None:
    with pytest.raises(GittinsError):
        load_table(0.9, 10, cache_dir=tmp_path, build=False)
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- checks


BAD_GAMMAS = [0.0, 1.0, -0.1, 1.5, float("nan"), float("inf"), "x", None, True]


@pytest.mark.parametrize("gamma", BAD_GAMMAS)
def test_bad_gamma(gamma: object, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="gamma"):
        gittins_index(1, 1, gamma)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gamma"):
        build_table(gamma, 10)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gamma"):
        load_table(gamma, 10, cache_dir=tmp_path)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gamma"):
        default_max_n(gamma)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gamma"):
        brezzi_lai_index(1, 1, gamma)  # type: ignore[arg-type]


BAD_PARAMS = [0.0, -1.0, float("nan"), float("inf"), -float("inf"), [1.0, 0.0], "x"]


@pytest.mark.parametrize("value", BAD_PARAMS)
def test_bad_alpha_beta(value: object, table_09: GittinsTable) -> None:
    with pytest.raises(ConfigError, match="alpha"):
        gittins_index(value, 1.0, 0.9)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="beta"):
        gittins_index(1.0, value, 0.9)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="alpha"):
        table_09.index(value, 1.0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="beta"):
        table_09.index(1.0, value)  # type: ignore[arg-type]


def test_bad_other_parameters() -> None:
    with pytest.raises(ConfigError, match="tol"):
        gittins_index(1, 1, 0.9, tol=0.0)
    for n in (1, 0, 2.5, "x", True):
        with pytest.raises(ConfigError, match="max_n"):
            build_table(0.9, n)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="n_lambda"):
        build_table(0.9, 10, n_lambda=4)
