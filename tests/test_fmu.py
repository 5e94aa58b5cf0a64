"""FMU export (FMI 2.0): every FMU passes fmpy's validation, and fmpy's own simulation of it, of both kinds,
matches the generated Python module; the C kernel's rhs equals the module's to round-off; the export
refuses what it must before any work, and no name from a model becomes code in the C or the XML."""

from __future__ import annotations

import ctypes
import re
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bondgraph.cli import main
from codegen import compile_file

fmpy = pytest.importorskip("fmpy", reason="fmpy (a test dependency) validates and runs the FMUs")
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                                reason="no C compiler: an FMU is compiled at export")

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["mass_spring_damper", "dc_motor", "quarter_car"]
KINDS = ["model-exchange", "co-simulation"]


def _export(tmp_path: Path, name: str, kind: str, *extra: str) -> Path:
    target = tmp_path / f"{name}_{kind}.fmu"
    assert main(["export-fmu", str(ROOT / "models" / f"{name}.py"), "-o", str(target), "--fmi-type", kind,
                 *extra]) == 0
    return target


@pytest.fixture(scope="module")
def small_modules(tmp_path_factory):
    folder = tmp_path_factory.mktemp("modules")
    return {name: compile_file(ROOT / "models" / f"{name}.py", folder) for name in SMALL}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", SMALL)
def test_small_fmus_validate_and_match_the_python_module(tmp_path, small_modules, name, kind):
    fmu = _export(tmp_path, name, kind)
    assert validate_fmu(str(fmu)) == []
    model = small_modules[name].Model()
    t_end = float(small_modules[name].SCENE["t_end"])
    names = model.state_names
    options = (dict(relative_tolerance=1e-10) if kind == "model-exchange"
               else dict(start_values={"solver.rtol": 1e-10, "solver.atol": 1e-12}))
    got = fmpy.simulate_fmu(str(fmu), stop_time=t_end, output=names, output_interval=t_end / 200, **options)
    ref = model.simulate(t_end, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=got["time"])
    for k, state in enumerate(names):
        scale = np.abs(ref.y[k]).max()
        assert np.abs(got[state] - ref.y[k]).max() <= 1e-6 * scale, state


def test_parameters_are_tunable_and_checked(tmp_path, small_modules):
    fmu = _export(tmp_path, "mass_spring_damper", "co-simulation")
    got = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output=["spring.q"], output_interval=0.01,
                            start_values={"k": 400.0, "solver.rtol": 1e-10, "solver.atol": 1e-12})
    ref = small_modules["mass_spring_damper"].Model(k=400.0).simulate(2.0, method="DOP853", rtol=1e-12,
                                                                       atol=1e-14, t_eval=got["time"])
    assert np.abs(got["spring.q"] - ref.y[1]).max() <= 1e-6 * np.abs(ref.y[1]).max()
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(fmu), stop_time=0.1, start_values={"m": -1.0})


def _rkc_car(tmp_path: Path) -> Path:
    """quarter_car with SCENE["c_kernel"] taking RKC at 1e-8: its Co-Simulation FMU steps with RKC in C."""
    path = tmp_path / "car.py"
    path.write_text((ROOT / "models" / "quarter_car.py").read_text().replace(
        'SCENE = {"t_end": 3.0,', 'SCENE = {"c_kernel": {"method": "RKC", "rtol": 1e-8, "atol": 1e-10}, "t_end": 3.0,'))
    return path


@pytest.mark.parametrize("integrator", ["RK45", "RKC"])
def test_cosimulation_memory_comes_from_and_returns_to_the_environment(tmp_path, integrator):
    """Every block a Co-Simulation FMU takes, its integrator's included (RK45's or RKC's), is the environment's
    allocateMemory's and goes back through its freeMemory (FMI 2.0, 2.1.5), restarts and fmi2FreeInstance
    included."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    held, taken = set(), []

    def allocate(n, size):
        p = libc.calloc(n, size)
        held.add(p), taken.append(p)
        return p

    def release(p):
        if p:
            held.remove(p)  # a KeyError: a block the environment never gave
            libc.free(p)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda *args: None)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(allocate)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(release)
    if integrator == "RK45":
        fmu = _export(tmp_path, "mass_spring_damper", "co-simulation")
    else:
        fmu = tmp_path / "car.fmu"
        assert main(["export-fmu", str(_rkc_car(tmp_path)), "-o", str(fmu), "--fmi-type", "co-simulation"]) == 0
    description = read_model_description(str(fmu))
    instance = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp_path / "u")),
                         modelIdentifier=description.coSimulation.modelIdentifier, instanceName="memory")
    instance.instantiate(callbacks=callbacks)
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    before = len(taken)
    instance.doStep(0.0, 0.1)
    assert len(taken) > before  # the integrator's memory
    instance.doStep(0.2, 0.1)  # the master went elsewhere: a new integrator, the old one freed
    instance.terminate()
    instance.freeInstance()
    assert held == set()


def _kernel_instance(fmu: Path, tmp_path: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    description = read_model_description(str(fmu))
    unpacked = extract(str(fmu), unzipdir=str(tmp_path / "unpacked"))
    instance = FMU2Model(guid=description.guid, unzipDirectory=unpacked,
                         modelIdentifier=description.modelExchange.modelIdentifier, instanceName="kernel")
    instance.instantiate()
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    instance.enterContinuousTimeMode()
    return description, instance


def _derivatives(instance, t: float, x: np.ndarray) -> np.ndarray:
    n = len(x)
    instance.setTime(t)
    instance.setContinuousStates((ctypes.c_double * n)(*x), n)
    dx = (ctypes.c_double * n)()
    instance.getDerivatives(dx, n)
    return np.array(dx)


SPHERE_T = np.linspace(0.0, 0.1, 51)  # the fall and the first impact, every 2 ms


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    """sphere_drop once for the tests below: its module, both FMUs, and the module's default run to 0.1 s."""
    folder = tmp_path_factory.mktemp("sphere")
    module = compile_file(ROOT / "models" / "sphere_drop.py", folder)
    fmus = {kind: _export(folder, "sphere_drop", kind) for kind in KINDS}
    reference = module.Model().simulate(0.1, t_eval=SPHERE_T)
    return module, fmus, reference


def test_sphere_drop_kernel_equals_the_module_in_contact(tmp_path, sphere):
    """The C rhs of the 4153-state scene (sparse matrices, 180 contact lanes) at states along an impact."""
    module, fmus, run = sphere
    assert validate_fmu(str(fmus["model-exchange"])) == [] and validate_fmu(str(fmus["co-simulation"])) == []
    description, instance = _kernel_instance(fmus["model-exchange"], tmp_path)
    model = module.Model()
    gap = slice(*[(o, o + s) for e, letter, o, s in module.STATE_LAYOUT if e == "contact.gap"][0])
    assert (run.y[gap, -1] > 0).sum() >= 3  # in contact at the last sample
    for k in (0, 41, 44, 47, 50):
        t, x = run.t[k], run.y[:, k]
        ref = model.rhs(t, x)
        assert np.abs(_derivatives(instance, t, x) - ref).max() <= 1e-12 * np.abs(ref).max()
    outputs = {v.name: v.valueReference for v in description.modelVariables if v.causality == "output"}
    values = instance.getReal([outputs["cm[2]"], outputs["contact_count"]])
    expected = model.outputs(run.t[-1], run.y[:, -1])
    assert values[0] == pytest.approx(expected["cm"][2], rel=1e-14)
    assert values[1] == expected["contact_count"]
    instance.terminate()
    instance.freeInstance()


def test_sphere_drop_cosimulation_follows_the_module_to_a_hundredth_of_a_millimetre(sphere):
    """The FMU's own integrator with the scene's settings (RKC in C, as the scene's C-kernel method) against
    the module's default run, over the first 0.1 s (fall and impact)."""
    module, fmus, ref = sphere
    with zipfile.ZipFile(fmus["co-simulation"]) as archive:
        assert "#define BG_CS_RKC 1" in archive.read("sources/fmi2_config.h").decode()
        assert "embedded integrator (RKC" in archive.read("modelDescription.xml").decode()
    got = fmpy.simulate_fmu(str(fmus["co-simulation"]), stop_time=0.1, output=["cm[2]", "contact_count"],
                            output_interval=SPHERE_T[1])
    assert np.allclose(got["time"], SPHERE_T, rtol=0, atol=1e-12)
    assert got["contact_count"].max() >= 3
    assert np.abs(got["cm[2]"] - ref.outputs["cm"][2]).max() <= 1e-5  # 0.01 mm


def test_sphere_drop_model_exchange_under_scipy_follows_the_module(tmp_path, sphere):
    """The Model Exchange FMU of the scene integrated through fmpy's FMU2Model by scipy's RK45 (fmpy's own
    solvers are a dense CVODE, a 4153 x 4153 Jacobian per update, and forward Euler, unstable on the block's
    undamped modes): the CM height within 0.01 mm of the module's run with the same settings."""
    from scipy.integrate import solve_ivp

    module, fmus, ref = sphere
    description, instance = _kernel_instance(fmus["model-exchange"], tmp_path)
    model = module.Model()
    scene = module.SCENE
    atol = scene["atol"] * model.atol_scale
    got = solve_ivp(lambda t, x: _derivatives(instance, t, x), (0.0, 0.1), model.x0, method="RK45",
                    rtol=scene["rtol"], atol=atol, max_step=scene["max_step"], t_eval=SPHERE_T)
    z = [o for o, v in enumerate(model.state_names) if v == "ball.position.x[2]"][0]
    assert got.success and np.abs(got.y[z] - ref.outputs["cm"][2]).max() <= 1e-5
    instance.terminate()
    instance.freeInstance()


def test_model_description_names_units_and_structure(sphere):
    fmu = sphere[1]["model-exchange"]
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
        assert "binaries/" in " ".join(archive.namelist())
    variables = root.find("ModelVariables").findall("ScalarVariable")
    by_name = {v.get("name"): v for v in variables}
    assert by_name["cm[2]"].get("causality") == "output"
    assert by_name["cm[2]"].find("Real").get("unit") == "m"
    assert by_name["cm[2]"].find("Real").get("displayUnit") == "mm"
    assert by_name["E"].get("causality") == "parameter" and by_name["E"].find("Real").get("unit") == "Pa"
    assert by_name["max_deformation"].get("causality") == "output"  # a scalar made of a reduction over lanes
    assert "contact_forces[0]" not in by_name  # a field over the nodes is left out
    n = int(sum(1 for v in variables if v.find("Real").get("derivative")))
    assert n == 4153
    assert len(root.find("ModelStructure").find("Derivatives")) == n


def test_export_is_deterministic(tmp_path):
    a = _export(tmp_path / "a", "quarter_car", "co-simulation").read_bytes()
    b = _export(tmp_path / "b", "quarter_car", "co-simulation").read_bytes()
    assert a == b


def _cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr().err.strip().splitlines()


def test_export_refuses_before_any_work(tmp_path, capsys):
    model = str(ROOT / "models" / "mass_spring_damper.py")
    foreign = tmp_path / "mine.fmu"
    foreign.write_text("the user's own file")
    code, err = _cli(["export-fmu", model, "-o", str(foreign)], capsys)
    assert code == 2 and len(err) == 1 and err[0].startswith("error: -o") and "--force" in err[0]
    assert foreign.read_text() == "the user's own file"
    code, err = _cli(["export-fmu", model, "-o", str(tmp_path / "x.zip")], capsys)
    assert code == 2 and "must end in .fmu" in err[0]
    code, err = _cli(["export-fmu", model, "-o", str(tmp_path / "y.fmu"), "--cc", "no-such-compiler-here"],
                     capsys)
    assert code == 2 and err == ["error: --cc 'no-such-compiler-here': no such C compiler on PATH"]
    assert not (tmp_path / "y.fmu").exists()
    code, err = _cli(["export-fmu", model, "-o", str(tmp_path / "z.fmu"), "--set", "m=-1"], capsys)
    assert code == 2 and len(err) == 1 and "mass" in err[0]
    # its own FMU is replaced, and --force replaces the user's
    assert main(["export-fmu", model, "-o", str(foreign), "--force"]) == 0
    assert main(["export-fmu", model, "-o", str(foreign)]) == 0
    with zipfile.ZipFile(foreign, "a") as archive:
        archive.writestr("documentation/notes.txt", "added by the user")
    code, err = _cli(["export-fmu", model, "-o", str(foreign)], capsys)
    assert code == 2 and "changed since bondgraph wrote it" in err[0]


def test_sources_folder_is_written_and_owned(tmp_path, capsys):
    model = str(ROOT / "models" / "dc_motor.py")
    sources = tmp_path / "src"
    assert main(["export-fmu", model, "-o", str(tmp_path / "m.fmu"), "--sources", str(sources)]) == 0
    kernel = (sources / "bondgraph_model.c").read_text()
    assert "/* armature_L (I) */" in kernel and "bg_rhs" in kernel
    assert main(["export-fmu", model, "-o", str(tmp_path / "m.fmu"), "--sources", str(sources)]) == 0
    (sources / "fmi2_glue.c").write_text("/* edited */")
    code, err = _cli(["export-fmu", model, "-o", str(tmp_path / "m.fmu"), "--sources", str(sources)], capsys)
    assert code == 2 and "'fmi2_glue.c' was changed" in err[0]
    assert (sources / "fmi2_glue.c").read_text() == "/* edited */"


# the mass, springs and damper carry physical conditions: their names reach C strings (the messages) too
C_HOSTILE = ['x */ int pwned; /*', 'tri??/', 'q"); abort(); ("', 'end\\', 'nl\n#define rhs pwned', 'é*/ū']


def _strip_comments_and_strings(source: str) -> str:
    # one pass, as the C preprocessor reads: whichever of a comment or a string starts first wins
    return re.sub(r'/\*.*?\*/|"(?:\\.|[^"\\\n])*"', " ", source, flags=re.S)


def test_no_name_becomes_code_in_the_c_or_the_xml(tmp_path):
    from bondgraph.passes import derive
    from codegen.fmu import FMUSources
    from tests.test_names import _oscillator

    names = dict(zip(["src", "junction", "mass", "spring", "spring2", "damper"], C_HOSTILE))
    graph = _oscillator(names, graph_name='g */ evil("x"); /*')
    fmu = FMUSources(derive(graph), source_name='models/a"b*/.py', fmi_type="co-simulation")
    for name, text in fmu.files.items():
        if not name.startswith("bondgraph_") and name != "fmi2_config.h":
            continue  # the fixed files
        code = _strip_comments_and_strings(text.decode())
        for word in ("pwned", "abort", "evil"):  # as a token of its own: inside an identifier it is a name
            assert not re.search(rf"\b{word}\b", code), (name, word)
        assert "#define rhs" not in code, name
    assert 'q\\"); abort(); (\\"' in fmu.files["bondgraph_model.c"].decode()  # the mass's message, escaped
    data = fmu.build()
    path = tmp_path / "hostile.fmu"
    path.write_bytes(data)
    assert validate_fmu(str(path)) == []
    root = ET.fromstring(fmu.model_description())
    assert root.get("modelName").startswith("g */ evil")
    got = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=0.1)
    assert np.all(np.isfinite(got[got.dtype.names[1]]))



def test_an_fmu_refuses_the_other_kind_and_a_per_element_atol(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from bondgraph.language.errors import ModelError
    from bondgraph.language.loader import load_model
    from bondgraph.passes import derive
    from codegen.fmu import FMUSources

    fmu = _export(tmp_path, "mass_spring_damper", "model-exchange")
    description = read_model_description(str(fmu))
    slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp_path / "u")),
                      modelIdentifier=description.modelExchange.modelIdentifier, instanceName="wrong kind")
    with pytest.raises(Exception):
        slave.instantiate()  # fmi2Instantiate returns NULL for Co-Simulation
    loaded = load_model(ROOT / "models" / "mass_spring_damper.py")
    scene = {**loaded.scene, "atol": {"*": 1e-9, "mass": 1e-6}}
    with pytest.raises(ModelError, match="solver.atol is one number"):
        FMUSources(derive(loaded.graph), source_name="m.py", scene=scene, fmi_type="co-simulation")


def test_the_cosimulation_integrator_is_the_scenes_c_kernel_method(tmp_path):
    """A scene whose C-kernel settings take RKC (or AutoRKC, whose RosenbrockW has no C code) co-simulates
    with RKC in C at those settings, within its tolerance's reach of the module; any other method with RK45."""
    from bondgraph.language.loader import load_model
    from bondgraph.passes import derive
    from codegen.fmu import FMUSources

    loaded = load_model(ROOT / "models" / "quarter_car.py")
    system = derive(loaded.graph)
    for chosen, rkc in (("AutoRKC", True), ("RKC", True), ("DOP853", False)):
        scene = {**loaded.scene, "c_kernel": {"method": chosen, "rtol": 1e-3, "atol": 1e-6}}
        fmu = FMUSources(system, source_name="q.py", scene=scene, fmi_type="co-simulation")
        assert fmu.cs_rkc() is rkc and fmu.cs_defaults()[0] == 1e-3
    path = _rkc_car(tmp_path)
    target = tmp_path / "car.fmu"
    assert main(["export-fmu", str(path), "-o", str(target), "--fmi-type", "co-simulation"]) == 0
    module = compile_file(path, tmp_path / "module")
    got = fmpy.simulate_fmu(str(target), stop_time=3.0, output=module.Model().state_names, output_interval=0.05)
    ref = module.Model().simulate(3.0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=got["time"])
    for k, state in enumerate(ref.state_names):
        assert np.abs(got[state] - ref.y[k]).max() <= 1e-5 * np.abs(ref.y[k]).max(), state


def test_a_model_with_a_newton_loop_is_refused_in_one_line(tmp_path, capsys):
    code, err = _cli(["export-fmu", str(ROOT / "models" / "rr_loop_cubic.py"), "-o", str(tmp_path / "l.fmu")],
                     capsys)
    assert code == 2 and len(err) == 1 and "nonlinear algebraic loop through" in err[0]
    assert "has no Newton solve yet" in err[0] and not (tmp_path / "l.fmu").exists()
