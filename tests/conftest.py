"""Session-wide fixtures: FMUs are built (and C is compiled) once per test session."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    """The native (C) HelicalGearPair FMU of the paper case."""
    from gearmodel.fmu_native import build_gear_pair_fmu
    return build_gear_pair_fmu(None, tmp_path_factory.mktemp("native_fmu"))


@pytest.fixture(scope="session")
def native_components(tmp_path_factory):
    """The native drivetrain component FMUs: {model name: path}."""
    from gearmodel.fmu_native import build_component_fmu
    out = tmp_path_factory.mktemp("native_components")
    return {name: build_component_fmu(name, out) for name in ("InductionMotor", "TorsionalSpringDamper", "InertiaLoad")}
