"""The PNG figures: axis labels with units, plain ticks, scale bars, legends, labels that
neither overlap nor leave their panel, the sign's cues on its panel."""

from __future__ import annotations

import numpy as np
import pytest

from signloc.plot import draw_graph, finish_figure, floor_groups, new_figure, style_axes


def _check_axes(ax, renderer):
    assert "(m" in ax.get_xlabel() and "(m" in ax.get_ylabel()
    assert ax.xaxis.get_offset_text().get_text() == ""
    assert ax.yaxis.get_offset_text().get_text() == ""
    assert any(type(a).__name__ == "AnchoredSizeBar" for a in ax.artists), "scale bar"
    box = ax.get_window_extent(renderer)
    labels = [t.get_window_extent(renderer) for t in ax.texts if type(t).__name__ == "Annotation"]
    for i, a in enumerate(labels):
        assert box.x0 <= a.x0 and a.x1 <= box.x1 and box.y0 <= a.y0 and a.y1 <= box.y1
        assert not any(a.overlaps(b) for b in labels[i + 1:])
    return len(labels)


@pytest.mark.slow
def test_graph_figure_is_readable(campus, tmp_path):
    import matplotlib.pyplot as plt

    groups = floor_groups(campus)
    fig, axes = new_figure(len(groups))
    for ax, (_, nodes) in zip(axes, groups.items(), strict=True):
        draw_graph(ax, campus, nodes, labels=True)
        style_axes(ax, crs=campus.meta["crs"])
    from signloc.plot import legend_handles

    finish_figure(fig, tmp_path / "g.png", title="campus", legend=legend_handles(), close=False)
    renderer = fig.canvas.get_renderer()
    placed = [_check_axes(ax, renderer) for ax in axes]
    assert sum(placed) > 60  # most of the 119 labels fit without overlapping
    assert fig.legends and "intersection" in [t.get_text() for t in fig.legends[0].get_texts()]
    title = fig._suptitle.get_window_extent(renderer)
    for ax in axes:  # the title clears every panel title
        assert not title.overlaps(ax.title.get_window_extent(renderer))
    plt.close(fig)
    assert (tmp_path / "g.png").stat().st_size > 50_000


def test_long_titles_wrap_inside_the_figure(campus, tmp_path):
    import matplotlib.pyplot as plt

    fig, (ax,) = new_figure(1, panel_size=4.0)
    draw_graph(ax, campus)
    style_axes(ax)
    title = "a very long title " * 12
    finish_figure(fig, tmp_path / "t.png", title=title, close=False)
    r = fig.canvas.get_renderer()
    bb = fig._suptitle.get_window_extent(r)
    assert bb.x0 >= 0 and bb.x1 <= fig.bbox.width and bb.y1 <= fig.bbox.height
    assert not bb.overlaps(ax.get_window_extent(r))
    plt.close(fig)


@pytest.mark.slow
def test_demo_panels_print_the_cues_and_name_faded_floors(campus, tmp_path):
    import matplotlib.pyplot as plt

    from signloc.cli import demo_cmd

    a = campus.arrays()
    trav = np.nonzero(a.traversable)[0][:50]
    snap = {"xyz": a.pos[trav], "weight": np.full(len(trav), 1 / len(trav)),
            "heading": np.zeros(len(trav)), "rec": {"x": a.pos[trav[0], 0], "y": a.pos[trav[0], 1],
                                                     "heading": 0.0, "confidence": 0.4},
            "i": 1, "gt": a.ids[trav[1]], "gt_heading": 1.0, "ok": False,
            "cues": [("Seminar Room 14 01-23", {"LEFT": 0.8, "STRAIGHT": 0.2}),
                     ("Canteen", {"RIGHT": 1.0})]}
    closed = []
    real_close = plt.close
    plt.close = lambda fig=None: closed.append(fig)  # keep the figure to inspect it
    try:
        demo_cmd.plot_sequence(campus, [snap], tmp_path / "d.png", "seq: a title")
    finally:
        plt.close = real_close
    fig = closed[0]
    ax = fig.axes[0]
    texts = " ".join(t.get_text() for t in ax.texts)
    assert "Seminar Room 14 01-23: LEFT 0.80, STRAIGHT 0.20" in texts and "Canteen: RIGHT 1.00" in texts
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "other floors (faded)" in legend and "ground truth (arrow: heading)" in legend
    _check_axes(ax, fig.canvas.get_renderer())
    real_close(fig)
