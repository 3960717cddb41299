"""6-DOF bending-torsion-axial dynamics of a helical gear pair with tooth friction.

Models the lumped-parameter helical pair of the reference paper [1]: pinion (1) and
gear (2), each with a translation y along the transverse line of action, a translation
z along its axis and a rotation theta, on linear bearings (stiffness k_b, damping c_b
in y and z), coupled by one mesh spring-damper along the tooth normal (the normal of
the tooth surface lies in the plane of action, inclined by the base helix angle
beta_b to the transverse plane). The spring is the friction-modulated time-varying
mesh stiffness k_e of a :class:`gearmodel.mesh_table.MeshTable`, looked up at the mesh
phase given by the pinion's actual rotation angle and at the friction coefficient mu.
Sliding friction enters as the paper's sums Sigma sgn(xi_i) mu N_i with the moment
arms l_i and D - l_i, evaluated from the table's friction factors times the
instantaneous mesh force. Two integrators are provided: a numpy-only fixed-step
exponential integrator (:func:`advance`, used by the FMU) and a
``scipy.integrate.solve_ivp`` reference (:func:`reference_solution`).

Modules (each name is also available here, as ``gearmodel.dynamics.<name>``)
------------------------------------------------------------------------------
* :mod:`.parameters`  the state layout, :class:`DynamicParameters`, the paper's constants, the blank inertias
* :mod:`.propagator`  matrix exponential, :class:`PreparedModel` / :func:`prepare`, system matrices,
  Van Loan blocks, the fused ExpRK3 step matrix
* :mod:`.mesh_law`    THE mesh law (scalar :func:`mesh_law_scalar`, vectorised :func:`mesh_law_array`),
  the table lookup, the mesh inputs and outputs
* :mod:`.stepper`     :func:`advance`, :func:`internal_step`, :data:`MAX_SUBSTEPS`, :func:`fmu_internal_step`
* :mod:`.statics`     quasi-static load, mean load torque, static equilibrium
* :mod:`.analysis`    right-hand side, scipy reference, linear and modal analysis, energy balance

The first five are the FMU runtime: the pythonfmu build bundles them (with this file,
less its import of :mod:`.analysis`) and hashes only them into the FMU's GUID.

Coordinates, state vector and sign convention (derived in docs/theory-dynamics.md)
---------------------------------------------------------------------------------
``q = [y1, z1, theta1, y2, z2, theta2]`` [m, m, rad, m, m, rad]; the state is
``x = [q (6), qdot (6), xi (1)]`` (13 floats), ``xi = integral (theta2_dot - omega2_ref) dt``
[rad] being the integrator of the optional speed-regulating load (zero and frozen when
the load torque is prescribed).

* y points along the transverse line of action in the direction in which the pinion
  pushes the gear; z along the axes such that the tooth normal is
  n = (cos beta_b, sin beta_b) in (y, z).
* theta1 is positive in the pinion's driving sense, theta2 positive in the gear's
  driven sense, so rigid meshing is r_b1 theta1 = r_b2 theta2.
* Mesh approach along the tooth normal (the dynamic transmission error, DTE)::

      delta = cos(bb) (y1 + r_b1 theta1 - y2 - r_b2 theta2) + sin(bb) (z1 - z2) = g . q

  with g = [cb, sb, r_b1 cb, -cb, -sb, -r_b2 cb].
* Normal mesh force (compressive, >= 0; zero when the teeth separate)::

      F = k_e(phase, mu) (delta - e) + c_m (delta_dot - e_dot),  F = 0 if delta - e <= 0

  e(phase) is the no-load transmission error (tooth error) along the normal; its
  components along y and z are e_y = e cb and e_z = e sb (as in [1]).
* Generalised forces: mesh -F g; friction +mu F w with
  w = fric_n [cb, sb, 0, -cb, -sb, 0] + fric_l1 [0, 0, -1, 0, 0, 0] + fric_l2 [0, 0, 0, 0, 0, 1]
  (fric_* = Sigma s_i N_i (1, l_i, D - l_i) / F from the table, s_i = +1 in recess);
  input torque +T1 on theta1; load torque -T2 on theta2; bearings -K_b q - C_b qdot::

      m1 y1''  + c_b y1'  + k_b y1  = -F cb + mu F fric_n cb
      m1 z1''  + c_b z1'  + k_b z1  = -F sb + mu F fric_n sb
      J1 th1''                      =  T1 - F r_b1 cb - mu F fric_l1
      m2 y2''  + c_b y2'  + k_b y2  =  F cb - mu F fric_n cb
      m2 z2''  + c_b z2'  + k_b z2  =  F sb - mu F fric_n sb
      J2 th2''                      = -T2 + F r_b2 cb + mu F fric_l2

  Quasi-statically T1 = F (r_b1 cb + mu fric_l1), the table's torque balance.

The translational friction terms are the paper's projection of the friction force on y
and z with cos/sin beta_b, implemented as printed (relative sign included) although the
physical friction force acts perpendicular to the plane of action, a direction this
model has no degree of freedom for (docs/theory-dynamics.md, errata).

References
----------
.. [1] The reference paper (shared/paper/helical-gear-friction-paper.txt): 6-DOF
   equations of motion, F_y, F_z, e_y = e cos beta_b, e_z = e sin beta_b, friction sums,
   D = (r_b1 + r_b2) tan(alpha_wt), dynamic parameters m, c_m, c_b, k_b, T1, P.
.. [2] A. Kahraman, "Dynamic analysis of a multi-mesh helical gear train",
   J. Mech. Des. 116 (1994) 706-712: mesh deflection projected on the tooth normal,
   F_y = F cos beta_b, F_z = F sin beta_b (consistent single-spring form).
.. [3] M. Hochbruck, A. Ostermann, "Explicit exponential Runge-Kutta methods for
   semilinear parabolic problems", SIAM J. Numer. Anal. 43 (2005) 1069-1090, and
   "Exponential integrators", Acta Numerica 19 (2010) 209-286: the third-order scheme
   with c2 = 1/3, c3 = 2/3, b2 = 0. Compared with (not used): S. M. Cox, P. C. Matthews,
   "Exponential time differencing for stiff systems", J. Comput. Phys. 176 (2002)
   430-455 (ETD2RK, the previous stepper; ETD3RK).
.. [4] N. J. Higham, "The scaling and squaring method for the matrix exponential
   revisited", SIAM J. Matrix Anal. Appl. 26 (2005) 1179-1193; C. Van Loan,
   "Computing integrals involving the matrix exponential", IEEE TAC 23 (1978) 395-404
   (block-matrix exponential for the hold integrals).
.. [5] G. Niemann, H. Winter, Maschinenelemente II, Springer 1989: polar moment of a
   solid disc blank (via gearmodel.geometry.GearPair.blank_inertia).
.. [6] M. Vaishya, R. Singh, "Sliding friction-induced non-linearity and parametric
   effects in gear dynamics", J. Sound Vib. 248 (2001) 671-694: friction direction
   sgn(sliding velocity), smoothed for numerical integration.
"""
from __future__ import annotations

# The FMU runtime: gearmodel.fmu_build bundles these modules, and this file with the last
# statement (the analysis module's names; not in the FMU) replaced by a comment.
from .parameters import (N_STATE, PAPER_BEARING_DAMPING, PAPER_BEARING_STIFFNESS, PAPER_MASS, PAPER_MESH_DAMPING,
                         PAPER_POWER, PAPER_SPEED, PAPER_TORQUE, STATE_NAMES, STATE_UNITS, DynamicParameters, _check,
                         far_end_values, far_ends_at, resolve_inertias, shaft_torque_arrays)
from .propagator import (_B_C, _B_S2, _B_S3, _B_U, _B_U3, _B_Y, _N_BUF, _N_OUT, _PADE6, B_C, B_S2, B_S3, B_U, B_U3,
                         B_Y, N_BUF, N_INPUT, N_OUT, PreparedModel, Propagator, _as_prepared, _fused_step,
                         _make_propagator, _output_matrix, _phi_blocks, _system_matrices, as_prepared, expm, prepare)
from .mesh_law import (_input_function, _mesh_arrays, _mesh_inputs, _mesh_scalar, _tooth_error, make_mesh_inputs,
                       mesh_forces, mesh_law_array, mesh_law_scalar, mesh_output_values, mesh_outputs, mesh_scalar,
                       phase_interval)
from .stepper import (FMU_STEP_INTERVALS_AS_COMPUTED, FMU_STEP_INTERVALS_SMOOTH, MAX_SUBSTEPS, advance,
                      far_end_forcing, fmu_internal_step, internal_step)
from .statics import mean_load_torque, quasi_static_load, shaft_input_torque, shaft_torques, static_equilibrium
from .analysis import (_integrate, _rhs_scalar, _slope, energy_balance, energy_powers, linear_matrices, load_torque,
                       modal_damping_ratios, natural_frequencies, reference_solution,
                       reference_through_contact_changes, rhs)
