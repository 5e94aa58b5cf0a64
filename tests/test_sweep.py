"""Parameter sweeps: a Dask sweep gives the numbers of the points run one by one; failures stay per point."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from bondgraph import sweep
from bondgraph.cli import main

from .conftest import GENERATED, MODELS, run_cli

distributed = pytest.importorskip("distributed")

#: A mass-spring-damper with a scalar and a vector output (the shipped small models have none).
OUTPUT_MODEL = """
from bondgraph import C, I, BondGraph, One, R, Se, step
from bondgraph.language.symbols import state

def build(m=1.0, k=100.0, c=0.4, F=1.0):
    g = BondGraph("msd_outputs")
    m, k, c, F = g.parameters_from(m=m, k=k, c=c, F=F)
    g.add(Se("force", effort=F * step(0)))
    g.add(One("velocity"))
    g.add(I("mass", mass=m))
    g.add(C("spring", stiffness=k))
    g.add(R("damper", r=c))
    g.connect("force", "velocity")
    for element in ("mass", "spring", "damper"):
        g.connect("velocity", element)
    g.output("stretch", state("spring"))
    g.output("both", [state("spring"), state("mass") / m])
    return g

SCENE = {"t_end": 2.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10}
"""


@pytest.fixture(scope="module")
def client():
    """One local cluster of two worker processes for the whole module."""
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    dask_client = distributed.Client(cluster)
    yield dask_client
    dask_client.close()
    cluster.close()


@pytest.fixture(scope="module")
def output_model(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "msd_outputs.py"
    path.write_text(OUTPUT_MODEL)
    return path


def _options(**kw):
    return lambda module: sweep.simulation_options(module, **kw)


def test_collect_spec_parser():
    assert sweep.parse_collect("x") == sweep.Collect("x")
    assert sweep.parse_collect("cm[2]:min") == sweep.Collect("cm", (2,), "min")
    assert sweep.parse_collect(" contact_forces[12,2]:max ") == sweep.Collect("contact_forces", (12, 2), "max")
    assert sweep.parse_collect("ball.position.x[2]:argmax") == sweep.Collect("ball.position.x", (2,), "argmax")
    spec = sweep.parse_collect("spring.q:at=0.5")
    assert (spec.reducer, spec.at, spec.column) == ("at", 0.5, "spring.q:at=0.5")
    assert sweep.parse_collect("cm[1]").column == "cm[1]:final"
    for bad, word in [("x:median", "median"), ("x[a]", "[a]"), ("x:at=soon", "at="), ("x:at=-1", "-1"),
                      (":max", "NAME")]:
        with pytest.raises(sweep.SweepError, match=word.replace("[", r"\[")):
            sweep.parse_collect(bad)


def test_grid_parser():
    grid = sweep.parse_grid(["k=50, 100", "c=0:1:3"])
    assert grid == {"k": ["50", "100"], "c": ["0.0", "0.5", "1.0"]}
    for bad in (["k"], ["k="], ["k=1,,2"], ["k=1", "k=2"], ["k=0:1:x"]):
        with pytest.raises(sweep.SweepError):
            sweep.parse_grid(bad)


def test_reducers():
    t = np.linspace(0.0, 2.0, 5)
    s = np.array([0.0, 3.0, 1.0, -2.0, 1.0])
    reduce = sweep.worker.reduce_series
    assert [reduce(t, s, r, None) for r in ("final", "initial", "max", "min", "argmax", "argmin")] == \
        [1.0, 0.0, 3.0, -2.0, 0.5, 1.5]
    assert reduce(t, s, "at", 0.75) == pytest.approx(2.0)
    assert reduce(t, s, "mean", None) == pytest.approx(0.625)  # trapezoids 3, 4, -1, -1 times 0.25, over 2 s


def test_sweep_on_two_workers_equals_points_run_one_by_one(client, output_model):
    """The same table from the Dask cluster as from calling the model point by point in this process."""
    plan = sweep.plan(output_model, sweep.parse_grid(["k=50,100,200", "c=0.2,0.8"]))
    specs = [sweep.parse_collect(s) for s in ("stretch:max", "both:final", "mass.p:at=1.25", "stretch:mean")]
    options = _options(t_end=2.0, samples=201, at_times=[1.25])
    result = sweep.run_sweep(plan, specs, options, client=client, progress=False)
    assert result.columns == ["k", "c", "stretch:max", "both[0]:final", "both[1]:final", "mass.p:at=1.25",
                              "stretch:mean", "status", "error", "wall_time", "nfev"]
    assert [(r["k"], r["c"]) for r in result.rows] == [(k, c) for k in (50.0, 100.0, 200.0) for c in (0.2, 0.8)]
    assert result.failed == 0 and result.workers == 2

    module = plan.modules[()].module
    t_eval = np.union1d(np.linspace(0.0, 2.0, 201), [1.25])
    for row in result.rows:
        run = module.Model(k=row["k"], c=row["c"]).simulate(2.0, method="RK45", rtol=1e-8, atol=1e-10,
                                                             t_eval=t_eval)
        q = run.outputs["stretch"]
        assert row["stretch:max"] == q.max()
        assert row["both[0]:final"] == run.outputs["both"][0, -1]
        assert row["both[1]:final"] == run.outputs["both"][1, -1]
        assert row["mass.p:at=1.25"] == run.y[0, np.searchsorted(run.t, 1.25)]
        assert row["stretch:mean"] == pytest.approx(np.sum((q[1:] + q[:-1]) / 2 * np.diff(run.t)) / 2.0, rel=1e-12)
        assert row["nfev"] == run.stats["nfev"]

    serial = sweep.run_sweep(plan, specs, options, workers=0, progress=False)
    for a, b in zip(result.rows, serial.rows):
        assert {k: v for k, v in a.items() if k != "wall_time"} == {k: v for k, v in b.items() if k != "wall_time"}


def test_structural_grid_compiles_once_per_value(client):
    """A build() argument of a model file (chain's N) is compiled per value; the states differ per N."""
    plan = sweep.plan(MODELS / "chain.py", sweep.parse_grid(["N=2,3", "k=100"]))
    assert list(plan.modules) == [(2,), (3,)] and plan.runtime == {"k": [100.0]}
    result = sweep.run_sweep(plan, [sweep.parse_collect("cell.spring.q[1]:max")],
                             _options(t_end=1.0, method="RK45", rtol=1e-8, atol=1e-10),
                             client=client, progress=False)
    assert result.failed == 0
    for row in result.rows:
        module = plan.modules[(row["N"],)].module
        run = module.Model(k=100.0).simulate(1.0, method="RK45", rtol=1e-8, atol=1e-10,
                                             t_eval=np.linspace(0.0, 1.0, 1001))
        assert row["cell.spring.q[1]:max"] == run.y[run.state_names.index("cell.spring.q[1]")].max()


def test_failed_points_are_reported_and_the_rest_complete(client, tmp_path, capsys):
    """A refused parameter (negative stiffness) and a blow-up (a spring so stiff that the step size collapses)
    fail their points only; exit status 1."""
    out = tmp_path / "table.csv"
    code = main(["sweep", str(GENERATED / "mass_spring_damper.py"), "--grid", "k=-1,1e300,50,100",
                 "--collect", "spring.q:max", "--t-end", "1", "--scheduler", client.scheduler.address,
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == sweep.EXIT_POINTS_FAILED
    rows = list(csv.DictReader(out.open()))
    assert [r["status"] for r in rows] == ["failed", "failed", "ok", "ok"]
    assert "ParameterError" in rows[0]["error"] and "stiffness must be > 0" in rows[0]["error"]
    assert rows[1]["error"].startswith("SimulationError") and rows[1]["spring.q:max"] == ""
    assert "point 1 (k=-1) failed: ParameterError" in err
    assert "point 2 (k=1e+300) failed: SimulationError" in err
    assert "4/4 points done, 2 failed" in err
    assert float(rows[2]["spring.q:max"]) > 0


def test_a_point_past_its_time_limit_fails_alone(tmp_path, capsys):
    """--time-limit bounds each point: one that would run for hours fails with the time it reached."""
    out = tmp_path / "table.csv"
    code = main(["sweep", str(GENERATED / "mass_spring_damper.py"), "--grid", "k=100", "--collect",
                 "spring.q:max", "--t-end", "1e6", "--time-limit", "0.3", "--workers", "0", "--out", str(out)])
    assert code == sweep.EXIT_POINTS_FAILED
    (row,) = list(csv.DictReader(out.open()))
    assert row["status"] == "failed" and row["spring.q:max"] == ""
    assert row["error"].startswith("SimulationError: time limit of 0.3 s reached at t = ") and "of 1e+06 s" in row["error"]
    assert "1/1 points done, 1 failed" in capsys.readouterr().err


def test_csv_loads_back_and_plot_is_written(client, output_model, tmp_path):
    out, png = tmp_path / "sub" / "table.csv", tmp_path / "table.png"
    code = main(["sweep", str(output_model), "--grid", "k=50,100", "--grid", "c=0.2,0.4", "--collect", "both:max",
                 "--scheduler", client.scheduler.address, "--out", str(out), "--plot", str(png)])
    assert code == 0
    plan = sweep.plan(output_model, sweep.parse_grid(["k=50,100", "c=0.2,0.4"]))
    expected = sweep.run_sweep(plan, [sweep.parse_collect("both:max")], _options(), workers=0, progress=False)
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == expected.columns
    for got, want in zip(rows, expected.rows):
        for column in ("k", "c", "both[0]:max", "both[1]:max", "nfev"):
            assert float(got[column]) == want[column]  # full precision: the numbers load back exactly
        assert got["status"] == "ok" and got["error"] == ""
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert not list(out.parent.glob(".*.tmp"))


def test_parquet_table(output_model, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    out = tmp_path / "table.parquet"
    assert main(["sweep", str(output_model), "--grid", "k=50,100", "--workers", "0", "--out", str(out)]) == 0
    table = pq.read_table(out).to_pydict()
    assert table["k"] == [50.0, 100.0] and table["status"] == ["ok", "ok"]
    assert all(math.isfinite(v) for v in table["stretch:final"])


@pytest.mark.parametrize("args, words", [
    (["--grid", "kk=1,2"], ["--grid kk", "not a run-time parameter", "known: m, k, c, F"]),
    (["--grid", "k=1,x"], ["--grid k", "'x' is not a number"]),
    (["--grid", "k=1", "--collect", "nothing:max"], ["nothing", "neither an output nor a state"]),
    (["--grid", "k=1", "--collect", "spring.q:median"], ["unknown reducer 'median'"]),
    (["--grid", "k=1", "--out", "table.xlsx"], ["table.xlsx", ".csv or .parquet"]),
    (["--grid", "k=1", "--collect", "spring.q:at=20", "--t-end", "1"], ["at=20", "after --t-end 1"]),
    ([], ["no --grid"]),
])
def test_bad_input_is_one_error_line_exit_2(args, words, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(GENERATED / "mass_spring_damper.py"), *args]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for word in words:
        assert word in lines[0]


def test_unknown_grid_name_of_a_model_file_and_structural_name_of_a_module(tmp_path):
    proc = run_cli("sweep", str(MODELS / "chain.py"), "--grid", "stiffness=1", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("error: --grid stiffness: not a parameter of 'chain.py'")
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = run_cli("sweep", str(GENERATED / "chain.py"), "--grid", "N=2,3", cwd=tmp_path)
    assert proc.returncode == 2 and "changes the graph" in proc.stderr and "model file" in proc.stderr


def test_worker_code_ships_by_value(tmp_path):
    """A remote worker needs no copy of this project: the point runner is pickled by value, the module is
    shipped with the runtime inlined, and both run where bondgraph, codegen and bondgraph_runtime cannot be
    imported."""
    import subprocess
    import sys

    import cloudpickle

    compiled = sweep.plan(GENERATED / "mass_spring_damper.py", {"k": ["50"]}).modules[()]
    specs = sweep.resolve([sweep.parse_collect("spring.q:max")], compiled.module, "msd")
    cloudpickle.register_pickle_by_value(sweep.worker)
    task = (sweep.worker.run_point, compiled.payload, {"k": 50.0}, {"t_end": 1.0}, specs)
    (tmp_path / "task.pkl").write_bytes(cloudpickle.dumps(task))
    script = ("import sys, pickle\n"
              "for name in ('bondgraph', 'codegen', 'bondgraph_runtime', 'sympy', 'networkx', 'jinja2'):\n"
              "    sys.modules[name] = None\n"
              "f, *args = pickle.load(open('task.pkl', 'rb'))\n"
              "row = f(*args); print(row['status'], row['spring.q:max'] > 0)\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["ok", "True"]


def test_sweep_result_as_a_dataframe(output_model):
    pd = pytest.importorskip("pandas", reason="SweepResult.to_dataframe needs pandas (the [dataframe] extra)")
    plan = sweep.plan(output_model, sweep.parse_grid(["k=50,100", "c=0.2,0.4"]))
    result = sweep.run_sweep(plan, [sweep.parse_collect("both:max"), sweep.parse_collect("stretch")], _options(),
                             workers=0, progress=False)
    frame = result.to_dataframe()
    assert list(frame.columns) == result.columns and len(frame) == 4
    for i, row in enumerate(result.rows):  # the numbers of the table, exactly
        for column in ("k", "c", "both[0]:max", "both[1]:max", "stretch:final", "wall_time", "nfev"):
            assert frame[column].iloc[i] == row[column], column
    assert frame["both[0]:max"].dtype == np.float64 and str(frame["nfev"].dtype) == "Int64"
    assert list(frame["status"]) == ["ok"] * 4
    assert frame.attrs == {"grid": ["k", "c"], "collected": result.collected, "complete": True}
    by_grid = result.to_dataframe(index=True)
    assert by_grid.index.names == ["k", "c"]
    assert by_grid.loc[(100.0, 0.4), "stretch:final"] == result.rows[3]["stretch:final"]
    # the CSV and the DataFrame agree (pandas reads the CSV the sweep writes)
    import io

    from_csv = pd.read_csv(io.StringIO(sweep.table_csv(result)))
    pd.testing.assert_frame_equal(from_csv[["k", "c", "both[0]:max", "stretch:final"]],
                                  frame[["k", "c", "both[0]:max", "stretch:final"]])


def test_a_failed_point_in_the_dataframe_is_nan():
    pytest.importorskip("pandas", reason="SweepResult.to_dataframe needs pandas (the [dataframe] extra)")
    rows = [{"k": 1.0, "x:max": 2.5, "status": "ok", "error": None, "wall_time": 0.1, "nfev": 30},
            {"k": 2.0, "x:max": None, "status": "failed", "error": "SimulationError: blew up", "wall_time": 0.2,
             "nfev": None},
            {"k": 3.0, "x:max": None, "status": sweep.NOT_RUN, "error": "interrupted", "wall_time": None,
             "nfev": None}]
    result = sweep.SweepResult(rows, ["k", "x:max", "status", "error", "wall_time", "nfev"], ["k"], ["x:max"],
                               1.0, 0, interrupted=True)
    frame = result.to_dataframe()
    assert frame["x:max"].iloc[0] == 2.5 and frame["x:max"].isna().tolist() == [False, True, True]
    assert frame["nfev"].isna().tolist() == [False, True, True] and frame["nfev"].iloc[0] == 30
    assert math.isnan(frame["wall_time"].iloc[2]) and frame.attrs["complete"] is False
    assert frame["error"].iloc[1] == "SimulationError: blew up"


def test_to_dataframe_without_pandas_is_one_clear_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    result = sweep.SweepResult([], ["k", "status", "error", "wall_time", "nfev"], ["k"], [], 0.0, 0)
    with pytest.raises(sweep.SweepError, match="needs pandas"):
        result.to_dataframe()
