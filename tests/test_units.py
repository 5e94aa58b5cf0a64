"""What a run says to its user: the units of a scene's outputs (bondgraph/outputs.py), the run's closing
summary, the axes of its plots and the paper's numbers that a run too short to show them leaves out."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bondgraph.language.errors import OutputError
from bondgraph.outputs import MM, SPHERE_ON_BLOCK, SPHERE_ON_BLOCK_OUTPUTS, Unit, Units, describe_final, units_of


def test_a_unit_shows_its_values_and_labels_an_axis():
    assert MM.label == "mm" and float(MM.show(0.05)) == pytest.approx(50.0)
    assert MM.axis("cm[2]") == "cm[2] (mm)" and Unit("").axis("mu") == "mu"
    units = Units({"ball.position.x": MM})
    assert units["ball.position.x[2]"] is MM and units["ball.position.y"] is None
    assert units.axis("ball.position.x[0]") == "ball.position.x[0] (mm)" and units.axis("other") == "other"


def test_the_scene_table_covers_every_output_state_and_parameter_of_the_scene(coarse):
    """The table of bondgraph/outputs.py stays in step with what bondgraph/scenes.py declares."""
    units = units_of(coarse)
    assert set(SPHERE_ON_BLOCK_OUTPUTS) == set(coarse.OUTPUT_NAMES)
    for name in [*coarse.OUTPUT_NAMES, *coarse.Model().state_names, *coarse.PARAMETERS]:
        assert units[name] is not None or name in ("k_n", "c_n"), name  # those two need the exponent
    assert units["indentation"].label == "mm" and units["contact_area"].label == "mm^2"
    assert units["contact_forces"].label == "N" and units["p"].label == "kg m/s"


def test_the_contact_law_units_follow_the_exponent():
    module = SimpleNamespace(OUTPUT_NAMES=list(SPHERE_ON_BLOCK_OUTPUTS),
                             STRUCTURAL_PARAMETERS={"contact_exponent": 1.5}, SCENE={})
    units = units_of(module)
    assert units["k_n"].label == "N/m^1.5" and units["c_n"].label == "N s/m^2.5"
    module.STRUCTURAL_PARAMETERS = {"contact_exponent": 1}
    assert units_of(module)["c_n"].label == "N s/m"


def test_a_scene_declares_units_and_a_bad_one_is_named():
    module = SimpleNamespace(OUTPUT_NAMES=[], SCENE={"units": {"spring.q": ["m", "mm"], "mass.p": "kg m/s"}})
    units = units_of(module)
    assert units["spring.q"].label == "mm" and units["spring.q"].scale == 1e3 and units["mass.p"].label == "kg m/s"
    assert units_of(SimpleNamespace())["cm"] is None  # a module of other outputs: no units guessed
    with pytest.raises(OutputError, match="'spring.q'.*'km'"):
        units_of(SimpleNamespace(SCENE={"units": {"spring.q": ["m", "km"]}}))
    with pytest.raises(OutputError, match="'x'.*expected a unit"):
        units_of(SimpleNamespace(SCENE={"units": {"x": 3}}))
    with pytest.raises(OutputError, match="must be a dict"):
        units_of(SimpleNamespace(SCENE={"units": ["m"]}))


def _result(outputs, t_end=0.5, n=51, names=("a.q",)):
    t = np.linspace(0.0, t_end, n)
    return SimpleNamespace(t=t, y=np.zeros((len(names), n)), state_names=list(names), outputs=outputs)


def test_the_summary_shows_outputs_in_their_units_never_minus_zero():
    n = 51
    cm = np.tile(np.array([[0.1], [0.02], [0.04576]]), n)
    outputs = {"cm": cm, "indentation": np.full(n, 0.00424), "contact_count": np.full(n, 4.0),
               "contact_area": np.full(n, 2.2857e-4), "p": np.tile([[-0.0], [0.0], [1e-20]], n),
               "contact_forces": np.zeros((n, 3, 3)), "marker": np.ones((n, 7))}
    outputs["contact_forces"][-1, :, 2] = [-6.54, -6.54, -6.54]
    module = SimpleNamespace(OUTPUT_NAMES=[*outputs, "missing"], LANE_OUTPUTS=["contact_forces", "marker"],
                             SCENE={})
    units = Units(SPHERE_ON_BLOCK)
    text = describe_final(_result(outputs), module, units)
    assert text.startswith("outputs at t = 0.5 s: cm = (100, 20, 45.76) mm;")
    assert "indentation = 4.24 mm" in text and "contact_count = 4;" in text and "contact_area = 228.6 mm^2" in text
    assert "p = (0, 0, 1e-20) kg m/s" in text  # a lone tiny value is real, -0 is not printed
    assert "contact_forces (sum of 3 lanes) = (0, 0, -19.62) N" in text
    assert "per lane, in --out: marker" in text and "-0" not in text
    assert all(len(line) <= 100 for line in text.splitlines()) and len(text.splitlines()) <= 4


def test_a_model_without_outputs_shows_its_first_states():
    result = _result({}, t_end=2.0, names=[f"s{i}.q" for i in range(10)])
    result.y[:, -1] = np.arange(10) * 0.5
    text = describe_final(result, SimpleNamespace(OUTPUT_NAMES=[]), Units({"s1.q": MM}))
    assert text.startswith("final state at t = 2 s (and 2 more): s0.q = 0; s1.q = 500 mm; s2.q = 1;")
    assert "s8.q" not in text


def _captured(monkeypatch):
    """Figures the plots module would write, kept open for inspection instead."""
    from bondgraph import plots

    figures = []
    monkeypatch.setattr(plots, "_save", lambda fig, path, tight=True: figures.append(fig) or path)
    return figures


def test_run_plot_labels_its_axes_with_units(monkeypatch):
    from bondgraph import plots

    figures = _captured(monkeypatch)
    result = _result({}, names=["ball.position.x[2]", "free.q"])
    result.y[0] = 0.05
    result.state = lambda name: result.y[result.state_names.index(name)]
    plots.run_states(Path("x.png"), result, ["ball.position.x[2]", "free.q"], Units(SPHERE_ON_BLOCK), "drop")
    axes = figures[0].axes
    assert [ax.get_ylabel() for ax in axes] == ["ball.position.x[2] (mm)", "free.q"]
    assert axes[-1].get_xlabel() == "t (s)"
    assert axes[0].lines[0].get_ydata()[0] == pytest.approx(50.0)


def _fem_result(t_end=1.4):
    """A sphere rolling along a small block: enough of a run for the paper's figures."""
    t = np.linspace(0.0, t_end, 15)
    cm = np.vstack([0.02 + 0.1 * t, np.full_like(t, 0.02), np.full_like(t, 0.0476)])
    x, y, z = np.meshgrid([0.0, 0.1, 0.2], [0.0, 0.04], [0.0, 0.03], indexing="ij")
    nodes = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    dofs = {"x": np.repeat(nodes[:, 0], 3), "y": np.repeat(nodes[:, 1], 3), "z": np.repeat(nodes[:, 2], 3),
            "direction": np.tile([0, 1, 2], len(nodes))}
    names = [f"block.stiffness.q[{i}]" for i in range(3 * len(nodes))]
    return SimpleNamespace(t=t, y=np.zeros((len(names), len(t))), state_names=names,
                           outputs={"cm": cm, "marker": cm + [[0.02], [0], [0]]}), dofs


def test_fig5_shows_the_whole_sphere_in_mm_with_few_ticks(monkeypatch):
    from bondgraph import plots

    figures = _captured(monkeypatch)
    result, dofs = _fem_result()
    plots.sphere_on_mesh(result, dofs, Path("fig5.png"), (0.0, 1.312), radius=0.02)
    for ax in figures[0].axes:
        assert ax.get_xlim()[0] < 0.0 and ax.get_xlim()[1] > 0.2  # the sphere at x = 20 mm, radius 20 mm
        assert ax.get_ylim()[0] < 0.0 and ax.get_ylim()[1] > 0.04
        assert ax.get_xlabel() == "x (mm)" and ax.get_ylabel() == "y (mm)" and ax.get_zlabel() == "z (mm)"
        low, high = ax.get_ylim()
        assert len([v for v in ax.get_yticks() if low <= v <= high]) <= 3  # not crammed


def test_paper_time_plots_are_in_mm(monkeypatch):
    from bondgraph import plots

    figures = _captured(monkeypatch)
    result, _ = _fem_result()
    plots.cm_height(result, Path("fig4.png"), 0.05)
    plots.cm_xyz(result, Path("fig6.png"))
    assert figures[0].axes[0].get_ylabel() == "CM height z (mm)"
    assert figures[0].axes[0].lines[0].get_ydata()[0] == pytest.approx(47.6)
    assert [ax.get_ylabel() for ax in figures[1].axes] == ["CM x (mm)", "CM y (mm)", "CM z (mm)"]
    assert all(ax.get_xlabel() in ("", "t (s)") for ax in figures[1].axes)


# ------------------------------------------------------------------------------- the paper's rest numbers
def _drop(t_end, settle_at=None, n_per_s=200):
    """Case-1-like outputs: a 2 kg sphere falling, touching at 0.1 s, at rest from ``settle_at`` (None: never)."""
    n = int(round(t_end * n_per_s)) + 1
    t = np.linspace(0.0, t_end, n)
    vz = np.where(t < 0.1, -9.81 * t, 0.5 * np.cos(40 * t))
    if settle_at is not None:
        vz = np.where(t >= settle_at, 0.0, vz)
    z = 0.08 - np.concatenate([[0.0], np.cumsum(np.abs(vz[1:]) * np.diff(t))]) * 0.3
    touching = (t >= 0.1).astype(float)
    forces = np.zeros((n, 2, 3))
    forces[:, :, 2] = -9.81 * touching[:, None]
    outputs = {"cm": np.vstack([np.full(n, 0.1), np.full(n, 0.02), z]), "indentation": 0.05 - z,
               "max_deformation": 0.4 * np.clip(0.05 - z, 0, None), "contact_forces": forces,
               "p": np.vstack([np.zeros(n), np.zeros(n), 2.0 * vz]), "L": np.zeros((3, n)),
               "contact_count": 2 * touching, "contact_area": 1e-4 * touching}
    result = SimpleNamespace(t=t, outputs=outputs, stats={"wall_time": 1.0, "compile_time": 0.0, "nfev": 10})
    model = SimpleNamespace(parameters={"mass": 2.0, "radius": 0.02, "g_acc": 9.81})
    return model, result


def test_rest_numbers_only_once_the_sphere_has_come_to_rest():
    from bondgraph import paper

    model, result = _drop(0.2)
    numbers = paper.measure(1, model, result)
    assert not numbers["at_rest"] and not any(k.startswith("rest_") for k in numbers)
    why = numbers["left_out"]["rest_*"]
    assert "still moving" in why and "mm/s" in why
    lines = paper.summary_lines(numbers)
    assert any(line.startswith("  rest_*: left out: the sphere is still moving") for line in lines)
    assert not any(line.endswith(": -0") for line in lines)
    lines = paper.summary_lines(numbers, 1)
    assert "  lateral_drift_mm: 0  (bound < 1e-06: within)" in lines
    assert "  within their bounds: 1 of 6" in lines  # the drift; no bounce yet, no first impact, no rest

    model, result = _drop(1.0, settle_at=0.6)
    numbers = paper.measure(1, model, result)
    assert numbers["at_rest"] and "left_out" not in numbers
    assert numbers["rest_contact_force_over_mg"] == pytest.approx(1.0)
    assert numbers["rest_speed_mm_s"] == 0.0 and numbers["rest_contact_nodes"] == 2

    model, result = _drop(0.05)  # before the touch, and shorter than the rest window
    numbers = paper.measure(1, model, result)
    assert "shorter than the 0.1 s" in numbers["left_out"]["rest_*"]
    assert "first_impact_indentation_mm" not in numbers and "first_impact_*" in numbers["left_out"]


def test_the_roll_numbers_say_why_a_short_run_leaves_them_out():
    from bondgraph import paper

    model, result = _drop(0.3)
    numbers = paper.measure(2, model, result)
    reasons = numbers["left_out"]
    assert "before the controllers engage at 1.5 s" in next(v for k, v in reasons.items() if "rolled" in k)
    assert "at_rest_from_s" in reasons and "at_rest_from_s" not in numbers


def test_sweep_plots_show_lengths_in_mm_and_times_in_s(monkeypatch, tmp_path):
    import matplotlib.pyplot as plt

    from bondgraph import sweep

    rows = [{"height": h, "mu": mu, "indentation:max": 0.1 * h, "indentation:argmax": h, "cm[2]:final": h / 2,
             "contact_count:max": 12.0, "status": "ok"} for h in (0.06, 0.08) for mu in (0.2, 0.8)]
    collected = ["indentation:max", "indentation:argmax", "cm[2]:final", "contact_count:max"]
    result = sweep.SweepResult(rows, list(rows[0]), ["height", "mu"], collected, 1.0, 0)
    monkeypatch.setattr(plt, "close", lambda fig: None)
    before = set(plt.get_fignums())
    sweep.plot_sweep(tmp_path / "s.png", result, "drop", units=Units(SPHERE_ON_BLOCK))
    fig = plt.figure((set(plt.get_fignums()) - before).pop())
    axes = fig.axes[:4]
    assert [ax.get_ylabel() for ax in axes] == ["indentation:max (mm)", "indentation:argmax (s)",
                                                "cm[2]:final (mm)", "contact_count:max"]
    assert {ax.get_xlabel() for ax in axes} == {"height (mm)"}
    line = axes[0].lines[0]
    assert list(line.get_xdata()) == pytest.approx([60.0, 80.0]) and list(line.get_ydata()) == pytest.approx([6, 8])
    assert line.get_label() == "mu=0.2"
    plt.close(fig)
