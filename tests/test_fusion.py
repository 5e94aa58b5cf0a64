"""Fusing rhs's products with one matrix (codegen/fusion.py): which sums fuse, and that nothing else does."""

from __future__ import annotations

from collections import Counter

import sympy as sp

from bondgraph.language.symbols import MatVec
from codegen.fusion import fuse_products

K, M = sp.symbols("K M")
q, f, lane = sp.symbols("q f lane")  # vectors; `lane` stands for a lane-valued coefficient
E, b, a, g = sp.symbols("E b a g")
stiffness, damping, total = sp.symbols("stiffness damping total")


def _plan(assignments, extra_readers=()):
    readers = Counter()
    for _, e in assignments:
        readers.update(e.free_symbols)
    readers.update(extra_readers)
    return fuse_products(assignments, readers, lambda e: lane in e.free_symbols)


def test_stiffness_and_damping_share_one_product():
    plan = _plan([(stiffness, E * MatVec(K, q)),
                  (damping, b * MatVec(K, f) + a * MatVec(M, f)),
                  (total, -stiffness - damping + g)])
    assert plan.absorbed == {0: (2, ["K"]), 1: (2, ["K"])}
    fused = plan.replaced[2]
    assert fused.count(MatVec) == 2  # one product with K, the one with M kept
    assert sp.simplify(fused - (g - a * MatVec(M, f) + MatVec(K, -E * q - b * f))) == 0


def test_a_variable_read_elsewhere_is_not_absorbed():
    plan = _plan([(stiffness, E * MatVec(K, q)),
                  (damping, b * MatVec(K, f)),
                  (total, -stiffness - damping)], extra_readers=[stiffness])
    assert plan.absorbed == {} and plan.replaced == {}  # alone, damping shares no matrix


def test_different_matrices_and_lane_coefficients_do_not_fuse():
    plan = _plan([(stiffness, E * MatVec(K, q)), (damping, b * MatVec(M, f)), (total, stiffness + damping)])
    assert plan.absorbed == {} and plan.replaced == {}
    plan = _plan([(stiffness, lane * MatVec(K, q)), (damping, b * MatVec(K, f)), (total, stiffness + damping)])
    assert plan.absorbed == {} and plan.replaced == {}  # a lane-valued coefficient is not a scalar multiple


def test_what_no_state_derivative_reads_is_pruned_and_what_is_handed_out_stays():
    from codegen.fusion import Fusion, prune_dead

    used, unused, handed, temp, dead_temp = sp.symbols("used unused handed _w0 _w1")
    assignments = [(used, 2 * q), (unused, used + q), (handed, q * f), (total, used + temp)]
    temporaries = {1: [(dead_temp, q * q)], 3: [(temp, f + 1)]}
    plan = prune_dead(Fusion({}, {}), assignments, temporaries, roots={total}, handed_out={handed})
    assert plan.dead == {1} and plan.dead_temporaries == {dead_temp}
