"""Multi-policy plots draw each curve in a colour and line style of its own."""

from __future__ import annotations

import numpy as np

import mabgrasp.experiments.output as output


def test_twelve_curves_have_distinct_colour_and_style(tmp_path, monkeypatch):
    captured = []
    real = output.save_figure

    def keep(fig, path, *a, **k):
        captured.append([(line.get_label(), line.get_color(), line.get_linestyle())
                         for line in fig.axes[0].get_lines()
                         if not line.get_label().startswith("_")])
        return real(fig, path, *a, **k)

    monkeypatch.setattr(output, "save_figure", keep)
    grid = np.arange(1, 11, dtype=float)
    names = ["uniform", "pruning", "thompson", "gittins", "ucb", "ttts", "ttts-corr", "dexnet",
             "halving", "kl-lucb", "bayes-ucb", "thompson-corr"]
    curves = {n: np.random.default_rng(i).random((3, grid.size)) for i, n in enumerate(names)}
    output._curve_plot(grid, curves, "y", "t", tmp_path / "f.png")
    (lines,) = captured
    assert [label for label, _, _ in lines] == names
    pairs = [(c, s) for _, c, s in lines]
    assert len(set(pairs)) == 12, pairs
    # uniform and ttts-corr, pruning and dexnet no longer share a look.
    look = dict(zip(names, pairs, strict=True))
    assert look["uniform"] != look["ttts-corr"] and look["pruning"] != look["dexnet"]
    assert (tmp_path / "f.png").is_file()


def test_curve_styles_distinct_up_to_forty():
    assert len(set(output.curve_styles(40))) == 40
