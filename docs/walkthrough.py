# %% [markdown]
# # Walkthrough: a mass-spring-damper from bond graph to simulation
#
# The steps the `bondgraph` commands take, called from Python: build the graph, draw it, assign causality,
# derive the equations (and typeset them), compile a standalone simulator, run it and plot it.
#
# Run it from the repository root as a script, `python docs/walkthrough.py` (files go to
# `walkthrough-output/`, or to the folder named by `WALKTHROUGH_OUT`), or open `docs/walkthrough.ipynb`
# (the same cells) in Jupyter, where the graph and the equations display as LaTeX.

# %%
import os
import sys
from pathlib import Path

import numpy as np

# the repository: this file's parent folder's parent, or (in Jupyter, started in docs/) the working folder's
ROOT = Path(__file__).resolve().parents[1] if "__file__" in globals() else Path.cwd().resolve().parent
OUT = Path(os.environ.get("WALKTHROUGH_OUT", "walkthrough-output"))
OUT.mkdir(parents=True, exist_ok=True)
IN_NOTEBOOK = "ipykernel" in sys.modules


def show(obj) -> None:
    """In Jupyter, display rich (LaTeX, SVG); in a terminal, print the text."""
    if IN_NOTEBOOK:
        from IPython.display import display

        display(obj)
    else:
        print(obj._repr_latex_() if hasattr(obj, "_repr_latex_") else obj)


# %% [markdown]
# ## 1. The model
# A model file defines `build(**params) -> BondGraph`. Its keyword defaults are the parameters;
# `load_model` applies overrides as `--set` does (here a stiffer damper than the default 0.4 N s/m).

# %%
from bondgraph.language.loader import load_model

model = load_model(ROOT / "models" / "mass_spring_damper.py", {"c": "2.0"})
graph = model.graph
print(graph.summary())
show(graph)  # elements, sizes, bonds and parameters

# %% [markdown]
# ## 2. The diagram
# `bondgraph draw MODEL.py -o FILE.svg` does the same: labels type:name, half-arrows in the direction of
# positive power, causal strokes, vector bonds thicker with their size.

# %%
from bondgraph.draw import draw

for suffix in ("svg", "png"):
    draw(graph, OUT / f"mass_spring_damper.{suffix}")
if IN_NOTEBOOK:
    from IPython.display import SVG

    show(SVG(filename=str(OUT / "mass_spring_damper.svg")))
else:
    print(f"wrote {OUT / 'mass_spring_damper.svg'} and .png")

# %% [markdown]
# ## 3. Causality and equations
# Sources first, then storage in integral causality, then resistors; `derive` turns the causal assignments
# into first-order state equations. `bondgraph equations MODEL.py --format latex` writes the same document.

# %%
from bondgraph.passes.causality import assign_causality
from bondgraph.passes import derive
from bondgraph.report import to_latex

causality = assign_causality(graph)
print(causality.report(graph))
system = derive(graph, causality)
show(system)  # dp/dt and dq/dt in the states themselves
(OUT / "mass_spring_damper.tex").write_text(to_latex(system))
print(f"wrote {OUT / 'mass_spring_damper.tex'} (a standalone LaTeX document)")

# %% [markdown]
# ## 4. Compile and simulate
# The generated module imports numpy and scipy only; parameters stay run-time arguments of `Model(...)`.

# %%
from bondgraph.cli import import_generated
from codegen import compile_loaded

target = OUT / "mass_spring_damper.py"
compile_loaded(model).write(target)
simulator = import_generated(target).Model()
print("states:", simulator.state_names, "x0:", simulator.x0)
t = np.linspace(0.0, 10.0, 501)
result = simulator.simulate(10.0, method="RK45", rtol=1e-8, atol=1e-10, t_eval=t)
q = result.state("spring.q")

# The closed form of the step response, x(t) = F/k (1 - e^(-zeta w t) (cos wd t + zeta w / wd sin wd t))
m, k, c, F = 1.0, 100.0, 2.0, 1.0
w, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
wd = w * np.sqrt(1 - zeta ** 2)
exact = F / k * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t)))
error = float(np.max(np.abs(q - exact)) / (F / k))
print(f"largest deviation from the closed form: {error:.2e} of the static deflection F/k")
assert error < 1e-6

# %% [markdown]
# ## 5. Plot

# %%
import matplotlib

if not IN_NOTEBOOK:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
axes[0].plot(result.t, q * 1e3, label="simulated")
axes[0].plot(t, exact * 1e3, "--", label="closed form")
axes[0].set_ylabel("spring.q [mm]")
axes[0].legend()
axes[1].plot(result.t, result.state("mass.p"))
axes[1].set_ylabel("mass.p [N s]")
axes[1].set_xlabel("t [s]")
fig.tight_layout()
fig.savefig(OUT / "mass_spring_damper_response.png", dpi=110)
print(f"wrote {OUT / 'mass_spring_damper_response.png'}")
if not IN_NOTEBOOK:
    plt.close(fig)
