"""Chain benchmark: compile time and generated rhs against a hand-written vectorized numpy rhs.

The hand-written rhs implements the same equations as models/chain.py (and chain_scalar.py): spring
stretch rates s = v - shift(v), forces F = k q + c s, momentum rates -F + shift(F) plus the load on the
last mass. Both are timed in the same process, interleaved; the ratio is generated / hand-written.
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

from .common import compile_model, interleaved, markdown_table, workdir, write_report

ARRAY_SIZES = (10, 100, 1000, 10000)
SCALAR_SIZES = (10, 100, 300, 1000)


def hand_written_rhs(N: int, m=1.0, k=100.0, c=0.4, F=1.0):
    def rhs(t, x):
        p = x[:N]
        q = x[N:]
        v = p / m
        s = v.copy()
        s[1:] -= v[:-1]
        force = k * q + c * s
        dp = -force
        dp[:-1] += force[1:]
        if t >= 0:
            dp[-1] += F
        out = np.empty(2 * N)
        out[:N] = dp
        out[N:] = s
        return out

    return rhs


def _permutation(N: int) -> np.ndarray:
    """chain_scalar interleaves (mass_i.p, spring_i.q); map to the blocked layout (all p, then all q)."""
    return np.array([2 * i for i in range(N)] + [2 * i + 1 for i in range(N)])


def run(quick: bool = False) -> str:
    rows = []
    arrays = ARRAY_SIZES[:3] if quick else ARRAY_SIZES
    scalars = SCALAR_SIZES[:2] if quick else SCALAR_SIZES
    with workdir() as tmp:
        for name, sizes in (("chain", arrays), ("chain_scalar", scalars)):
            for N in sizes:
                module, seconds = compile_model(name, Path(tmp), N=N)
                model = module.Model()
                hand = hand_written_rhs(N)
                rng = np.random.default_rng(0)
                x_block = rng.normal(size=2 * N)
                if name == "chain":
                    x = x_block
                else:
                    x = np.empty(2 * N)
                    x[_permutation(N)] = x_block
                generated = model.rhs(0.5, x)
                if name != "chain":
                    generated = generated[_permutation(N)]
                assert np.allclose(generated, hand(0.5, x_block)), f"{name} N={N}: rhs differs from hand-written"
                t_gen, t_hand = interleaved(lambda: model.rhs(0.5, x), lambda: hand(0.5, x_block))
                rows.append([name, str(N), f"{seconds:.2f}", f"{t_gen * 1e6:.1f}", f"{t_hand * 1e6:.1f}",
                             f"{t_gen / t_hand:.2f}"])
                print(f"  {name:13s} N={N:<6d} compile {seconds:6.2f} s   rhs {t_gen * 1e6:8.1f} us   "
                      f"hand {t_hand * 1e6:7.1f} us   ratio {t_gen / t_hand:5.2f}", flush=True)
    summary = _summary(rows)
    print("  " + summary.replace("\n", "\n  "))
    table = markdown_table(["model", "N", "compile [s]", "generated rhs [us]", "hand-written rhs [us]",
                            "ratio"], rows)
    text = (
        "# Chain benchmark\n\n"
        "Regenerate with `./run.sh docs` (or `./run.sh bench chain --docs`). Compile time is load + derive + "
        "generate + write, in process, with sympy's cache cleared. The rhs ratio is generated / hand-written "
        "vectorized numpy (`benchmarks/chain.py`), best of interleaved repeats in one process.\n\n"
        f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}.\n\n"
        + table + "\n" + summary + "\n"
    )
    return text


def _summary(rows: list[list[str]]) -> str:
    """The figures the targets are stated in."""
    chain = [(int(r[1]), float(r[2]), float(r[5])) for r in rows if r[0] == "chain"]
    scalar = [(int(r[1]), float(r[2])) for r in rows if r[0] == "chain_scalar"]
    lines = [f"- chain.py: slowest compile {max(c for _, c, _ in chain):.2f} s (target < 2 s for every N); "
             f"worst rhs ratio for N >= 100: {max((r for n, _, r in chain if n >= 100), default=float('nan')):.2f}"
             f" (target <= 1.5)"]
    big = [(n, c) for n, c in scalar if n >= 100]
    if len(big) >= 2:
        n_big, c_big = np.log([n for n, _ in big]), np.log([c for _, c in big])
        exponent = np.polyfit(n_big, c_big, 1)[0]
        lines.append(f"- chain_scalar.py: compile {big[-1][1]:.2f} s at N = {big[-1][0]} (target < 30 s); growth "
                     f"exponent fitted over N = {', '.join(str(n) for n, _ in big)}: {exponent:.2f} "
                     f"(target <= 1, linear)")
    return "\n".join(lines)


def main(quick: bool = False) -> None:
    write_report("chain", run(quick))
