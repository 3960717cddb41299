"""The FMU contract of the 3-D helical gear pair (``HelicalGearPair3D``): its variables, once.

The FMU of :mod:`gearmodel.dynamics3d` (6 DOF per gear: x off the line of action, y along
it, z axial, the tilts psi_x, psi_y and the spin theta, on bearings with stiffness and
damping per direction and in tilting; the mesh force along the tooth normal at the load
centre of the contact lines, friction normal to the plane of action). Both backends read
this list (the pythonfmu slave ``fmu_src/helical_gear_pair_3d.py`` and the native unit
``fmu_src/native/helical_gear_pair_3d.c``), as for the 6-DOF pair
(:mod:`gearmodel.fmu_contract`, where it is registered in ``CONTRACTS``). The model is
a build-time choice (``build_fmu.py --model 3d``): the variable lists of the two FMUs
differ.

Inputs are T1 and T2, as in the 6-DOF FMU. Parameters are the fields of
:class:`gearmodel.dynamics3d.Parameters3D` an FMU user sets (the build resolves the
library's defaults: the bearing values per direction from k_bearing and c_bearing, the
tilting ones from two bearings at +-bearing_span/2, the inertias from the gear blanks);
the tooth error, the speed loop and the friction smoothing are not FMU parameters (no
speed-regulated load in an FMU; T2 is the load). Ranges are those of Parameters3D,
narrowed where the 6-DOF contract narrows the same quantity (and for the same reason).
Outputs: the 6-DOF FMU's continuous outputs under the same names, the off-line-of-action
displacements and velocities, the tilts, and per gear the bearing forces (x, y, z) and
tilting moments (about x and y, about the body centre), K_b q + C_b qdot
(:func:`gearmodel.dynamics3d.bearing_loads`). The gears' axial offsets from the mid-span of
their bearings (``bearing_offset1``, ``bearing_offset2``) come last in the list (added after
the outputs); k_tilt and c_tilt are the bearing pair's about its mid-span point.
This module imports only the standard library: it is bundled into the pythonfmu FMU.

References
----------
.. [1] Modelica Association, FMI 2.0.4 (2022): 2.2.7 (ScalarVariable), 2.2.8 (ModelStructure).
.. [2] A. Kahraman, "Dynamic analysis of a multi-mesh helical gear train", J. Mech. Des. 116
   (1994) 706-712: the transverse, axial, torsional and rocking DOF of each helical gear.
"""
from __future__ import annotations

from .fmu_contract import CONTRACTS, INF, INPUT, OUTPUT, PARAMETER, Contract, Variable


def _in(name, unit, desc, start=None, lo=-INF, hi=INF, **kw):
    return Variable(name, INPUT, unit, desc, start, lo, hi, **kw)


def _par(name, unit, desc, start=None, lo=-INF, hi=INF, **kw):
    return Variable(name, PARAMETER, unit, desc, start, lo, hi, **kw)


def _out(name, unit, desc):
    return Variable(name, OUTPUT, unit, desc)


def _bearing_outputs(gear: int, body: str) -> tuple:
    return tuple(
        [_out(f"F_bearing_{d}{gear}", "N", f"force of the {body} on its bearings along {d} ({what})")
         for d, what in (("x", "off the line of action"), ("y", "along the line of action"), ("z", "axial"))]
        + [_out(f"M_bearing_{d}{gear}", "N.m", f"tilting moment of the {body} on its bearings about {d}")
           for d in ("x", "y")])


#: The bearing span [m] of the FMU: gearmodel.dynamics3d.DEFAULT_BEARING_SPAN (this module
#: imports no numpy; tests/test_fmu_3d.py checks the two are equal). It bounds the offsets.
BEARING_SPAN = 0.12

#: The 3-D gear pair. Starts of None come from the build (table, blanks, resolved defaults).
HELICAL_GEAR_PAIR_3D = Contract(
    "HelicalGearPair3D",
    "helical gear pair, 3-D lumped model: 6 DOF per gear (off-line-of-action, line-of-action, axial, two tilts, "
    "spin), bearing forces and moments", (
        _in("T1", "N.m", "pinion drive torque (positive drives the pinion in its direction of rotation)"),
        _in("T2", "N.m", "gear load torque (positive opposes the gear's rotation)"),
        _par("mu", "1", "tooth friction coefficient (within the mesh table's range)", lo=0.0, lo_open=False),
        _par("c_mesh", "N.s/m", "mesh damping along the tooth normal", lo=0.0, hi=1e8, lo_open=False),
        # lower bound as the 6-DOF contract: below 1e4 N/m a 40 kg gear would hang at 2 Hz
        _par("k_bearing", "N/m", "bearing stiffness along y (line of action), both gears", lo=1e4, hi=1e13,
             lo_open=False),
        _par("c_bearing", "N.s/m", "bearing damping along y, both gears", lo=0.0, hi=1e9, lo_open=False),
        _par("k_bearing_x", "N/m", "bearing stiffness along x (off the line of action), both gears", lo=1e4,
             hi=1e13, lo_open=False),
        _par("c_bearing_x", "N.s/m", "bearing damping along x, both gears", lo=0.0, hi=1e9, lo_open=False),
        _par("k_bearing_z", "N/m", "axial bearing stiffness, both gears", lo=1e4, hi=1e13, lo_open=False),
        _par("c_bearing_z", "N.s/m", "axial bearing damping, both gears", lo=0.0, hi=1e9, lo_open=False),
        # lower bound: two bearings of the smallest k_bearing 0.2 m apart, 1e4 (0.1)^2 N m/rad
        _par("k_tilt", "N.m/rad", "tilting stiffness of the bearings about x and y at their mid-span, both gears "
             "(default: two bearings at +-bearing_span/2)", lo=1e2, hi=1e13, lo_open=False),
        _par("c_tilt", "N.m.s/rad", "tilting damping of the bearings about x and y, both gears", lo=0.0, hi=1e9,
             lo_open=False),
        # lower bounds as the 6-DOF contract (a 10 mm steel gear)
        _par("m1", "kg", "pinion mass", lo=1e-3, hi=1e5, lo_open=False),
        _par("m2", "kg", "gear mass", lo=1e-3, hi=1e5, lo_open=False),
        _par("J1", "kg.m2", "pinion polar moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
        _par("J2", "kg.m2", "gear polar moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
        _par("Jd1", "kg.m2", "pinion diametral (tilting) moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
        _par("Jd2", "kg.m2", "gear diametral (tilting) moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
        _par("lock_tilt", "1", "1: the tilts are held at zero (the bearings carry the moments), 0: free",
             lo=0.0, hi=1.0, lo_open=False, hi_open=False),
        _par("omega1_start", "rad/s", "pinion speed at the start (static equilibrium under T1; 0: at rest)",
             lo=0.0, hi=1e5, lo_open=False),
        _par("max_internal_step", "s", "largest internal integration step within one communication step",
             lo=1e-8, hi=1.0, lo_open=False, hi_open=False),
        _out("x1", "m", "pinion displacement along x (normal to the plane of action, the friction direction)"),
        _out("y1", "m", "pinion displacement along y (line-of-action direction)"),
        _out("z1", "m", "pinion axial displacement z"),
        _out("psi_x1", "rad", "pinion tilt about x"),
        _out("psi_y1", "rad", "pinion tilt about y"),
        _out("theta1", "rad", "pinion rotation angle"),
        _out("x2", "m", "gear displacement along x"),
        _out("y2", "m", "gear displacement along y"),
        _out("z2", "m", "gear axial displacement z"),
        _out("psi_x2", "rad", "gear tilt about x"),
        _out("psi_y2", "rad", "gear tilt about y"),
        _out("theta2", "rad", "gear rotation angle"),
        _out("omega1", "rad/s", "pinion angular velocity"),
        _out("omega2", "rad/s", "gear angular velocity"),
        _out("x1_dot", "m/s", "pinion velocity along x"),
        _out("y1_dot", "m/s", "pinion velocity along y"),
        _out("z1_dot", "m/s", "pinion axial velocity"),
        _out("x2_dot", "m/s", "gear velocity along x"),
        _out("y2_dot", "m/s", "gear velocity along y"),
        _out("z2_dot", "m/s", "gear axial velocity"),
        _out("F_mesh", "N", "dynamic mesh force along the tooth normal at the load centre (0: teeth separated)"),
        _out("dte", "m", "dynamic transmission error: mesh approach along the tooth normal at the load centre"),
        _out("k_mesh", "N/m", "friction-modulated mesh stiffness along the tooth normal at the current mesh phase"),
        _out("friction_power", "W", "power dissipated by tooth friction, -Q_fric . qdot"),
        *_bearing_outputs(1, "pinion"),
        *_bearing_outputs(2, "gear"),
        # appended after the outputs so that the earlier value references stay; the range is
        # +-bearing_span of the library default the FMU's tilting stiffness comes from
        _par("bearing_offset1", "m", "axial position of the pinion's centre relative to the mid-span of its two "
             "bearings (0: midway; couples its translations with its tilts)", lo=-BEARING_SPAN, hi=BEARING_SPAN,
             lo_open=False, hi_open=False),
        _par("bearing_offset2", "m", "axial position of the gear's centre relative to the mid-span of its two "
             "bearings", lo=-BEARING_SPAN, hi=BEARING_SPAN, lo_open=False, hi_open=False),
    ))

#: Outputs read from the library's state vector: name -> index in
#: gearmodel.dynamics3d.STATE_NAMES (q: x, y, z, psi_x, psi_y, theta per gear; then qdot; xi).
GEAR_PAIR_3D_STATE_OUTPUTS = {"x1": 0, "y1": 1, "z1": 2, "psi_x1": 3, "psi_y1": 4, "theta1": 5, "x2": 6, "y2": 7,
                              "z2": 8, "psi_x2": 9, "psi_y2": 10, "theta2": 11, "omega1": 17, "omega2": 23,
                              "x1_dot": 12, "y1_dot": 13, "z1_dot": 14, "x2_dot": 18, "y2_dot": 19, "z2_dot": 20}
#: Outputs of the mesh law at the state (gearmodel.dynamics3d.outputs), in this order.
GEAR_PAIR_3D_MESH_OUTPUTS = ("F_mesh", "dte", "k_mesh", "friction_power")
#: Bearing-load outputs, (gear index, component index) into bearing_loads' (2, 5) array.
GEAR_PAIR_3D_BEARING_OUTPUTS = {f"{kind}_bearing_{d}{g}": (g - 1, c)
                                for g in (1, 2)
                                for c, (kind, d) in enumerate((("F", "x"), ("F", "y"), ("F", "z"), ("M", "x"),
                                                               ("M", "y")))}
#: FMU parameters passed to gearmodel.dynamics3d.Parameters3D under the same names
#: (lock_tilt as a bool: 1 True, 0 False).
GEAR_PAIR_3D_PARAMETERS = ("mu", "c_mesh", "k_bearing", "c_bearing", "k_bearing_x", "c_bearing_x", "k_bearing_z",
                           "c_bearing_z", "k_tilt", "c_tilt", "m1", "m2", "J1", "J2", "Jd1", "Jd2", "lock_tilt",
                           "bearing_offset1", "bearing_offset2")

CONTRACTS[HELICAL_GEAR_PAIR_3D.model_name] = HELICAL_GEAR_PAIR_3D
