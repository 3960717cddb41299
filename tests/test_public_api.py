"""The package's public names: each is the library's own object, imported on first use."""
import subprocess
import sys

import gearmodel


def test_public_names_are_the_modules_objects():
    from gearmodel import dynamics, fmu_build, geometry, mesh_table
    assert gearmodel.GearPair is geometry.GearPair
    assert gearmodel.mesh_stiffness_table is mesh_table.mesh_stiffness_table
    assert gearmodel.DynamicParameters is dynamics.DynamicParameters
    assert gearmodel.build_fmu is fmu_build.build_fmu
    assert set(gearmodel.__all__) >= {"GearPair", "MeshOptions", "mesh_stiffness_table", "load_table",
                                      "DynamicParameters", "simulate", "build_fmu", "__version__"}


def test_import_is_light_and_unknown_names_fail():
    code = ("import sys, gearmodel; assert 'numpy' not in sys.modules; "
            "import pytest\ntry:\n    gearmodel.no_such_name\nexcept AttributeError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "no_such_name" in out.stdout
