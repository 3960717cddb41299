"""Drivetrain component FMUs: ``InductionMotor``, ``TorsionalSpringDamper``, ``InertiaLoad``.

The slaves live in ``fmu_src/components/``. :func:`build_component_fmus` builds the three
FMUs, either with pythonfmu (:func:`build_component_fmu`: each bundled as a package named
after the hash of its sources, like the gear FMU, :mod:`gearmodel.fmu_build`, whose
entry-module work-around for pythonfmu 0.7 is reused) or natively in C
(:mod:`gearmodel.fmu_native`); both have the variables of :mod:`gearmodel.fmu_contract`.
The assemblies that connect them are in :mod:`gearmodel.cosim`, the drivetrain built from
them in :mod:`gearmodel.drivetrain`.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import gearmodel
from gearmodel import fmu_build, fmu_contract

COMPONENT_DIR = next((p for p in (Path(gearmodel.__file__).resolve().parent / "fmu_src" / "components",
                                  fmu_build.REPO_ROOT / "fmu_src" / "components") if p.is_dir()),
                     fmu_build.REPO_ROOT / "fmu_src" / "components")
#: model name -> source file of the component slave (in fmu_src/components/).
COMPONENTS = {
    "InductionMotor": "induction_motor.py",
    "TorsionalSpringDamper": "torsional_spring_damper.py",
    "InertiaLoad": "inertia_load.py",
}
COMMON_SOURCE = "fmi_common.py"


# ============================================================================ component FMUs
def build_component_fmu(model: str, out_dir) -> Path:
    """Build ``<out_dir>/<model>.fmu`` for a model of :data:`COMPONENTS`; return its path.

    The slave, :mod:`fmi_common` and the shared ``fmu_src/fmi_robust.py`` are bundled as the
    package ``gmcomp_<tag>`` (tag: 12
    hex digits of the SHA-256 of the sources and the pythonfmu version), with
    ``gearmodel.fmu_build.ENTRY_MODULE`` as pythonfmu's entry module.
    """
    from pythonfmu import FmuBuilder
    from pythonfmu import __version__ as pythonfmu_version

    if model not in COMPONENTS:
        raise ValueError(f"model={model!r} is not a component; allowed: {', '.join(COMPONENTS)}")
    slave = (COMPONENT_DIR / COMPONENTS[model]).read_text(encoding="utf-8")
    common = (COMPONENT_DIR / COMMON_SOURCE).read_text(encoding="utf-8")
    robust = fmu_build.ROBUST_SOURCE.read_text(encoding="utf-8")
    contract = Path(fmu_contract.__file__).read_text(encoding="utf-8")
    tag = hashlib.sha256(json.dumps([model, slave, common, robust, contract, pythonfmu_version]).encode()
                         ).hexdigest()[:12]
    package, entry = f"gmcomp_{tag}", f"{model.lower()}_{tag}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gm_component_") as tmp:
        stage = Path(tmp)
        pkg = stage / package
        pkg.mkdir()
        (pkg / "__init__.py").write_text(f'"""gearmodel drivetrain component {model}, build {tag}."""\n')
        (pkg / "fmi_common.py").write_text(common, encoding="utf-8")
        (pkg / "fmi_robust.py").write_text(robust, encoding="utf-8")
        (pkg / "fmu_contract.py").write_text(contract, encoding="utf-8")
        (pkg / "slave.py").write_text(slave, encoding="utf-8")
        script = stage / f"{entry}.py"
        script.write_text(fmu_build.ENTRY_MODULE.format(model=model, tag=tag, package=package), encoding="utf-8")
        tmp_fmu = out_dir / f".{model}.{os.getpid()}.fmu"
        saved_path = list(sys.path)
        try:
            FmuBuilder.build_FMU(script, dest=tmp_fmu, project_files=[pkg],
                                 needsExecutionTool=True, canHandleVariableCommunicationStepSize=True,
                                 canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
                                 canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:
            sys.path[:] = saved_path
            for name in [n for n in sys.modules if n in (entry, package) or n.startswith(package + ".")]:
                del sys.modules[name]
        final = out_dir / f"{model}.fmu"
        os.replace(tmp_fmu, final)
    return final


def build_component_fmus(out_dir, backend: str = "auto") -> dict:
    """Build all component FMUs into ``out_dir``: ``{model: path}``.

    ``backend`` as for :func:`gearmodel.fmu_build.build_fmu`: ``native`` (C, from
    :mod:`gearmodel.fmu_native`), ``pythonfmu`` or ``auto`` (native where a C compiler is
    found). Both have the variables of :mod:`gearmodel.fmu_contract` and agree bit for bit.
    """
    if fmu_build.resolve_backend(backend) == "native":
        from gearmodel.fmu_native import build_component_fmu as build_native
        return {model: build_native(model, out_dir) for model in COMPONENTS}
    return {model: build_component_fmu(model, out_dir) for model in COMPONENTS}
