"""Figures 7.4-7.11 and 8.2-8.6 (orchestrator/comparison/figures.py): every file written, a PNG, not empty."""
import numpy as np

from orchestrator.comparison import figures as fg

PNG = b"\x89PNG\r\n\x1a\n"


def _trace(shift):
    t = np.linspace(35.0, 370.0, 50)
    return {q: (t, np.sin(t / 50.0) + shift) for q in fg.QUANTITIES}


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > 2000


def test_chapter_7_figures_one_png_per_figure_with_every_method(tmp_path):
    traces = {"zeroth": _trace(0.0), "first": _trace(0.1), "shooting": _trace(0.2)}
    files = fg.closed_loop_figures(traces, tmp_path, {"zeroth": "zeroth order"})
    assert [f.number for f in files] == ["7.4", "7.5", "7.6", "7.7", "7.8", "7.9", "7.10", "7.11"]
    for f in files:
        assert f.path.is_file() and _is_png(f.path)
        assert f.curves == ("zeroth order", "first", "shooting")


def test_missing_quantity_still_writes_a_figure_without_curves(tmp_path):
    traces = {"zeroth": {"h_ft": _trace(0.0)["h_ft"]}}
    files = fg.closed_loop_figures(traces, tmp_path, {}, fg.CHAPTER_8_CLOSED_LOOP_FIGURES)
    assert [f.number for f in files] == ["8.4", "8.5", "8.6"]
    assert all(_is_png(f.path) and f.curves == () for f in files)


def test_multiplier_figure_with_profiles_and_point_values(tmp_path):
    t = np.linspace(153.54, 369.6, 30)
    prof = {"shooting": {"P_V": (t, -0.8 + 0 * t), "P_gamma": (t, -860 + t)}}
    f = fg.multiplier_profile_figure("8.2", "staging", prof, tmp_path, {"hjb_first": "HJB first"},
                                     {"hjb_first": {"P_V": -0.85, "P_gamma": -908.0}}, 153.54)
    assert _is_png(f.path)
    assert f.curves == ("shooting", "HJB first at t0")


def test_plot_panels_png_differs_with_data(tmp_path):
    # Two different curves give two different images (the data reach the pixels).
    x = np.linspace(0, 1, 20)
    a = fg.plot_panels(tmp_path / "a.png", "t", [("y [1]", [("a", x, x)])]).read_bytes()
    b = fg.plot_panels(tmp_path / "b.png", "t", [("y [1]", [("a", x, 1 - x)])]).read_bytes()
    assert a != b
