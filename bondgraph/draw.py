"""Bond-graph diagrams: element labels, half-arrows in the power direction, causal strokes, thick vector bonds.

A node that stands for many scalar ports says how many the same way, ``×N`` after its name: an element
evaluated over N lanes ("I:block.inertia ×1620"), a field (a C, I or R whose law is a numeric matrix, such as
an FEM block's stiffness: "C:block.stiffness ×1620", with "field: one matrix law" below) and an array of
components (elements sharing a dotted prefix, collapsed into one node: "contact ×180", with "array of 19
elements" below). Parallel bonds between the same two nodes are drawn side by side with their half-arrows on
the outer sides. Everything is laid out in inches, so that the overlap checks here are the ones a reader
sees, and rendered with matplotlib alone (no Graphviz).

The pipeline is ``diagram(graph)`` (nodes, edges, causality) -> ``layout`` (positions) -> ``render``
(a matplotlib Figure); ``draw(graph, path)`` does all three and writes the file atomically. ``to_dot`` writes
the same diagram as Graphviz source instead (``draw(graph, "x.dot")``), for a user to edit its layout.
"""

from __future__ import annotations

import io
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx
import numpy as np

from .language.errors import BondGraphError, CausalityError
from .language.files import atomic_write
from .language.graph import BondGraph
from .language.names import dot_string, label, one_line

#: Output formats by file suffix (.dot and .gv: Graphviz source).
FORMATS = {".svg": "svg", ".png": "png", ".pdf": "pdf", ".dot": "dot", ".gv": "dot"}
#: Formats by the name ``--format`` takes.
FORMAT_NAMES = ("svg", "png", "pdf", "dot")

FONT_SIZE = 9.0  # points
PAD = 0.05  # inches of box padding around a label
GAP = 0.22  # inches kept free between node boxes
ARROW = 0.12  # half-arrow barb length, inches
STROKE = 0.09  # half length of a causal stroke, inches
PARALLEL = 0.24  # inches between parallel bonds joining the same two nodes (less where the boxes are small)
MIN_BOND = 0.55  # shortest visible bond, inches (room for the arrow, the stroke and a size label)

FILL = {"Se": "#fbe3de", "Sf": "#fbe3de", "C": "#dce9f7", "I": "#dce9f7", "R": "#fcebd2", "TF": "#e3f1da",
        "MTF": "#e3f1da", "GY": "#e3f1da", "MGY": "#e3f1da", "0": "#ececec", "1": "#ececec",
        "array": "#efe3f5", "switched": "#fff1b8"}


@dataclass
class Node:
    """A drawn node: one element, or an array of components collapsed into one."""

    key: str
    label: str
    kind: str  # element kind, or "array"
    members: list[str]
    width: float = 0.0  # box size, inches
    height: float = 0.0
    switched: bool = False  # a switched junction (a hybrid bond graph's mode switch)


@dataclass
class Edge:
    """A drawn bond between two nodes; power is positive from ``src`` to ``dst``."""

    bond: str
    src: str
    dst: str
    size: int
    lanes: int
    stroke_at: str | None  # the node at the end that receives effort (the causal stroke), None if unknown

    @property
    def total(self) -> int:
        return self.size * self.lanes

    @property
    def note(self) -> str:
        """The size annotation: "3", "3×180", "1620"; empty for a scalar bond."""
        if self.total == 1:
            return ""
        if self.size == 1 or self.lanes == 1:
            return str(self.total)
        return f"{self.size}×{self.lanes}"


@dataclass
class Diagram:
    """What is drawn, and where (positions in inches, filled in by :func:`layout`)."""

    name: str
    nodes: dict[str, Node]
    edges: list[Edge]
    causality_error: str | None = None
    positions: dict[str, np.ndarray] = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------- structure
def is_field(element) -> bool:
    """A C, I or R whose law is a numeric matrix: one element standing for many ports."""
    modulus = getattr(element, "modulus", None)
    return element.kind in ("C", "I", "R") and modulus is not None and bool(modulus.terms)


def array_groups(graph: BondGraph) -> dict[str, list[str]]:
    """Arrays of components: elements sharing a dotted prefix, some of them over several lanes, none a field
    (a field's own elements stay visible, as in the paper's Fig. 2). Prefix -> member element names."""
    groups: dict[str, list[str]] = {}
    for el in graph.elements:
        if "." in el.name:
            groups.setdefault(el.name.split(".", 1)[0], []).append(el.name)
    out = {}
    for prefix, members in groups.items():
        elements = [graph.element(m) for m in members]
        if len(members) > 1 and any(el.lanes > 1 for el in elements) and not any(map(is_field, elements)):
            out[prefix] = members
    return out


FIELD_NOTE = "field: one matrix law"


def _element_label(element, lanes_of_bond: int) -> str:
    """``kind:name``, then ``×N`` for an element over N lanes or a field of N ports (a field also says so on a
    second line)."""
    label = f"{element.kind}:{one_line(element.name)}"
    if is_field(element):
        return f"{label} ×{element.lanes}\n{FIELD_NOTE}" if element.lanes > 1 else f"{label}\n{FIELD_NOTE}"
    if lanes_of_bond > 1:
        return f"{label} ×{lanes_of_bond}"
    return label


def diagram(graph: BondGraph, *, collapse: bool = True) -> Diagram:
    """Validate ``graph``, assign causality and build the nodes and edges to draw. A causal conflict does not
    stop the drawing (it is where a picture helps most): the strokes are left out and the error is kept."""
    from .passes.causality import assign_causality

    graph.validate()
    try:
        effort_by = assign_causality(_initial_mode(graph)).effort_by
        error = None
    except CausalityError as exc:
        effort_by, error = {}, str(exc)
    groups = array_groups(graph) if collapse else {}
    # an array's node is keyed by its prefix, unless an element is named so too
    groups = {(p if p not in graph.nx else f"{p} (array)"): members for p, members in groups.items()}
    node_of = {m: key for key, members in groups.items() for m in members}
    nodes: dict[str, Node] = {}
    for el in graph.elements:
        key = node_of.get(el.name, el.name)
        if key in nodes:
            nodes[key].members.append(el.name)
            continue
        if key in groups:
            lanes = max(graph.element(m).lanes for m in groups[key])
            count = len(groups[key])
            prefix = groups[key][0].split(".", 1)[0]
            nodes[key] = Node(key, f"{one_line(prefix)} ×{lanes}\narray of {count} elements", "array", [el.name])
        else:
            lanes = el.lanes
            if el.kind in ("0", "1"):
                lanes = max((b.lanes for b in graph.bonds_of(el.name)), default=1)
            nodes[key] = Node(key, _element_label(el, lanes), el.kind, [el.name])
            switch = graph.switches.get(el.name)
            if switch is not None:
                nodes[key].label += f"\nswitched, initially {'on' if switch.initially else 'off'}"
                nodes[key].switched = True
    edges = []
    for bond in graph.bonds.values():
        src, dst = node_of.get(bond.src, bond.src), node_of.get(bond.dst, bond.dst)
        if src == dst:
            continue  # inside a collapsed array
        setter = effort_by.get(bond.name)
        stroke = None if setter is None else (dst if setter == bond.src else src)
        edges.append(Edge(bond.name, src, dst, bond.size, bond.lanes, stroke))
    return Diagram(graph.name, nodes, edges, error)


# ----------------------------------------------------------------------------------------------- geometry
def unit(v: np.ndarray) -> np.ndarray:
    n = float(np.hypot(*v))
    return v / n if n > 0 else np.array([1.0, 0.0])


def left_normal(u: np.ndarray) -> np.ndarray:
    return np.array([-u[1], u[0]])


def box_exit(inside: np.ndarray, toward: np.ndarray, center: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Where the segment from ``inside`` (a point in the box) to ``toward`` leaves the axis-aligned box."""
    d = toward - inside
    t = 1.0
    for axis in (0, 1):
        if d[axis] > 1e-12:
            t = min(t, (center[axis] + half[axis] - inside[axis]) / d[axis])
        elif d[axis] < -1e-12:
            t = min(t, (center[axis] - half[axis] - inside[axis]) / d[axis])
    return inside + max(t, 0.0) * d


def half_arrow(tail: np.ndarray, tip: np.ndarray, length: float = ARROW) -> tuple[np.ndarray, np.ndarray]:
    """The barb of a bond's half-arrow: from a point behind ``tip`` on the left of the direction of power
    (tail -> tip) to ``tip``. One barb, always on the same side, is the bond-graph half-arrow."""
    u = unit(tip - tail)
    return tip - length * u + 0.7 * length * left_normal(u), tip.copy()


def causal_stroke(tail: np.ndarray, tip: np.ndarray, at_tip: bool, half: float = STROKE
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A causal stroke: perpendicular to the bond, centred on the end that receives the effort."""
    n = left_normal(unit(tip - tail))
    end = tip if at_tip else tail
    return end - half * n, end + half * n


def _across(node: Node, n: np.ndarray) -> float:
    """Half the extent of a node's box along the unit vector ``n``."""
    return abs(n[0]) * node.width / 2 + abs(n[1]) * node.height / 2


def _segments(d: Diagram) -> list[tuple[Edge, np.ndarray, np.ndarray, float, float]]:
    """Each edge as its visible segment (between the node boxes), parallel bonds side by side, with the side
    of the bond (+1 left, -1 right, 0 either) away from its parallel neighbours and the half length its causal
    stroke may have (short enough not to reach a parallel neighbour).

    Parallel bonds are ordered so that each half-arrow (on the left of its direction of power) faces outward:
    the bonds one way on one side, the bonds the other way on the other. They are PARALLEL apart, or less so
    that every one still leaves both boxes through their sides."""
    by_pair: dict[tuple[str, str], list[Edge]] = {}
    for e in d.edges:
        by_pair.setdefault(tuple(sorted((e.src, e.dst))), []).append(e)
    out = []
    for (a, b), edges in by_pair.items():
        pa, pb = d.positions[a], d.positions[b]
        n = left_normal(unit(pb - pa))
        edges = sorted(edges, key=lambda e: e.src == a)  # b -> a on the -n side: its left is -n, outward
        spacing = PARALLEL
        if len(edges) > 1:
            room = min(_across(d.nodes[a], n), _across(d.nodes[b], n)) - 0.03
            spacing = max(min(PARALLEL, 2 * room / (len(edges) - 1)), 0.0)
        stroke = STROKE if len(edges) == 1 else min(STROKE, 0.4 * spacing)
        for i, e in enumerate(edges):
            offset = i - (len(edges) - 1) / 2
            shift = offset * spacing * n
            s, t = d.positions[e.src] + shift, d.positions[e.dst] + shift
            ns, nt = d.nodes[e.src], d.nodes[e.dst]
            start = box_exit(s, t, d.positions[e.src], np.array([ns.width, ns.height]) / 2 + 0.03)
            end = box_exit(t, s, d.positions[e.dst], np.array([nt.width, nt.height]) / 2 + 0.03)
            out.append((e, start, end, float(np.sign(offset)) * (1.0 if e.src == a else -1.0), stroke))
    return out


def bond_width(total: int) -> float:
    """Line width in points: scalar bonds thin, vector bonds thicker, growing with the log of their size."""
    return 1.0 if total <= 1 else min(2.4 + 0.8 * math.log10(total), 5.0)


# ----------------------------------------------------------------------------------------------- layout
def _measure(d: Diagram) -> None:
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextPath

    prop = FontProperties(size=FONT_SIZE)
    line = FONT_SIZE * 1.25 / 72
    for node in d.nodes.values():
        lines = node.label.split("\n")
        widths = [TextPath((0, 0), _escape(s), prop=prop).get_extents().width / 72 for s in lines]
        node.width = max(widths) + 2 * PAD + 0.06
        node.height = line * len(lines) + 2 * PAD


def _separate(pos: dict[str, np.ndarray], nodes: dict[str, Node], gap: float) -> None:
    """Push overlapping boxes apart along the axis of least overlap until none overlap."""
    keys = sorted(pos)
    for _ in range(2000):
        moved = False
        for i, a in enumerate(keys):
            for b in keys[i + 1:]:
                delta = pos[a] - pos[b]
                ox = (nodes[a].width + nodes[b].width) / 2 + gap - abs(delta[0])
                oy = (nodes[a].height + nodes[b].height) / 2 + gap - abs(delta[1])
                if ox > 1e-9 and oy > 1e-9:
                    axis, amount = (0, ox) if ox < oy else (1, oy)
                    sign = 1.0 if delta[axis] > 0 or (delta[axis] == 0 and a < b) else -1.0
                    pos[a][axis] += sign * amount / 2 + sign * 1e-6
                    pos[b][axis] -= sign * amount / 2 + sign * 1e-6
                    moved = True
        if not moved:
            return


def layout(d: Diagram) -> Diagram:
    """Kamada-Kawai on the node graph (bonds weighted by the label sizes at their ends), scaled to inches,
    with box overlaps removed and every bond long enough to carry its arrow, stroke and size."""
    _measure(d)
    g = nx.Graph()
    g.add_nodes_from(sorted(d.nodes))
    mean_width = float(np.mean([n.width for n in d.nodes.values()]))
    for e in d.edges:
        g.add_edge(e.src, e.dst, length=1.0 + (d.nodes[e.src].width + d.nodes[e.dst].width) / (4 * mean_width))
    pos: dict[str, np.ndarray] = {}
    offset = 0.0
    for component in sorted(nx.connected_components(g), key=lambda c: (-len(c), min(c))):
        sub = g.subgraph(sorted(component))
        if len(component) == 1:
            local = {next(iter(component)): np.zeros(2)}
        else:
            local = nx.kamada_kawai_layout(sub, weight="length", pos=nx.circular_layout(sub))
        xy = np.array(list(local.values()))
        lengths = [float(np.hypot(*(local[a] - local[b]))) / sub.edges[a, b]["length"] for a, b in sub.edges]
        scale = (0.7 + 0.5 * mean_width) / max(float(np.median(lengths)) if lengths else 1.0, 1e-9)
        xy = (xy - xy.min(axis=0)) * scale
        for key, p in zip(local, xy):
            pos[key] = p + np.array([offset, 0.0])
        offset += float(xy[:, 0].max()) + 2 * mean_width + GAP
    d.positions = pos
    for _ in range(12):
        _separate(pos, d.nodes, GAP)
        short = min((float(np.hypot(*(b - a))) for _, a, b, _, _ in _segments(d)), default=MIN_BOND)
        if short >= MIN_BOND:
            break
        centre = np.mean(list(pos.values()), axis=0)
        for key in pos:
            pos[key] = centre + (pos[key] - centre) * 1.15
    low = np.min([pos[k] - [d.nodes[k].width / 2, d.nodes[k].height / 2] for k in pos], axis=0)
    for key in pos:
        pos[key] = pos[key] - low
    return d


# ----------------------------------------------------------------------------------------------- rendering
_escape = label  # every string drawn goes through the names layer

def _label_spot(start, end, note_w, note_h, taken, outer: float = 0.0):
    """A place for a bond's size label beside the bond that overlaps no box or label already placed."""
    u = unit(end - start)
    n = left_normal(u)
    length = float(np.hypot(*(end - start)))
    away = 0.5 * (abs(n[0]) * note_w + abs(n[1]) * note_h) + 0.06
    best, best_cost = None, math.inf
    for frac in (0.5, 0.38, 0.62, 0.28, 0.72):
        for side in ((outer,) if outer else (-1.0, 1.0)):  # the barb is on the left: prefer the right
            c = start + frac * length * u + side * away * n
            box = (c[0] - note_w / 2, c[1] - note_h / 2, c[0] + note_w / 2, c[1] + note_h / 2)
            cost = sum(_overlap(box, t) for t in taken)
            if cost < best_cost:
                best, best_cost = (c, box), cost
            if cost == 0:
                return best
    return best


def _overlap(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return w * h if w > 0 and h > 0 else 0.0


def _initial_mode(graph: BondGraph) -> BondGraph:
    """The graph whose causality the strokes show: a switched graph's initial mode (its off junctions as zero
    sources), otherwise the graph itself."""
    if not graph.switches:
        return graph
    from .passes.modes import _mode_graph

    return _mode_graph(graph, [s.junction for s in graph.switches.values() if not s.initially])


def render(d: Diagram):
    """Draw a laid-out diagram on a new matplotlib Figure (no pyplot: no global state, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.font_manager import FontProperties
    from matplotlib.patches import FancyBboxPatch
    from matplotlib.textpath import TextPath

    legend = ["half-arrow: the direction of positive power", "red stroke: the end that receives effort",
              "thick bond: a vector (size n, or n×lanes)"]
    if any(node.switched for node in d.nodes.values()):
        legend.append("yellow, dash-dot: a switched junction (strokes of the initial mode)")
    if d.causality_error:
        legend = textwrap.wrap("no causal strokes: " + one_line(d.causality_error), 110)
    key_prop = FontProperties(size=FONT_SIZE - 2)
    key_width = [TextPath((0, 0), _escape(s), prop=key_prop).get_extents().width / 72 for s in legend]
    margin, top = 0.3, 0.45
    extent = np.max([d.positions[k] + [n.width / 2, n.height / 2] for k, n in d.nodes.items()], axis=0)
    width = max(float(extent[0]) + 2 * margin, 4.0)
    if sum(key_width) + 0.4 * len(legend) + 0.2 < width:
        legend = ["    ".join(legend)]
    bottom = 0.25 + 0.15 * len(legend)
    height = float(extent[1]) + top + bottom
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)  # a canvas of its own, so text extents can be measured (tests check overlaps)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-margin, width - margin)
    ax.set_ylim(-bottom, height - bottom)
    ax.set_axis_off()

    taken = []
    for key, node in d.nodes.items():
        x, y = d.positions[key]
        taken.append((x - node.width / 2, y - node.height / 2, x + node.width / 2, y + node.height / 2))
        ax.add_patch(FancyBboxPatch((x - node.width / 2 + PAD, y - node.height / 2 + PAD),
                                    node.width - 2 * PAD, node.height - 2 * PAD,
                                    boxstyle=f"round,pad={PAD}",
                                    facecolor=FILL["switched" if node.switched else node.kind] if (
                                        node.switched or node.kind in FILL) else "white",
                                    edgecolor="#555555", linewidth=1.4 if node.kind == "array" or node.switched
                                    else 0.7, linestyle="--" if node.kind == "array" else "-." if node.switched
                                    else "-", zorder=3))
        ax.text(x, y, _escape(node.label), ha="center", va="center", fontsize=FONT_SIZE, zorder=4,
                multialignment="center", gid=f"node:{one_line(key)}")
    prop = FontProperties(size=FONT_SIZE - 1)
    for e, start, end, outer, stroke in _segments(d):
        lw = bond_width(e.total)
        ax.plot(*np.transpose([start, end]), color="black", lw=lw, solid_capstyle="butt", zorder=2,
                gid=f"bond:{one_line(e.bond)}")
        barb, tip = half_arrow(start, end, ARROW + 0.01 * lw)
        ax.plot(*np.transpose([barb, tip]), color="black", lw=max(lw * 0.7, 1.0), zorder=2,
                solid_capstyle="round", gid=f"arrow:{one_line(e.bond)}")
        if e.stroke_at is not None:
            p, q = causal_stroke(start, end, e.stroke_at == e.dst, stroke + 0.01 * lw)
            ax.plot(*np.transpose([p, q]), color="#b00000", lw=max(lw * 0.7, 1.3), zorder=2,
                    solid_capstyle="butt", gid=f"stroke:{one_line(e.bond)}")
        if e.note:
            ext = TextPath((0, 0), e.note, prop=prop).get_extents()
            spot, box = _label_spot(start, end, ext.width / 72 + 0.04, (FONT_SIZE - 1) * 1.2 / 72, taken,
                                    outer)
            taken.append(box)
            ax.text(*spot, e.note, ha="center", va="center", fontsize=FONT_SIZE - 1, color="#1f3f99",
                    zorder=4, gid=f"size:{one_line(e.bond)}")
    title = f"bond graph '{one_line(d.name)}'"
    ax.text(-margin + 0.1, height - bottom - 0.12, _escape(title), ha="left", va="top", fontsize=FONT_SIZE + 2,
            fontweight="bold")
    ax.text(-margin + 0.1, -bottom + 0.1, _escape("\n".join(legend)), ha="left", va="bottom",
            fontsize=FONT_SIZE - 2, color="#444444", linespacing=1.3)
    return fig


def figure_bytes(fig, fmt: str) -> bytes:
    """The figure as file bytes, reproducible (no date, fixed SVG ids)."""
    import matplotlib

    buffer = io.BytesIO()
    metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None, "ModDate": None}, "png": {}}[fmt]
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "bondgraph"}):
        fig.savefig(buffer, format=fmt, dpi=150, metadata=metadata)
    return buffer.getvalue()


def write_figure(fig, path: str | Path, fmt: str | None = None) -> None:
    """Write a figure to ``path`` (.svg, .png or .pdf, or as ``fmt`` says), atomically."""
    path = Path(path)
    fmt = fmt or FORMATS.get(path.suffix.lower())
    if fmt not in ("svg", "png", "pdf"):
        raise BondGraphError(f"cannot draw to '{path}': the suffix must be one of .svg, .png, .pdf")
    atomic_write(path, figure_bytes(fig, fmt))


# ----------------------------------------------------------------------------------------------- Graphviz
def _dot_attributes(**attributes) -> str:
    """``[key=value, ...]``; every value is a number or a string made safe by the names layer."""
    items = []
    for key, value in attributes.items():
        if value is None:
            continue
        text = f"{value:.4g}" if isinstance(value, float) else dot_string(value, line_breaks=True)
        items.append(f"{key}={text}")
    return f" [{', '.join(items)}]" if items else ""


def to_dot(d: Diagram) -> str:
    """The diagram as Graphviz DOT source, to edit and lay out with Graphviz: ``dot -Tsvg`` lays it out
    afresh; ``neato -n2 -Tsvg`` keeps this module's layout (each node's ``pos``, in points, when ``d`` was laid
    out). A bond is an edge in the direction of positive power with a half-arrow (``lvee``) at its head and a
    bar (``tee``) at the end that receives effort (the causal stroke); a vector bond is thicker and labelled
    with its size. Every name is quoted and escaped (:func:`bondgraph.language.names.dot_string`), so no name
    can break the syntax. Deterministic: the same diagram gives the same text."""
    lines = ["// A bond graph drawn by bondgraph (Graphviz source; edit the layout freely).",
             "// dot -Tsvg FILE -o FILE.svg lays it out afresh; neato -n2 -Tsvg FILE keeps bondgraph's positions.",
             "// Half-arrow: the direction of positive power. Bar: the end that receives effort (causal stroke).",
             "// Thick bond: a vector (size n, or n x lanes). A node labelled xN stands for N scalar ports."]
    legend = "bond graph '" + one_line(d.name) + "'"
    if d.causality_error:
        legend += "\n(no causal strokes: " + one_line(d.causality_error) + ")"
    lines.append(f"digraph {dot_string(d.name)} {{")
    lines.append(f"  graph{_dot_attributes(label=legend, labelloc='t', fontname='Helvetica', fontsize=11.0)};")
    lines.append(f"  node{_dot_attributes(shape='box', style='rounded,filled', fontname='Helvetica', fontsize=9.0)};")
    lines.append(f"  edge{_dot_attributes(dir='both', arrowhead='lvee', arrowtail='none', fontname='Helvetica', fontsize=8.0, fontcolor='#1f3f99')};")
    for key, node in d.nodes.items():
        where = d.positions.get(key)
        pos = None if where is None else f"{72 * float(where[0]):.1f},{72 * float(where[1]):.1f}"
        lines.append(f"  {dot_string(key)}" + _dot_attributes(
            label=node.label, fillcolor=FILL["switched"] if node.switched else FILL.get(node.kind, "white"),
            style="rounded,filled,dashed" if node.kind == "array" else "rounded,filled,bold" if node.switched
            else None, pos=pos,
            width=float(node.width) if node.width else None, height=float(node.height) if node.height else None)
            + ";")
    for e in d.edges:
        head = "teelvee" if e.stroke_at == e.dst else None
        tail = "tee" if e.stroke_at == e.src and e.stroke_at != e.dst else None
        lw = bond_width(e.total)
        lines.append(f"  {dot_string(e.src)} -> {dot_string(e.dst)}" + _dot_attributes(
            id="bond:" + one_line(e.bond), label=e.note or None, arrowhead=head, arrowtail=tail,
            penwidth=float(lw) if lw != 1.0 else None) + ";")
    lines.append("}")
    return "\n".join(lines) + "\n"


def draw(graph: BondGraph, path: str | Path, *, collapse: bool = True, fmt: str | None = None) -> Diagram:
    """Render ``graph`` to ``path`` (.svg, .png, .pdf, or Graphviz source for .dot/.gv; ``fmt`` overrides the
    suffix), written atomically; return the laid-out diagram."""
    fmt = fmt or FORMATS.get(Path(path).suffix.lower())
    if fmt not in FORMAT_NAMES:
        raise BondGraphError(f"cannot draw to '{path}': the suffix must be one of {', '.join(FORMATS)}")
    d = layout(diagram(graph, collapse=collapse))
    if fmt == "dot":
        atomic_write(Path(path), to_dot(d).encode())
    else:
        write_figure(render(d), path, fmt)
    return d
