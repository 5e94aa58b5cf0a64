"""A Functional Mock-up Unit (FMI 2.0, Model Exchange or Co-Simulation) of a model: the C kernel
(codegen/ckernel.py), its data, the fixed FMI glue and embedded integrator, compiled by the system's C
compiler into binaries/<platform>/, beside modelDescription.xml and the sources. It runs without Python.
"""

from __future__ import annotations

import hashlib
import json
import platform
import re
import sys
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bondgraph.language.errors import ModelError
from bondgraph.language.files import atomic_write, zip_members
from bondgraph.language.names import c_comment, c_number, one_line, xml_attribute, xml_number
from bondgraph.language.scene import scene_settings
from bondgraph.language.version import VERSION
from bondgraph.passes import EquationSystem

from .cbuild import shared_library
from .csources import DATA, KERNEL, KernelSources
from .generator import source_hash

FMI_TYPES = ("model-exchange", "co-simulation")
_FIXED_SOURCES = ("fmi2_types.h", "fmi2_glue.c", "bg_rk45.c", "bg_rkc.c")
#: the scene's methods whose Co-Simulation integrator is RKC in C (AutoRKC's RosenbrockW has no C code: its
#: RKC, at its tolerances and step bound); every other method's is RK45 in C
_CS_RKC = ("RKC", "AutoRKC")
_CONFIG = "fmi2_config.h"
MANIFEST = "bondgraph-sources.json"  # --sources DIR: the digests of the files written there
SIGNATURE = "resources/bondgraph.json"  # the digest of every other member: proves the file is this exporter's


def model_identifier(name: str) -> str:
    """The FMU's modelIdentifier (its binary's and the C symbols' stem): ``name`` with every character that is
    not an ASCII letter, digit or underscore replaced by ``_``."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name) or "model"
    return ident if not ident[0].isdigit() else "m_" + ident


def platform_folder() -> str:
    """binaries/<this folder>/ for the platform the FMU is built on (FMI 2.0's names)."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = platform.system()
    return {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(system, system.lower()) + bits


@dataclass
class Variable:
    """One ScalarVariable of modelDescription.xml."""

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None = None
    derivative: int | None = None  # 1-based index of the state this is the derivative of
    description: str = ""
    unit: tuple[str, str, float] | None = None  # (SI unit, unit to show it in, factor from SI to it)


class FMUSources:
    """The FMU's C sources and modelDescription.xml for one model."""

    def __init__(self, system: EquationSystem, *, source_name: str, source_bytes: bytes = b"",
                 overrides: dict[str, Any] | None = None, scene: dict[str, Any] | None = None,
                 fmi_type: str = "model-exchange",
                 unit_of: Callable[[str], tuple[str, str, float] | None] | None = None):
        """``unit_of``: a variable's (SI unit, shown unit, factor) or None (the applications' unit table)."""
        if fmi_type not in FMI_TYPES:
            raise ModelError(f"--fmi-type must be one of {', '.join(FMI_TYPES)}, not '{fmi_type}'")
        if system.n_states == 0:
            raise ModelError(f"bond graph '{system.name}' has no states: an FMU needs at least one")
        self.s = system
        self.fmi_type = fmi_type
        self.scene = scene_settings(scene, c_kernel=True)  # the FMU computes with the C kernel
        self.identifier = model_identifier(system.name)
        self.source_hash = source_hash(source_bytes, overrides or {})
        self.source_name = source_name
        sources = KernelSources(system, source_name=source_name, source_hash=self.source_hash)
        self.kernel = sources.kernel
        self.output_names = sources.output_names
        self.files = dict(sources.files)
        for name in _FIXED_SOURCES:
            self.files[name] = resources.files("codegen").joinpath("templates", name).read_bytes()
        self.guid = "{" + _uuid_text(hashlib.sha256(b"".join(self.files[k] for k in sorted(self.files))).digest()) + "}"
        self.files[_CONFIG] = self._config().encode()
        self.variables = self._variables()
        if unit_of is not None:
            for v in self.variables:
                plain = v.name[4:-1] if v.name.startswith("der(") else v.name
                unit = unit_of(plain)
                if unit is not None and unit[0]:
                    v.unit = unit if not v.name.startswith("der(") else (f"({unit[0]})/s", "", 1.0)

    def _config(self) -> str:
        rtol, atol, max_step = self.cs_defaults()
        return "\n".join([
            f"/* the FMU of bond graph '{c_comment(self.s.name)}': its GUID and the embedded integrator's defaults */",
            f'#define BG_GUID "{self.guid}"', f"#define BG_CS_RTOL {c_number(rtol)}",
            f"#define BG_CS_ATOL {c_number(atol)}", f"#define BG_CS_MAX_STEP {c_number(max_step)}",
            f"#define BG_CS_SCALE_ATOL {int(self.scaled_atol())}", f"#define BG_CS_RKC {int(self.cs_rkc())}",
            f"#define BG_FMI_TYPE {'fmi2CoSimulation' if self.fmi_type == 'co-simulation' else 'fmi2ModelExchange'}"
        ]) + "\n"

    def cs_defaults(self) -> tuple[float, float, float]:
        """The embedded integrator's rtol, atol and max_step: the SCENE's where it has them, else simulate()'s
        (1e-6, 1e-9, no limit)."""
        scene = self.scene
        atol = scene.get("atol", 1e-9)
        if isinstance(atol, dict):
            if self.fmi_type == "co-simulation":
                raise ModelError("SCENE['atol'] is given per element; the Co-Simulation FMU's solver.atol is one "
                                 "number (times each state's scale): give SCENE a number")
            atol = atol.get("*", 1e-9)
        try:
            values = float(scene.get("rtol", 1e-6)), float(atol), float(scene.get("max_step", float("inf")))
        except (TypeError, ValueError):
            raise ModelError("SCENE's rtol, atol and max_step must be numbers for an FMU") from None
        if not all(v > 0 for v in values):
            raise ModelError("SCENE's rtol, atol and max_step must be positive for an FMU")
        return values

    def cs_rkc(self) -> bool:
        """Whether the Co-Simulation integrator is RKC (the scene's C-kernel method is RKC or AutoRKC), else
        RK45."""
        return self.scene.get("method") in _CS_RKC

    def cs_method(self) -> str:
        """The Co-Simulation integrator, as modelDescription.xml names it."""
        return ("RKC (Runge-Kutta-Chebyshev, Sommeijer, Shampine and Verwer)" if self.cs_rkc()
                else "scipy's RK45, Dormand-Prince 5(4)")

    def scaled_atol(self) -> bool:
        """Whether solver.atol is multiplied by each state's scale (SCENE["scale_atol"], as simulate())."""
        return bool(self.scene.get("scale_atol", True))

    # ---------------------------------------------------------------- modelDescription.xml
    def _variables(self) -> list[Variable]:
        n = self.s.n_states
        names = [name for block in self.s.states for name in block.names()]
        x0 = np.concatenate([b.initial for b in self.s.states])
        me = self.fmi_type == "model-exchange"
        out = [Variable(name, k, "local", "continuous", "exact", float(x0[k]), description="state")
               for k, name in enumerate(names)]
        if me:
            out += [Variable(f"der({name})", n + k, "local", "continuous", "calculated", derivative=k + 1)
                    for k, name in enumerate(names)]
        base = 2 * n
        out += [Variable(p.name, base + k, "parameter", "tunable", "exact", float(p.value), description="parameter")
                for k, p in enumerate(self.kernel.scalar_params)]
        base += len(self.kernel.scalar_params)
        out += [Variable(name, base + k, "output", "continuous", None, description="output")
                for k, name in enumerate(self.output_names)]
        base += len(self.output_names)
        if not me:
            rtol, atol, max_step = self.cs_defaults()
            out += [Variable("solver.rtol", base, "parameter", "tunable", "exact", rtol,
                             description=f"relative tolerance of the embedded integrator ({self.cs_method()})"),
                    Variable("solver.atol", base + 1, "parameter", "tunable", "exact", atol,
                             description=("absolute tolerance, times each state's scale (a momentum's mass)"
                                          if self.scaled_atol() else "absolute tolerance of every state")),
                    Variable("solver.max_step", base + 2, "parameter", "tunable", "exact", max_step,
                             description="largest step of the embedded integrator, s")]
        seen: dict[str, str] = {}
        for v in out:  # unique as modelDescription.xml shows them (one line each)
            shown = one_line(v.name)
            if shown in seen:
                raise ModelError(f"FMU variable name '{shown}' is taken twice ({seen[shown]} and "
                                 f"{v.description or 'derivative'}): rename one")
            seen[shown] = v.description or "derivative"
        return out

    def model_description(self) -> str:
        rtol, _, _ = self.cs_defaults()
        t_end = float(self.scene.get("t_end", 1.0))
        kind = ("ModelExchange" if self.fmi_type == "model-exchange" else "CoSimulation")
        extra = (' canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false"'
                 if kind == "CoSimulation" else ' completedIntegratorStepNotNeeded="true"')
        sources = "".join(f'      <File name="{name}"/>\n' for name in ("fmi2_glue.c",))
        lines = ['<?xml version="1.0" encoding="UTF-8"?>',
                 f'<fmiModelDescription fmiVersion="2.0" modelName="{xml_attribute(self.s.name)}" '
                 f'guid="{self.guid}" generationTool="bondgraph {VERSION}" '
                 f'description="{xml_attribute("bond graph " + self.s.name + " from " + self.source_name)}" '
                 'variableNamingConvention="flat" numberOfEventIndicators="0">',
                 f'  <{kind} modelIdentifier="{self.identifier}" canNotUseMemoryManagementFunctions="false" '
                 f'canGetAndSetFMUstate="false" canSerializeFMUstate="false" '
                 f'providesDirectionalDerivative="false"{extra}>',
                 "    <SourceFiles>", sources.rstrip("\n"), "    </SourceFiles>",
                 f"  </{kind}>",
                 *self._unit_definitions(),
                 "  <LogCategories>", '    <Category name="logStatusError"/>', "  </LogCategories>",
                 f'  <DefaultExperiment startTime="0.0" stopTime="{xml_number(t_end)}" tolerance="{xml_number(rtol)}"/>',
                 "  <ModelVariables>"]
        for v in self.variables:
            attrs = (f'name="{xml_attribute(v.name)}" valueReference="{v.vr}" causality="{v.causality}" '
                     f'variability="{v.variability}"')
            if v.initial:
                attrs += f' initial="{v.initial}"'
            if v.description:
                attrs += f' description="{xml_attribute(v.description)}"'
            real = []
            if v.start is not None:
                real.append(f'start="{xml_number(v.start)}"')
            if v.derivative is not None:
                real.append(f'derivative="{v.derivative}"')
            if v.unit is not None:
                real.append(f'unit="{xml_attribute(v.unit[0])}"')
                if v.unit[1] and v.unit[1] != v.unit[0]:
                    real.append(f'displayUnit="{xml_attribute(v.unit[1])}"')
            lines.append(f"    <ScalarVariable {attrs}><Real {' '.join(real)}/></ScalarVariable>"
                         .replace("<Real />", "<Real/>"))
        lines.append("  </ModelVariables>")
        index = {v.vr: k + 1 for k, v in enumerate(self.variables)}
        outputs = [index[v.vr] for v in self.variables if v.causality == "output"]
        derivatives = [index[v.vr] for v in self.variables if v.derivative is not None]
        lines.append("  <ModelStructure>")
        if outputs:
            lines += ["    <Outputs>"] + [f'      <Unknown index="{i}"/>' for i in outputs] + ["    </Outputs>"]
        if derivatives:
            lines += ["    <Derivatives>"] + [f'      <Unknown index="{i}"/>' for i in derivatives] + ["    </Derivatives>"]
        initial = sorted(outputs + derivatives)
        if initial:
            lines += (["    <InitialUnknowns>"] + [f'      <Unknown index="{i}"/>' for i in initial]
                      + ["    </InitialUnknowns>"])
        lines += ["  </ModelStructure>", "</fmiModelDescription>"]
        return "\n".join(lines) + "\n"

    def _unit_definitions(self) -> list[str]:
        units: dict[str, dict[str, float]] = {}
        for v in self.variables:
            if v.unit is not None:
                shown = units.setdefault(v.unit[0], {})
                if v.unit[1] and v.unit[1] != v.unit[0]:
                    shown[v.unit[1]] = v.unit[2]
        if not units:
            return []
        lines = ["  <UnitDefinitions>"]
        for si in sorted(units):
            if units[si]:
                lines.append(f'    <Unit name="{xml_attribute(si)}">')
                lines += [f'      <DisplayUnit name="{xml_attribute(d)}" factor="{xml_number(f)}"/>'
                          for d, f in sorted(units[si].items())]
                lines.append("    </Unit>")
            else:
                lines.append(f'    <Unit name="{xml_attribute(si)}"/>')
        return lines + ["  </UnitDefinitions>"]

    def source_members(self) -> dict[str, bytes]:
        """What ``--sources DIR`` writes: the C sources and modelDescription.xml."""
        return {**self.files, "modelDescription.xml": self.model_description().encode()}

    def write_sources(self, folder: Path) -> list[Path]:
        """Write :meth:`source_members` into ``folder`` atomically, each file, then the manifest that proves
        them this exporter's (:func:`source_files_problem`)."""
        members = self.source_members()
        written = []
        for name, data in sorted(members.items()):
            atomic_write(Path(folder, name), data)
            written.append(Path(folder, name))
        manifest = {name: hashlib.sha256(data).hexdigest() for name, data in members.items()}
        atomic_write(Path(folder, MANIFEST), json.dumps({"generator": f"bondgraph {VERSION}", "files": manifest},
                                                        sort_keys=True, indent=1).encode())
        return written + [Path(folder, MANIFEST)]

    # ---------------------------------------------------------------- build
    def build(self, compiler: str | None = None) -> bytes:
        """The .fmu (a zip archive): compiled here, with fixed timestamps, and signed (:func:`fmu_problem`)."""
        binary = self.compile(compiler)
        system = re.sub(r"\d+$", "", platform_folder())
        suffix = {"darwin": ".dylib", "win": ".dll"}.get(system, ".so")
        members = {"modelDescription.xml": self.model_description().encode(),
                   f"binaries/{platform_folder()}/{self.identifier}{suffix}": binary}
        members.update({f"sources/{name}": data for name, data in self.files.items()})
        members[SIGNATURE] = json.dumps({"generator": f"bondgraph {VERSION}", "digest": _digest(members)},
                                        sort_keys=True).encode()
        return zip_members(members)

    def compile(self, compiler: str | None = None) -> bytes:
        return shared_library(self.files, "fmi2_glue.c", compiler, "the FMU's sources")


def _digest(members: dict[str, bytes]) -> str:
    digest = hashlib.sha256()
    for name in sorted(members):
        if name != SIGNATURE:
            digest.update(name.encode() + b"\0" + hashlib.sha256(members[name]).digest())
    return digest.hexdigest()


def fmu_problem(path: Path) -> str | None:
    """None when ``path`` is an FMU this exporter wrote and nobody changed since (its signature member holds
    the digest of every other member); otherwise why not, as a phrase."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = {info.filename: archive.read(info) for info in archive.infolist()}
    except (OSError, zipfile.BadZipFile, RuntimeError, ValueError) as exc:
        return f"it is not an FMU this exporter wrote ({one_line(exc)})"
    try:
        signature = json.loads(members[SIGNATURE])
    except (KeyError, ValueError):
        return "it was not written by bondgraph"
    if not isinstance(signature, dict) or signature.get("digest") != _digest(members):
        return "it was changed since bondgraph wrote it"
    return None


def source_files_problem(folder: Path) -> str | None:
    """None when ``--sources`` may write into ``folder``: every file of the names it writes is absent, or is
    the one its manifest records (so this exporter wrote it and nobody changed it since)."""
    names = set(_FIXED_SOURCES) | {KERNEL, DATA, _CONFIG, "modelDescription.xml"}
    present = [name for name in sorted(names | {MANIFEST}) if Path(folder, name).exists()]
    if not present:
        return None
    try:
        recorded = json.loads(Path(folder, MANIFEST).read_bytes())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return f"it holds '{present[0]}', which this exporter did not write (no manifest {MANIFEST} proves it)"
    for name in present:
        if name == MANIFEST:
            continue
        try:
            digest = hashlib.sha256(Path(folder, name).read_bytes()).hexdigest()
        except OSError as exc:
            return f"'{name}' cannot be read ({exc.strerror or exc})"
        if not isinstance(recorded, dict) or recorded.get(name) != digest:
            return f"'{name}' was changed since this exporter wrote it"
    return None


def _uuid_text(digest: bytes) -> str:
    h = digest[:16].hex()
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}"
