"""FEM benchmark: assembly, compile and rhs time of soft_block for three meshes, and the model's memory.

The hand-written baseline implements the same block equations with numpy/scipy directly (and the same
Kronecker-aware factorisation of the consistent mass): f = M^{-1} p / rho, e_K = E K q, e_R = alpha rho M f,
dp = rho g_load - e_K - e_R, dq = f. Both rhs are timed interleaved in one process.
"""

from __future__ import annotations

import importlib.util
import platform
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as sla
from sympy.core.cache import clear_cache

from .common import ROOT, interleaved, markdown_table, workdir, write_report

MESHES = ((35, 4, 3), (70, 8, 6), (140, 16, 12))


def hand_written_rhs(K1, M1, load_z, E, rho, alpha, g_acc):
    n = K1.shape[0]
    lu = sla.splu(M1[0::3][:, 0::3].tocsc(), permc_spec="MMD_AT_PLUS_A")
    K = (E * K1).tocsr()
    D = (alpha * rho * M1).tocsr()
    gravity = -rho * g_acc * load_z

    def rhs(t, x):
        p, q = x[:n], x[n:]
        f = lu.solve(p.reshape(-1, 3)).ravel() / rho
        out = np.empty(2 * n)
        out[:n] = gravity - K @ q - D @ f
        out[n:] = f
        return out

    return rhs


def model_bytes(model) -> int:
    """Bytes held by the generated model: matrices, per-instance arrays, factorisations."""
    total = 0
    for m in model._m:
        total += m.data.nbytes + m.indices.nbytes + m.indptr.nbytes
    for value in model._p + model._k:
        total += getattr(value, "nbytes", 8)
    for name in dir(model):
        if name.startswith("_factor_"):
            lu = getattr(model, name)
            total += (lu.L.nnz + lu.U.nnz) * 12
    return total


def run_one(divisions, tmp: Path) -> list[str]:
    from bondgraph.passes import derive
    from bondgraph.fem import box_mesh, mass, stiffness
    from bondgraph.language.loader import load_model
    from codegen import compile_loaded

    nx, ny, nz = divisions
    assembly = float("inf")
    for _ in range(2):  # best of two: the first run also pays for fresh memory pages
        start = time.perf_counter()
        mesh = box_mesh((0.2, 0.04, 0.03), divisions)
        stiffness(mesh, 1.75971e6, 0.45)
        mass(mesh, 1148.0)
        assembly = min(assembly, time.perf_counter() - start)

    clear_cache()
    start = time.perf_counter()
    loaded = load_model(ROOT / "models" / "soft_block.py", {"nx": str(nx), "ny": str(ny), "nz": str(nz)})
    build = time.perf_counter() - start
    start = time.perf_counter()
    system = derive(loaded.graph)
    generated = compile_loaded(loaded, system)
    compile_seconds = time.perf_counter() - start
    target = tmp / f"soft_block_{nx}x{ny}x{nz}.py"
    start = time.perf_counter()
    generated.write(target)
    write = time.perf_counter() - start

    spec = importlib.util.spec_from_file_location(target.stem, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    start = time.perf_counter()
    model = module.Model()
    setup = time.perf_counter() - start
    K1, M1 = model._m[0], model._m[1]
    par = model.parameters
    hand = hand_written_rhs(K1, M1, par["block_load_z"], par["E"], par["rho"], par["alpha"], par["g_acc"])
    x = np.random.default_rng(0).normal(size=len(model.x0)) * 1e-5
    assert np.allclose(model.rhs(0.0, x), hand(0.0, x), rtol=1e-10, atol=1e-12 * np.abs(hand(0.0, x)).max())
    t_gen, t_hand = interleaved(lambda: model.rhs(0.0, x), lambda: hand(0.0, x))
    mb = model_bytes(model) / 2 ** 20
    row = [f"{nx}x{ny}x{nz}", str(len(model.x0)), f"{assembly:.2f}", f"{build:.2f}", f"{compile_seconds:.3f}",
           f"{write:.2f}", f"{setup:.2f}", f"{t_gen * 1e3:.3f}", f"{t_hand * 1e3:.3f}", f"{t_gen / t_hand:.2f}",
           f"{mb:.1f}"]
    print("  " + "  ".join(row), flush=True)
    return row


def run(quick: bool = False) -> str:
    rows = []
    with workdir() as tmp:
        run_one((2, 2, 2), Path(tmp))  # warm-up: imports and sympy's first-call costs
        for divisions in MESHES[:2] if quick else MESHES:
            rows.append(run_one(divisions, Path(tmp)))
    header = ["mesh", "states", "assembly K+M [s]", "build() [s]", "compile [s]", "sidecar write [s]",
              "Model() [s]", "generated rhs [ms]", "hand-written rhs [ms]", "ratio", "model memory [MiB]"]
    compiles = [float(r[4]) for r in rows]
    ratios = [float(r[9]) for r in rows]
    summary = (f"- compile (derive + generate, excluding the FEM assembly inside build()): "
               f"{min(compiles):.3f} to {max(compiles):.3f} s, largest/smallest = {compiles[-1] / compiles[0]:.2f} "
               f"(target within 20 %)\n"
               f"- generated rhs / hand-written: worst {max(ratios):.2f} (target <= 1.2)\n"
               f"- assembly of the largest mesh: {rows[-1][2]} s (target < 5 s)")
    print("  " + summary.replace("\n", "\n  "))
    return ("# FEM benchmark (soft_block, consistent mass)\n\n"
            "Regenerate with `./run.sh bench fem --docs`. assembly = box mesh + stiffness + consistent mass; "
            "build() = the model file (assembly, constraints, graph); compile = derive + generate the module "
            "source; Model() = loading the sidecar and factorising the mass. The rhs ratio is generated / "
            "hand-written (`benchmarks/fem.py`), interleaved best-of in one process.\n\n"
            f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}.\n\n"
            + markdown_table(header, rows) + "\n" + summary + "\n")


def main(quick: bool = False) -> None:
    write_report("fem", run(quick))
