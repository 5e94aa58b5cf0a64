"""How well-posed Case 1's 3 s trajectory is: the sphere's symmetric rest is unstable to rolling sideways.

Why this is measured: the work-precision report judges Case 1 by its CM height over 3 s against a reference
that stays on the symmetric rest. If a perturbation far below any physical tolerance takes the sphere off
that rest, the 3 s error of a method measures whether it keeps the mirror symmetry to the last bit, not its
accuracy. Three measurements, all with the reference's own settings (DOP853 at rtol 1e-9):

* drops moved sideways by 1 nm and by 1 um: their CM against the reference's, over time;
* a sideways push on the sphere at rest (from the reference state at t = 1 s): its growth rate;
* the energy of that push's growth: the extra kinetic energy of the sphere against the extra work of gravity
  and the extra dissipation, so the roll is shown to be fed by the potential energy, not by the integrator.

Writes rest_stability.md and .json (``./run.sh bench rest_stability [--docs]``, about 10 CPU minutes).
"""

from __future__ import annotations

import json

import numpy as np

from .common import compile_model, out_dir, scratch_dir, shown, write_atomically

REFERENCE = {"method": "DOP853", "rtol": 1e-9, "atol": 1e-12, "max_step": 2e-4}  # the report's reference
OFFSETS = (1e-9, 1e-6)  # m, sideways, of the drop point
CHECKPOINTS = (0.5, 1.0, 1.5, 2.0, 3.0)  # s
TENTH_OF_BOUND = 0.01  # mm: a tenth of the 0.1 mm bound the defaults are chosen for


def push_growth(model, t: np.ndarray, ref: np.ndarray, at: float = 1.0, push: float = 1e-6,
                span: float = 0.5, samples: int = 501) -> dict:
    """Growth of a sideways push on Case 1's sphere at rest (from the reference state at ``at``): DOP853 at
    1e-8; the sphere's sideways momentum against time and its exponential rate fitted over the last half.
    With the energy budget of the pushed run against the unpushed one (see the module docstring)."""
    names = model.state_names
    p_y, y = names.index("ball.linear.p[1]"), names.index("ball.position.x[1]")
    k = int(np.searchsorted(t, at))
    times = np.linspace(0.0, span, samples)
    runs = {}
    for label, extra in (("pushed", push), ("unpushed", 0.0)):
        start = ref[:, k].copy()
        start[p_y] += extra
        runs[label] = model.simulate(span + 1e-12, method="DOP853", rtol=1e-8, atol=1e-11, max_step=2e-4,
                                     x0=start, t_eval=times, outputs=[])
    momentum = np.abs(runs["pushed"].y[p_y])
    late = slice(samples // 2, None)
    rate = float(np.polyfit(times[late], np.log(momentum[late]), 1)[0])
    budget = {label: _energy_budget(model, times, run.y) for label, run in runs.items()}
    extra = {key: budget["pushed"][key] - budget["unpushed"][key] for key in budget["pushed"]}
    return {"at": float(t[k]), "push": push, "span": span, "rate": rate, "growth": float(momentum[-1] / push),
            "sideways_mm": float(1e3 * abs(runs["pushed"].y[y][-1] - ref[y, k])),
            "energy": {"pushed": budget["pushed"], "extra": extra}}


def _energy_budget(model, t: np.ndarray, y: np.ndarray) -> dict:
    """Stored energy H, work of the sources (gravity and the block's loads) and dissipation over a run, and
    the sphere's kinetic energy at its end (J). balance = H(end) - H(start) - (work - dissipated)."""
    names = model.state_names
    p = y[[names.index(f"ball.linear.p[{i}]") for i in range(3)]]
    h = y[[names.index(f"ball.angular.p[{i}]") for i in range(3)]]
    mass, radius = model.parameters["mass"], model.parameters["radius"]
    inertia = 0.4 * mass * radius ** 2
    kinetic = 0.5 * np.sum(p[:, -1] ** 2) / mass + 0.5 * np.sum(h[:, -1] ** 2) / inertia
    power = [model.power(tk, y[:, i]) for i, tk in enumerate(t)]
    p_in, p_out = np.array([pw["in"] for pw in power]), np.array([pw["dissipated"] for pw in power])
    work, dissipated = _integral(p_in, t), _integral(p_out, t)
    stored = float(model.energy(y[:, -1]) - model.energy(y[:, 0]))
    return {"stored_change": stored, "work_in": work, "dissipated": dissipated,
            "least_dissipated_power": float(p_out.min()), "ball_kinetic_end": float(kinetic),
            "balance": stored - (work - dissipated)}


def _integral(values: np.ndarray, t: np.ndarray) -> float:
    """The trapezoidal rule (numpy's own is named differently before and after numpy 2)."""
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)))


def sensitivity(model, t: np.ndarray, ref: np.ndarray) -> list[dict]:
    """Drops moved sideways by each of OFFSETS: their CM height and sideways position against the
    reference's, up to each checkpoint, and the first time the height differs by a tenth of the bound."""
    names = model.state_names
    y, z = names.index("ball.position.x[1]"), names.index("ball.position.x[2]")
    rows = []
    for offset in OFFSETS:
        start = model.x0
        start[y] += offset
        run = model.simulate(t[-1], x0=start, t_eval=t, outputs=[], **REFERENCE)
        height = 1e3 * np.abs(run.y[z] - ref[z])
        sideways = 1e3 * np.abs(run.y[y] - ref[y])
        beyond = np.flatnonzero(height > TENTH_OF_BOUND)
        rows.append({"offset": offset,
                     "height_mm": {f"{c:g}": float(height[t <= c].max()) for c in CHECKPOINTS},
                     "sideways_mm": {f"{c:g}": float(sideways[t <= c].max()) for c in CHECKPOINTS},
                     "departs_at": float(t[beyond[0]]) if beyond.size else None})
    return rows


def measure(t_end: float = 3.0) -> dict:
    module, _ = compile_model("sphere_drop", scratch_dir())
    model = module.Model()
    t = np.linspace(0.0, t_end, int(round(1000 * t_end)) + 1)
    reference = model.simulate(t_end, t_eval=t, outputs=[], **REFERENCE)
    return {"t_end": t_end, "reference": REFERENCE, "offsets": sensitivity(model, t, reference.y),
            "push": push_growth(model, t, reference.y)}


def write(result: dict) -> None:
    push, energy = result["push"], result["push"]["energy"]
    ref = result["reference"]
    lines = ["# Case 1: how well-posed its 3 s trajectory is", "",
             "The sphere is as wide as the block and comes to rest on the block's middle line. That rest is "
             "unstable to rolling sideways, so the symmetric 3 s trajectory that the work-precision report "
             "measures Case 1 against is one that a perturbation far below any physical tolerance leaves. "
             f"All runs: {ref['method']} at rtol {ref['rtol']:g}, atol {ref['atol']:g}, max_step "
             f"{ref['max_step']:g} (the report's reference). "
             "Regenerate with `./run.sh bench rest_stability --docs`.", "",
             "## Drops moved sideways", "",
             "The largest difference from the reference up to each time (mm), and the first time the CM height "
             f"differs by a tenth of the 0.1 mm bound ({TENTH_OF_BOUND:g} mm).", "",
             "| drop moved by | quantity | " + " | ".join(f"to {c:g} s" for c in CHECKPOINTS) + " | departs at |",
             "|---|---|" + "---|" * len(CHECKPOINTS) + "---|"]
    for row in result["offsets"]:
        departs = "never" if row["departs_at"] is None else f"{row['departs_at']:.3f} s"
        for key, label in (("height_mm", "CM height"), ("sideways_mm", "CM sideways")):
            values = " | ".join(f"{row[key][f'{c:g}']:.3g}" for c in CHECKPOINTS)
            lines.append(f"| {row['offset'] * 1e9:g} nm | {label} | {values} | {departs if key == 'height_mm' else ''} |")
    lines += ["", "## A push on the sphere at rest", "",
              f"A sideways push of {push['push']:g} kg m/s on the reference state at t = {push['at']:g} s grows "
              f"{push['growth']:.3g}-fold in {push['span']:g} s (DOP853 at 1e-8): a rate of {push['rate']:.3g} "
              f"per s; the sphere moves {push['sideways_mm']:.2g} mm sideways.", "",
              "Energy over that span, the pushed run against the unpushed one (J):", "",
              "| quantity | pushed run | pushed minus unpushed |", "|---|---|---|"]
    for key, label in (("ball_kinetic_end", "sphere's kinetic energy at the end"),
                       ("work_in", "work of gravity and the block's loads"), ("dissipated", "dissipated"),
                       ("stored_change", "change of stored energy H"),
                       ("balance", "balance: change of H - (work - dissipated)")):
        lines.append(f"| {label} | {energy['pushed'][key]:.3g} | {energy['extra'][key]:.3g} |")
    extra = energy["extra"]
    paid = ("gravity pays for the roll as the sphere sinks towards the block's softer edge; nothing in the model "
            "injects energy" if extra["work_in"] > 0 and energy["pushed"]["least_dissipated_power"] >= 0 else
            "the roll's energy is not accounted for by the sources alone: look into this")
    lines += ["", f"The pushed sphere ends with {extra['ball_kinetic_end']:.3g} J more kinetic energy; the sources did "
                  f"{extra['work_in']:.3g} J more work, {extra['dissipated']:.3g} J more was dissipated, and the "
                  f"rest of the stored energy (block and contacts) changed by {extra['stored_change'] - extra['ball_kinetic_end']:.3g} J; the "
                  f"dissipated power is at least {energy['pushed']['least_dissipated_power']:.3g} W throughout, so "
                  f"{paid}. The balance column is the trapezoidal rule's error on {push['span']:g} s.", ""]
    write_atomically(out_dir() / "rest_stability.md", "\n".join(lines))
    write_atomically(out_dir() / "rest_stability.json", json.dumps(result, indent=1) + "\n")


def main(quick: bool = False) -> None:
    write(measure(t_end=1.2 if quick else 3.0))
    print(f"wrote {shown(out_dir() / 'rest_stability.md')}")
