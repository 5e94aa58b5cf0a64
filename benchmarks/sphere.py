"""The sphere scene's generated rhs against the hand-written one (benchmarks/sphere_reference.py), in one
process, at states of Case 1: free fall, the first impact and rest. Writes sphere.md."""

from __future__ import annotations

import tempfile

import numpy as np

from bondgraph_runtime import RhsGuard

from .common import ROOT, interleaved, out_dir, shown, write_atomically
from .timing import interleaved_cpu
from .sphere_reference import HandWrittenScene


def main(quick: bool = False) -> None:
    from codegen import compile_file

    module = compile_file(ROOT / "models" / "sphere_drop.py", tempfile.mkdtemp())
    model = module.Model()
    reference = HandWrittenScene(module.STATE_LAYOUT)
    instants = (0.05, 0.09) if quick else (0.05, 0.09, 1.5)
    run = model.simulate(max(instants), rtol=1e-5, atol=1e-8, max_step=2e-4, t_eval=list(instants))
    gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
    lines = ["# Sphere scene: generated rhs against hand-written numpy", "",
             "Regenerate with `./run.sh bench sphere --docs`. Case 1 states from one simulation; the hand-written "
             "rhs is `benchmarks/sphere_reference.py` (same equations, derived on paper).", "",
             "| t (s) | nodes touching | generated (ms) | hand-written (ms) | ratio | max relative difference "
             "| guarded / plain rhs |", "|---|---|---|---|---|---|---|"]
    guard = RhsGuard(model)  # rhs as simulate() calls it: with its finiteness test
    guard(0.0, model.x0)  # the strict first call
    for k, when in enumerate(run.t):
        x = run.y[:, k]
        ours, theirs = model.rhs(0.0, x), reference.rhs(0.0, x)
        difference = np.abs(ours - theirs).max() / np.abs(theirs).max()
        t_ours, t_theirs = interleaved(lambda: model.rhs(0.0, x), lambda: reference.rhs(0.0, x))
        guarded = interleaved_cpu([lambda: model.rhs(0.0, x), lambda: guard(0.0, x)])[1]["ratio"]
        lines.append(f"| {when:g} | {int((x[gaps] > 0).sum())} | {t_ours * 1e3:.3f} | {t_theirs * 1e3:.3f} | "
                     f"{t_ours / t_theirs:.2f} | {difference:.1e} | {guarded:.3f} |")
        print(lines[-1], flush=True)
    path = out_dir() / "sphere.md"
    write_atomically(path, "\n".join(lines) + "\n")
    print(f"wrote {shown(path)}")
