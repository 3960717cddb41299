"""gearmodel: tooth-friction effects on the deformation, mesh stiffness and vibration of
helical gear pairs, and an FMI 2.0 co-simulation FMU of the pair.

Modules, one per physical concept:

* :mod:`gearmodel.geometry`      involute helical pair geometry
* :mod:`gearmodel.tooth_profile` transverse tooth profile (involute + trochoidal fillet)
* :mod:`gearmodel.compliance`    tooth compliance: beam energy, fillet foundation, Hertz
* :mod:`gearmodel.friction`      sliding, friction direction and coefficient models
* :mod:`gearmodel.load_sharing`  slicing and minimum-potential-energy load distribution
* :mod:`gearmodel.mesh_table`    friction-modulated mesh-stiffness table (build, file, lookup)
* :mod:`gearmodel.iso6336`       ISO 6336-1 method B stiffness (independent check)
* :mod:`gearmodel.dynamics`      6-DOF bending-torsion-axial dynamics with friction
* :mod:`gearmodel.fmu_contract`  the variables of every FMU the project builds

The names a user needs are available from the package itself (imported on first use, so
that ``import gearmodel`` stays light)::

    from gearmodel import GearPair, mesh_stiffness_table, DynamicParameters, simulate, build_fmu
"""
__version__ = "0.1.0"

#: Public name -> the module that defines it.
_PUBLIC = {
    "GearPair": "geometry",
    "MeshOptions": "load_sharing",
    "MeshTable": "mesh_table",
    "mesh_stiffness_table": "mesh_table",
    "save_table": "mesh_table",
    "load_table": "mesh_table",
    "DynamicParameters": "dynamics",
    "prepare": "dynamics",
    "advance": "dynamics",
    "static_equilibrium": "dynamics",
    "simulate": "simulation",
    "build_fmu": "fmu_build",
    "build_component_fmu": "fmu_native",
    "CONTRACTS": "fmu_contract",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'gearmodel' has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(f"gearmodel.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
