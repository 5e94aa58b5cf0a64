"""Bond-graph diagrams: every shipped model draws to SVG and PNG, legibly (no label overlaps another label or
a node box), with half-arrows at the power-receiving end, causal strokes where causality puts them, thicker
vector bonds with their size, and arrays of components collapsed into one node."""

from __future__ import annotations

import functools
import itertools
import re
import shutil
import struct
import subprocess
import textwrap
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bondgraph.passes.causality import assign_causality
from bondgraph.draw import (FIELD_NOTE, bond_width, box_exit, causal_stroke, diagram, draw, half_arrow, layout,
                            render, to_dot, write_figure)
from bondgraph.language.loader import load_model

from .conftest import MODEL_NAMES, MODELS

SVG = "{http://www.w3.org/2000/svg}"


@functools.lru_cache(maxsize=None)
def graph_of(name: str, **overrides):
    return load_model(MODELS / f"{name}.py", overrides).graph


@functools.lru_cache(maxsize=None)
def drawn(name: str, collapse: bool = True):
    """(diagram, figure) of a shipped model, laid out and rendered once per test session."""
    d = layout(diagram(graph_of(name), collapse=collapse))
    return d, render(d)


def _boxes(fig):
    """Window extents (pixels) of every text and every node box of a rendered diagram."""
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    texts = [(t.get_text(), t.get_window_extent(renderer)) for t in ax.texts]
    patches = [p.get_window_extent(renderer) for p in ax.patches]
    return texts, patches


def _area(a, b) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w * h if w > 0 and h > 0 else 0.0


# ------------------------------------------------------------------------------------------ every model
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_model_draws_to_svg_and_png(name, tmp_path):
    d, fig = drawn(name)
    svg, png = tmp_path / f"{name}.svg", tmp_path / f"{name}.png"
    write_figure(fig, svg)
    write_figure(fig, png)

    root = ET.parse(svg).getroot()
    texts = {"".join(t.itertext()).strip() for t in root.iter(f"{SVG}text")}
    for node in d.nodes.values():
        for line in node.label.split("\n"):
            assert line in texts, f"label {line!r} missing from the SVG of {name}"
    ids = [el.get("id", "") for el in root.iter()]
    for prefix in ("bond:", "arrow:", "stroke:"):
        assert sum(i.startswith(prefix) for i in ids) == len(d.edges), prefix
    assert len(d.edges) >= 1 and len(d.nodes) >= 2

    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = struct.unpack(">II", data[16:24])
    assert w >= 400 and h >= 200


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_labels_do_not_overlap(name):
    _, fig = drawn(name)
    texts, patches = _boxes(fig)
    width, height = fig.canvas.get_width_height()
    for (a, box_a), (b, box_b) in itertools.combinations(texts, 2):
        assert _area(box_a, box_b) < 1.0, f"{name}: '{a}' overlaps '{b}'"
    for a, b in itertools.combinations(patches, 2):
        assert _area(a, b) < 1.0, f"{name}: two node boxes overlap"
    for text, box in texts:
        assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= width + 1 and box.y1 <= height + 1, text
        if not any(_area(box, p) > 0.9 * box.width * box.height for p in patches):  # not a node label
            assert all(_area(box, p) < 1.0 for p in patches), f"{name}: '{text}' overlaps a node"


# ------------------------------------------------------------------------------------------ geometry
@pytest.mark.parametrize("angle", np.linspace(0, 2 * np.pi, 7)[:-1])
def test_half_arrow_is_one_barb_behind_the_tip_on_the_left(angle):
    tail = np.array([0.3, -0.2])
    u = np.array([np.cos(angle), np.sin(angle)])
    tip = tail + 2.0 * u
    barb, end = half_arrow(tail, tip, 0.1)
    np.testing.assert_allclose(end, tip)
    back = barb - tip
    assert np.dot(back, u) == pytest.approx(-0.1)  # behind the tip, along the bond
    assert u[0] * back[1] - u[1] * back[0] > 0.05  # on the left of the direction of power


@pytest.mark.parametrize("at_tip", [True, False])
def test_causal_stroke_is_perpendicular_at_its_end(at_tip):
    tail, tip = np.array([1.0, 1.0]), np.array([4.0, 5.0])
    p, q = causal_stroke(tail, tip, at_tip, 0.2)
    np.testing.assert_allclose((p + q) / 2, tip if at_tip else tail)
    assert np.dot(q - p, tip - tail) == pytest.approx(0.0, abs=1e-12)
    assert np.hypot(*(q - p)) == pytest.approx(0.4)


def test_box_exit_lands_on_the_box_edge():
    centre, half = np.array([1.0, 2.0]), np.array([0.5, 0.25])
    for far in ([10.0, 2.0], [1.0, -8.0], [4.0, 4.0], [-3.0, 1.0]):
        p = box_exit(centre, np.array(far), centre, half)
        assert np.max(np.abs(p - centre) / half) == pytest.approx(1.0)


def _line(fig, gid):
    (line,) = [ln for ln in fig.axes[0].lines if ln.get_gid() == gid]
    return np.column_stack(line.get_data())


def test_strokes_and_arrows_sit_where_causality_and_power_say():
    d, fig = drawn("mass_spring_damper")
    # Se imposes effort (stroke away from it); I and C integral; R in resistance causality (sets effort)
    expected = {"force->velocity": "velocity", "velocity->mass": "mass", "velocity->spring": "velocity",
                "velocity->damper": "velocity"}
    assert {e.bond: e.stroke_at for e in d.edges} == expected
    for e in d.edges:
        stroke = _line(fig, f"stroke:{e.bond}").mean(axis=0)
        tip = _line(fig, f"arrow:{e.bond}")[1]
        dist = {k: float(np.hypot(*(stroke - d.positions[k]))) for k in (e.src, e.dst)}
        assert min(dist, key=dist.get) == e.stroke_at
        to_dst = np.hypot(*(tip - d.positions[e.dst]))
        assert to_dst < np.hypot(*(tip - d.positions[e.src]))


@pytest.mark.parametrize("name", ["mass_spring_damper", "point_mass_3d", "sphere_drop", "chain_scalar"])
def test_strokes_agree_with_the_causality_pass(name):
    graph = graph_of(name)
    d = diagram(graph, collapse=False)
    causality = assign_causality(graph)
    for e in d.edges:
        bond = graph.bonds[e.bond]
        setter = causality.effort_by[bond.name]
        assert e.stroke_at == (bond.dst if setter == bond.src else bond.src)


def test_vector_bonds_are_thicker_and_sized():
    assert bond_width(1) < bond_width(3) < bond_width(540) <= bond_width(1620)
    _, scalar = drawn("mass_spring_damper")
    d, vector = drawn("point_mass_3d")
    def bond_widths(fig):
        return [ln.get_linewidth() for ln in fig.axes[0].lines if (ln.get_gid() or "").startswith("bond:")]

    assert min(bond_widths(vector)) > max(bond_widths(scalar))
    sizes = [t.get_text() for t in vector.axes[0].texts if (t.get_gid() or "").startswith("size:")]
    assert sizes == ["3"] * len(d.edges)
    assert not [t for t in scalar.axes[0].texts if (t.get_gid() or "").startswith("size:")]


# ------------------------------------------------------------------------------------------ collapsing
def test_arrays_collapse_to_one_node_and_fields_show_their_ports():
    d, _ = drawn("sphere_drop")
    assert d.nodes["contact"].kind == "array"
    assert "contact ×180" in d.nodes["contact"].label
    assert not [k for k in d.nodes if k.startswith("contact.")]
    # every node standing for many ports says how many the same way: xN after the name
    assert d.nodes["block.stiffness"].label == f"C:block.stiffness ×1620\n{FIELD_NOTE}"
    assert d.nodes["block.inertia"].label == "I:block.inertia ×1620"
    assert d.nodes["block.v"].label == "1:block.v ×1620"
    assert d.nodes["contact"].label == "contact ×180\narray of 19 elements"
    assert not [n.label for n in d.nodes.values() if "ports" in n.label]
    notes = {e.bond: e.note for e in d.edges}
    assert notes["contact.point->top"] == "3×180" and notes["block.v->block.stiffness"] == "1620"
    assert notes["ball.gravity->ball.v"] == "3"
    full, _ = drawn("sphere_drop", collapse=False)
    assert "C:contact.gap ×180" in full.nodes["contact.gap"].label
    assert len(full.nodes) == len(graph_of("sphere_drop").elements)
    chain, _ = drawn("chain")
    assert chain.nodes["cell"].label.startswith("cell ×10")


def _across(points, origin, n):
    return (np.asarray(points) - origin) @ n


@pytest.mark.parametrize("name", ["chain", "sphere_drop"])
def test_parallel_bonds_keep_their_arrowheads_and_strokes_apart(name):
    """Bonds joining the same two nodes (the chain's two through its coupling, the sphere's gyrator pair) lie
    side by side with each half-arrow on the outer side, and no barb or causal stroke reaches a neighbour."""
    d, fig = drawn(name)
    pairs = {}
    for e in d.edges:
        pairs.setdefault(frozenset((e.src, e.dst)), []).append(e)
    groups = [edges for edges in pairs.values() if len(edges) > 1]
    assert groups
    for edges in groups:
        a, b = sorted({edges[0].src, edges[0].dst})
        origin = d.positions[a]
        u = (d.positions[b] - origin) / np.hypot(*(d.positions[b] - origin))
        n = np.array([-u[1], u[0]])
        lines = {e.bond: _line(fig, f"bond:{e.bond}") for e in edges}
        place = {bond: float(_across(xy, origin, n).mean()) for bond, xy in lines.items()}
        width = {e.bond: [ln.get_linewidth() for ln in fig.axes[0].lines if ln.get_gid() == f"bond:{e.bond}"][0]
                 / 72 for e in edges}
        assert min(abs(place[x] - place[y]) for x, y in itertools.combinations(place, 2)) > 0.15
        for e in edges:
            others = [place[o] for o in place if o != e.bond]
            barb = float(_across(_line(fig, f"arrow:{e.bond}")[0], origin, n))
            if len(edges) == 2:  # two bonds: each barb points away from the other
                assert (barb - place[e.bond]) * (place[e.bond] - others[0]) > 0, (name, e.bond)
            marks = [barb] + list(_across(_line(fig, f"stroke:{e.bond}"), origin, n))
            for other, o in zip([x for x in place if x != e.bond], others):
                for x in marks:
                    between = min(place[e.bond], x) <= o <= max(place[e.bond], x)
                    assert not between and abs(x - o) > width[other] / 2 + 0.01, (name, e.bond, other)


def test_a_causal_conflict_is_drawn_without_strokes(tmp_path):
    from bondgraph import BondGraph, I, One, Sf

    g = BondGraph("conflict")
    g.add(Sf("a", flow=1.0))
    g.add(Sf("b", flow=2.0))
    g.add(One("j"))
    g.add(I("m", mass=1.0))
    g.connect("a", "j")
    g.connect("b", "j")
    g.connect("j", "m")
    d = draw(g, tmp_path / "conflict.svg")
    assert d.causality_error and "'j'" in d.causality_error and "Sf 'b'" in d.causality_error
    assert all(e.stroke_at is None for e in d.edges)
    assert "no causal strokes" in (tmp_path / "conflict.svg").read_text()


# ------------------------------------------------------------------------------------------ Graphviz source
_QUOTED = re.compile(r'"((?:[^"\\]|\\.)*)"')
EVIL = ['src"; a -> b [label=x]', 'j\\N\n<b>}', "m{", "back\\", "r // not a comment"]


def _evil_graph():
    from bondgraph import BondGraph, I, One, R, Se

    g = BondGraph('evil" } digraph {')
    source, junction, mass, end, damper = EVIL
    g.add(Se(source, effort=1.0))
    g.add(One(junction))
    g.add(I(mass, mass=1.0))
    g.add(One(end))
    g.add(R(damper, r=1.0))
    g.connect(source, junction)
    g.connect(junction, mass)
    g.connect(junction, end)
    g.connect(end, damper)
    return g


def _dot_structure(text: str) -> str:
    """The DOT text with every quoted string replaced by Q and the comment lines dropped: what is left must be
    only DOT's own syntax."""
    body = "\n".join(line for line in text.splitlines() if not line.startswith("//"))
    return _QUOTED.sub("Q", body)


def test_dot_source_quotes_every_name(tmp_path):
    d = layout(diagram(_evil_graph()))
    text = to_dot(d)
    structure = _dot_structure(text)
    assert re.fullmatch(r"digraph Q \{\n(  [^\n]*;\n)*\}\n?", structure), structure
    statements = structure.splitlines()[1:-1]
    nodes = [s for s in statements if re.fullmatch(r"  Q \[.*\];", s)]
    edges = [s for s in statements if re.fullmatch(r"  Q -> Q \[.*\];", s)]
    assert len(nodes) == len(d.nodes) == 5 and len(edges) == len(d.edges) == 4
    for statement in statements:  # outside the quotes: only attribute names, numbers and separators
        assert re.fullmatch(r"  (graph|node|edge|Q|Q -> Q) \[([a-z]+=(Q|[0-9.]+)(, )?)+\];", statement), statement
    ids = set(_QUOTED.findall(text))
    for name in EVIL:  # each name once as a node ID: quote and backslash escaped, the newline as two characters
        shown = name.replace("\n", "\\n").replace("\\", "\\\\").replace('"', '\\"')
        assert shown in ids, (name, shown)
    path = tmp_path / "evil.dot"
    assert draw(_evil_graph(), path).nodes.keys() == d.nodes.keys()
    assert path.read_text() == text  # deterministic


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz (dot) is not installed")
@pytest.mark.parametrize("name", ["evil", "chain", "sphere_drop"])
def test_graphviz_reads_the_source(name, tmp_path):
    graph = _evil_graph() if name == "evil" else graph_of(name)
    path = tmp_path / f"{name}.dot"
    d = draw(graph, path)
    proc = subprocess.run(["dot", "-Tsvg", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    root = ET.fromstring(proc.stdout)
    groups = [g for g in root.iter(f"{SVG}g") if g.get("class") in ("node", "edge")]
    assert sum(g.get("class") == "node" for g in groups) == len(d.nodes)
    assert sum(g.get("class") == "edge" for g in groups) == len(d.edges)
    texts = ["".join(t.itertext()) for t in root.iter(f"{SVG}text")]
    for node in d.nodes.values():  # each label line as the PNG shows it
        for line in node.label.split("\n"):
            assert line in texts, (name, line)


def test_same_model_same_svg_bytes(tmp_path):
    graph = graph_of("rlc")
    draw(graph, tmp_path / "a.svg")
    draw(graph, tmp_path / "b.svg")
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()


# ------------------------------------------------------------------------------------------ command line
def test_cli_draw(tmp_path, capsys):
    from bondgraph.cli import main

    out = tmp_path / "chain.png"
    assert main(["draw", str(MODELS / "chain.py"), "-o", str(out), "--set", "N=3", "--expand"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}" and out.read_bytes()[:4] == b"\x89PNG"

    assert main(["draw", str(MODELS / "rlc.py"), "-o", str(tmp_path / "rlc.jpg")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and ".svg" in err
    assert not (tmp_path / "rlc.jpg").exists()

    model = tmp_path / "conflict.py"
    model.write_text(textwrap.dedent("""
        from bondgraph import BondGraph, I, One, Sf
        def build():
            g = BondGraph("conflict")
            g.add(Sf("a", flow=1.0)); g.add(Sf("b", flow=2.0)); g.add(One("j")); g.add(I("m", mass=1.0))
            g.connect("a", "j"); g.connect("b", "j"); g.connect("j", "m")
            return g
        """))
    assert main(["draw", str(model), "-o", str(tmp_path / "conflict.svg")]) == 0
    assert capsys.readouterr().err.startswith("warning: drawn without causal strokes")


def test_cli_draw_dot(tmp_path, capsys):
    from bondgraph.cli import main

    out = tmp_path / "chain.dot"
    assert main(["draw", str(MODELS / "chain.py"), "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}" and out.read_text().count("digraph") == 1
    assert main(["draw", str(MODELS / "chain.py"), "--format", "dot"]) == 0  # to stdout
    assert capsys.readouterr().out == out.read_text()
    other = tmp_path / "chain.txt"
    assert main(["draw", str(MODELS / "chain.py"), "--format", "dot", "-o", str(other)]) == 0
    assert other.read_text() == out.read_text()
    capsys.readouterr()
    for argv, words in (([], "error: draw needs -o FILE (only --format dot prints to stdout)"),
                        (["--format", "png", "-o", str(tmp_path / "x.svg")],
                         f"error: -o '{tmp_path / 'x.svg'}': its suffix does not match --format png"),
                        (["--format", "dot", "-o", str(tmp_path / "x.png")],
                         f"error: -o '{tmp_path / 'x.png'}': its suffix does not match --format dot"),
                        (["-o", str(tmp_path / "x.txt")], f"error: -o '{tmp_path / 'x.txt'}': must end in"),
                        (["--format", "dot", "-o", str(MODELS / "chain.py")], "is the model")):
        assert main(["draw", str(MODELS / "chain.py"), *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, (argv, err)
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.svg").exists()


def test_cli_draw_has_complete_help(capsys):
    from bondgraph.cli import main

    with pytest.raises(SystemExit) as done:
        main(["draw", "--help"])
    text = capsys.readouterr().out
    assert done.value.code == 0
    for word in ("half-arrow", "causal strokes", "thicker", "array of components", "--expand", "--set", "-o",
                 "--format", "Graphviz", "×N"):
        assert word in text


def test_an_array_named_like_an_element_gets_its_own_node():
    from bondgraph import TF, BondGraph, I, One, Se
    from bondgraph.language.elements import Modulus

    g = BondGraph("clash")
    g.add(Se("cell", effort=1.0))
    g.add(TF("spread", Modulus.spread(3)))
    with g.array("cell", 3):
        g.add(One("v"))
        g.add(I("mass", mass=1.0))
        g.connect("v", "mass")
    g.connect("cell", "spread")
    g.connect("spread", "cell.v")
    d = diagram(g)
    assert set(d.nodes) == {"cell", "spread", "cell (array)"}
    assert d.nodes["cell"].label == "Se:cell" and d.nodes["cell (array)"].label.startswith("cell ×3")
    assert {(e.src, e.dst) for e in d.edges} == {("cell", "spread"), ("spread", "cell (array)")}
