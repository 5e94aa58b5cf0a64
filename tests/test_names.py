"""Text from a model is never code: every channel from a user's string into generated text (docstring,
comments, identifiers, string and number literals, LaTeX, SVG, terminal text), tried with hostile names,
and a property test over random names and random small graphs."""

from __future__ import annotations

import ast
import builtins
import importlib.util
import io
import itertools
import keyword
import math
import sys
import tokenize
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bondgraph import C, I, BondGraph, One, R, Se, Zero
from bondgraph.passes import derive
from bondgraph.language.names import RESERVED, Namer, escape, identifier, label, literal, one_line, tex_text
from bondgraph.language.symbols import t as t_sym
from codegen import generate

MARK = "_bondgraph_pwned"
PAYLOAD = f'__import__("builtins").__setattr__("{MARK}", 1)'
#: Names that would run PAYLOAD if pasted into a docstring, a comment or a line of code.
HOSTILE = [
    f'x\n"""\n{PAYLOAD}\n"""',
    f"x'''\n{PAYLOAD}\n'''",
    f'm\n        {PAYLOAD}\n        #',
    f"f\r{PAYLOAD}#",
    f"g\r\n{PAYLOAD}\r\n#",
    f'q"""; {PAYLOAD}; """',
    f"u\u2028{PAYLOAD}",
    f"v\x00\x0c{PAYLOAD}",
    f"end\\",
    f"w\x85{PAYLOAD}",
]
_counter = itertools.count()
_EVENTS: list[str] = []
_WATCH = {"os.system", "subprocess.Popen", "os.exec", "os.posix_spawn", "os.spawn", "os.remove", "shutil.rmtree"}


def _audit(event, args):
    if event in _WATCH:
        _EVENTS.append(event)


sys.addaudithook(_audit)


def _import(path: Path):
    spec = importlib.util.spec_from_file_location(f"_names_test_{next(_counter)}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _compile(graph: BondGraph, tmp_path: Path, **kwargs):
    """Generate, write and import; check that importing ran nothing of the names."""
    module = generate(derive(graph), source_name=kwargs.pop("source_name", "models/x.py"), **kwargs)
    path = tmp_path / f"m{next(_counter)}.py"
    path.write_text(module.source, encoding="utf-8")
    if module.sidecar:
        module.write(path)
    before = len(_EVENTS)
    imported = _import(path)
    assert not hasattr(builtins, MARK), "a name ran as code"
    assert len(_EVENTS) == before, f"importing the module did {_EVENTS[before:]}"
    return imported, module.source


def _oscillator(names: dict[str, str], graph_name: str = "osc", params: dict[str, float] | None = None):
    """Se -> 1: I, C, C2, R, named by ``names`` (keys: src, junction, mass, spring, spring2, damper)."""
    g = BondGraph(graph_name)
    params = params or {"F": 1.0, "m": 2.0, "k": 0.4, "c": 3.0}
    F, m, k, c = g.parameters_from(**params)
    n = names
    g.add(Se(n["src"], effort=F))
    g.add(One(n["junction"]))
    g.add(I(n["mass"], mass=m))
    g.add(C(n["spring"], stiffness=k))
    g.add(C(n["spring2"], stiffness=2 * k))
    g.add(R(n["damper"], r=c))
    g.connect(n["src"], n["junction"])
    for key in ("mass", "spring", "spring2", "damper"):
        g.connect(n["junction"], n[key])
    g.set_initial(n["mass"], 1.0)
    return g


PLAIN = {"src": "src", "junction": "j", "mass": "mass", "spring": "spring", "spring2": "spring2",
         "damper": "damper"}


def _close(a, b) -> bool:
    """Equal up to the order sympy puts terms in (it sorts them by name)."""
    return np.allclose(a, b, rtol=1e-14, atol=1e-15)


def _comments_and_docstring(source: str) -> tuple[list[str], str]:
    comments = [tok.string for tok in tokenize.generate_tokens(io.StringIO(source).readline)
                if tok.type == tokenize.COMMENT]
    return comments, ast.get_docstring(ast.parse(source))


# ------------------------------------------------------------------------------------------ the layer
@given(st.text())
def test_escape_is_one_printable_line_that_reads_back_in_a_docstring(text):
    out = escape(text)
    assert out.isprintable() and '"""' not in out
    assert ast.literal_eval(f'"""{out}"""') == text  # injective, and a docstring shows the name itself


@given(st.text(), st.text())
def test_namer_never_maps_two_names_to_one_identifier(a, b):
    namer = Namer()
    x, y = namer.fresh(a), namer.fresh(b)
    assert x != y
    for ident in (x, y):
        assert ident.isascii() and ident.isidentifier() and not keyword.iskeyword(ident)
        assert ident not in RESERVED and not ident.startswith("_")
    assert namer.origin[x] == a and namer.origin[y] == b


def test_identifiers_read_like_the_names():
    assert [identifier(s) for s in ("mass.p", "µ", "ℌ", "m²", "Δx", "é", "2x", "")] == \
        ["mass_p", "mu", "H", "m2", "Deltax", "e", "n2x", "n"]


_DATA = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text() | st.binary(),
                     lambda inner: st.lists(inner, max_size=3) | st.tuples(inner, inner)
                     | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=8)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@given(_DATA)
def test_literal_evaluates_back_to_the_value(value):
    assert _same(eval(literal(value), {"__builtins__": {"float": float, "complex": complex}}), value)


def test_literal_of_an_unknown_object_is_its_repr_as_a_string():
    class Evil:
        def __repr__(self):
            return PAYLOAD

    assert literal(Evil()) == repr(PAYLOAD) and ast.literal_eval(literal(Evil())) == PAYLOAD
    assert literal(np.array([1.0, np.inf])) == "[1.0, float('inf')]"


# ------------------------------------------------------------------------------------------ channels
@pytest.mark.parametrize("hostile", HOSTILE)
def test_graph_name_in_the_docstring(tmp_path, hostile):
    module, source = _compile(_oscillator(PLAIN, graph_name=hostile), tmp_path)
    assert f"Simulator for bond graph '{hostile}'." in module.__doc__


def test_model_file_name_and_set_values_in_the_docstring(tmp_path):
    value = f'""" if {PAYLOAD} else """'
    module, _ = _compile(_oscillator(PLAIN), tmp_path, source_name=f'models/a""";{PAYLOAD};""".py',
                         overrides={"label": value})
    assert f'from models/a""";{PAYLOAD};""".py' in module.__doc__
    assert f"with label={value!r}" in module.__doc__


@pytest.mark.parametrize("hostile", HOSTILE)
def test_element_names_in_comments_and_identifiers(tmp_path, hostile):
    from bondgraph.language.symbols import effort, state

    names = dict(PLAIN, mass=hostile, damper=hostile + "R", src=hostile + "S")
    graph = _oscillator(names)
    graph.output(hostile, state(hostile))  # a placeholder whose element name holds brackets and quotes
    graph.output(hostile + "e", effort(f"{names['junction']}->{hostile}R"))
    module, source = _compile(graph, tmp_path)
    outputs = module.Model().outputs(0.0, np.array([0.7, -0.2, 0.3]))
    assert outputs[hostile] == 0.7 and outputs[hostile + "e"] == pytest.approx(3.0 * 0.7 / 2.0)
    plain, _ = _compile(_oscillator(PLAIN), tmp_path)
    x = np.array([0.7, -0.2, 0.3])
    assert _close(module.Model().rhs(0.0, x), plain.Model().rhs(0.0, x))
    assert module.Model().state_names[0] == hostile + ".p"
    comments, _ = _comments_and_docstring(source)
    assert f"# {escape(hostile)} (I)" in comments


def test_eliminated_and_loop_elements_in_the_docstring(tmp_path):
    g = BondGraph("rigid")
    g.add(Se(HOSTILE[0], effort=1.0))
    g.add(One("j"))
    g.add(I("a", mass=1.0))
    g.add(I(HOSTILE[2], mass=2.0))  # in derivative causality: eliminated
    g.connect(HOSTILE[0], "j")
    g.connect("j", "a")
    g.connect("j", HOSTILE[2])
    module, _ = _compile(g, tmp_path)
    assert f"Derivative causality eliminated for: {HOSTILE[2]}." in module.__doc__
    g = BondGraph("loop")
    g.add(Se("source", effort=5.0))
    g.add(One("series"))
    g.add(R(HOSTILE[3], r=100.0))
    g.add(Zero("mid"))
    g.add(R(HOSTILE[4], r=220.0))
    g.add(One("branch"))
    g.add(R("R3", r=470.0))
    g.add(C("cap", compliance=1e-3))
    g.chain("source", "series", "mid", "branch", "cap")
    g.connect("series", HOSTILE[3])
    g.connect("mid", HOSTILE[4])
    g.connect("branch", "R3")
    module, _ = _compile(g, tmp_path)
    assert HOSTILE[3] in module.__doc__ and HOSTILE[4] in module.__doc__


def test_look_alike_names_stay_different_variables(tmp_path):
    """H and ℌ are one Python identifier after NFKC normalisation: two springs must stay two."""
    module, source = _compile(_oscillator(dict(PLAIN, spring="H", spring2="ℌ")), tmp_path)
    plain, _ = _compile(_oscillator(PLAIN), tmp_path)
    x = np.array([0.0, 1.0, 1.0])
    rhs = module.Model().rhs(0.0, x)
    assert rhs[0] == pytest.approx(1.0 - 0.4 - 0.8) and _close(rhs, plain.Model().rhs(0.0, x))
    assert source.isascii() or all(name.isascii() for name in _identifiers(source))


def _identifiers(source: str) -> set[str]:
    return {node.id for node in ast.walk(ast.parse(source)) if isinstance(node, ast.Name)}


@pytest.mark.parametrize("names", [{"F": "abs", "m": "float", "k": "dict", "c": "min"},
                                   {"F": "m²", "m": "µ", "k": "k\x00", "c": "self"},
                                   {"F": "x", "m": "t", "k": "numpy", "c": "Model"}])
def test_parameter_names_that_the_generated_code_uses(tmp_path, names):
    values = dict(zip(names.values(), (1.0, 2.0, 0.4, 3.0)))
    module, source = _compile(_oscillator(PLAIN, params=values), tmp_path)
    plain, _ = _compile(_oscillator(PLAIN), tmp_path)
    x = np.array([0.7, -0.2, 0.3])
    assert _close(module.Model().rhs(0.0, x), plain.Model().rhs(0.0, x))
    assert set(module.PARAMETERS) == set(values)  # overrides keep the user's names
    first = list(values)[0]
    assert module.Model(**{first: 2.0}).rhs(0.0, x)[0] == pytest.approx(plain.Model(F=2.0).rhs(0.0, x)[0])


def test_numbers_that_are_not_finite_print_so_that_they_import(tmp_path):
    g = _oscillator(PLAIN)
    module, _ = _compile(g, tmp_path, scene={"max_step": float("inf"), "low": -float("inf"), "x": float("nan")},
                         structural={"n": float("nan"), "obj": type("Evil", (), {"__repr__": lambda s: PAYLOAD})()})
    assert module.SCENE["max_step"] == math.inf and module.SCENE["low"] == -math.inf
    assert math.isnan(module.SCENE["x"]) and math.isnan(module.STRUCTURAL_PARAMETERS["n"])
    assert module.STRUCTURAL_PARAMETERS["obj"] == PAYLOAD


def test_an_initial_state_that_is_not_finite_is_refused():
    from bondgraph.language.errors import ParameterError

    g = _oscillator(PLAIN)
    with pytest.raises(ParameterError, match="'mass'.*not finite"):
        g.set_initial("mass", float("nan"))
    g.initial["mass"] = float("inf")  # past set_initial's check: derive refuses it too
    with pytest.raises(ParameterError, match="initial value of 'mass' is not finite"):
        derive(g)


def test_an_unresolved_placeholder_never_prints_as_code():
    from bondgraph import state
    from codegen.printer import CodePrinter

    with pytest.raises(Exception, match="not resolved"):
        CodePrinter(set())(state(f"ghost){PAYLOAD}#") + 1)


@pytest.mark.parametrize("hostile", HOSTILE + ["\\input{/etc/passwd}", "a$b^c~d{e}%f#g&h_i", "m²"])
def test_latex_channel(hostile):
    from bondgraph.report import to_latex

    tex = to_latex(derive(_oscillator(dict(PLAIN, mass=hostile), graph_name=hostile)))
    assert tex.isascii()
    assert all(line.isprintable() for line in tex.splitlines())
    assert r"\input{" not in tex
    assert tex_text(hostile) in tex


@pytest.mark.parametrize("hostile", HOSTILE + ["<script>alert(1)</script>", "a & b", "$x^2$"])
def test_svg_channel(tmp_path, hostile):
    from bondgraph.draw import draw

    target = tmp_path / "g.svg"
    draw(_oscillator(dict(PLAIN, mass=hostile), graph_name=hostile), target)
    text = target.read_text(encoding="utf-8")
    root = ET.fromstring(text)  # well-formed XML: no control character, no unescaped markup
    assert not any(el.tag.endswith("script") for el in root.iter())
    assert all(ch.isprintable() or ch in "\n\t" for ch in text)
    if hostile == "$x^2$":  # drawn as the name, not as mathtext
        assert "I:$x^2$" in text


@pytest.mark.parametrize("hostile", HOSTILE + ["\x1b[2J\x1b[31mred"])
def test_text_report_and_error_lines_are_printable(hostile):
    from bondgraph.report import to_text

    text = to_text(derive(_oscillator(dict(PLAIN, mass=hostile), graph_name=hostile)))
    assert all(line.isprintable() for line in text.splitlines())
    assert "\x1b" not in text
    assert one_line(f"no element named '{hostile}'").isprintable()


def test_cli_error_names_the_culprit_on_one_line(tmp_path, capsys):
    from bondgraph.cli import main

    model = tmp_path / "bad.py"
    model.write_text("from bondgraph import BondGraph, One\n"
                     "def build():\n"
                     "    g = BondGraph('g')\n"
                     f"    g.add(One({HOSTILE[2]!r}))\n"
                     f"    g.add(One({HOSTILE[2]!r}))\n"
                     "    return g\n")
    assert main(["check", str(model)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: duplicate element name")
    assert one_line(HOSTILE[2]) in err


# ------------------------------------------------------------------------------------------ property
_PIECES = st.sampled_from(['"""', "'''", "\n", "\r", "\r\n", "#", "\\", "\x00", "\u2028", "\x85", "\t", "ℌ",
                           "H", "²", "µ", "é", "self", "abs", "_dx", "x", "numpy", " ", ".", "->", "(", ")",
                           "[0]", "<", ">", "%", "$", "{", "}", PAYLOAD, "        "])
_NAMES = st.one_of(st.text(min_size=1, max_size=12),
                   st.lists(_PIECES, min_size=1, max_size=6).map("".join),
                   st.text(min_size=300, max_size=400))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(names=st.lists(_NAMES, min_size=8, max_size=8, unique=True), params=st.lists(_NAMES, min_size=4, max_size=4,
                                                                                      unique=True),
       cells=st.integers(1, 3), data=st.data())
def test_random_names_on_random_graphs(tmp_path, names, params, cells, data):
    """The module imports with no side effect, and its rhs equals the one built from plain names."""
    def chain(name_of, param_names, graph_name):
        g = BondGraph(graph_name)
        F, m, k, c = g.parameters_from(**dict(zip(param_names, (1.0, 2.0, 0.4, 3.0))))
        g.add(Se(name_of(0), effort=F))
        previous = name_of(0)
        for cell in range(cells):
            j, mass, spring, damper = (name_of(1 + 4 * cell + i) for i in range(4))
            g.add(One(j))
            g.add(I(mass, mass=m * (cell + 1)))
            g.add(C(spring, stiffness=k))
            g.add(R(damper, r=c))
            g.connect(previous, j)
            for el in (mass, spring, damper):
                g.connect(j, el)
            if cell + 1 < cells:
                coupling = name_of(1 + 4 * cells + cell)
                g.add(Zero(coupling))
                g.connect(j, coupling)
                previous = coupling
        return g

    pool = names + [f"{n}#{i}" for i in range(2) for n in names]  # enough distinct names for 3 cells

    hostile, h_source = _compile(chain(lambda i: pool[i], params, names[0]), tmp_path)
    plain, p_source = _compile(chain(lambda i: f"e{i}", ["F", "m", "k", "c"], "plain"), tmp_path)
    x = np.array(data.draw(st.lists(st.floats(-10, 10), min_size=len(plain.Model().x0),
                                    max_size=len(plain.Model().x0))))
    assert np.allclose(hostile.Model().rhs(0.3, x), plain.Model().rhs(0.3, x), rtol=1e-12, atol=1e-12)
    assert hostile.Model().energy(x) == pytest.approx(plain.Model().energy(x), rel=1e-12, abs=1e-12)
    assert h_source.count("\n") == p_source.count("\n")  # no name added a line


def test_reserved_names_cover_every_global_of_a_generated_module():
    """A user's identifier is a local inside the module's methods: it must not shadow any module global."""
    from .conftest import GENERATED

    for path in sorted(GENERATED.glob("*.py")):
        module = _import(path)
        public = {name for name in vars(module) if not name.startswith("_")}
        assert public <= RESERVED, (path.name, sorted(public - RESERVED))


@pytest.mark.parametrize("atom", [lambda: sp.Dummy(f'{PAYLOAD} or 0#'), lambda: sp.MatrixSymbol(PAYLOAD, 1, 1)[0, 0],
                                  lambda: sp.IndexedBase(PAYLOAD)[0], lambda: sp.Function(PAYLOAD)(t_sym)],
                         ids=["Dummy", "MatrixSymbol", "IndexedBase", "undefined function"])
@pytest.mark.parametrize("where", ["output", "law"])
def test_foreign_sympy_objects_are_refused_by_derive(atom, where):
    """sympy prints a Dummy, a MatrixSymbol, an IndexedBase or an undefined function by pasting its name:
    derive (so check, equations, draw and compile alike) refuses them, naming the user."""
    from bondgraph.language.errors import ModelError

    g = _oscillator(PLAIN)
    if where == "output":
        g.output("o", atom())
    else:
        g.add(R("extra", effort=lambda f: f * atom()))
        g.connect("j", "extra")
    with pytest.raises(ModelError, match="output 'o'" if where == "output" else "R 'extra'"):
        derive(g)


def test_the_printer_refuses_foreign_atoms_too():
    from bondgraph.language.errors import ModelError
    from codegen.printer import CodePrinter

    for atom in (sp.Dummy(PAYLOAD), sp.MatrixSymbol(PAYLOAD, 1, 1)[0, 0], sp.IndexedBase(PAYLOAD)[0]):
        with pytest.raises(ModelError, match="not a variable"):
            CodePrinter(set())(atom + 1)
