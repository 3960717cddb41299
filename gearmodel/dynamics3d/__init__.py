"""3-D lumped-parameter dynamics of a helical gear pair with tooth friction (6 DOF per gear).

Each gear body has three translations (x off the line of action, normal to the plane of
action; y along the transverse line of action; z axial), two tilts (psi_x, psi_y) and
the spin theta, on bearings with stiffness and damping per direction and in tilting.
The mesh is one spring-damper along the tooth normal acting at the instantaneous load
centre of the contact lines (its position along the line of action and along the face
width from the load-sharing model, per mesh phase and friction coefficient, in a
:class:`MeshTable3D`), so the mesh force produces tilting moments; sliding friction
acts along the sliding direction, normal to the plane of action, at the same load
distribution, with its own moments (the table's force and moment factors). The model is
the lumped form of the formulations of Kahraman [7] (6 DOF per helical gear, mesh along
the tooth normal) and Velex & Maatar [2] (mesh structure vector from the contact
geometry; there the stiffness is distributed along the contact lines, here it is carried
by its resultant at the load centre); friction in its true direction as Velex & Cahouet
[3] and He, Gunda & Singh [10] (the off-line-of-action friction excitation).

Modules
-------
* :mod:`.parameters`  state layout, :class:`Parameters3D` (validated), blank inertias
* :mod:`.table3d`     :class:`MeshTable3D`, :func:`mesh_table_3d` (from the load sharing)
* :mod:`.model`       :class:`Model3D` / :func:`prepare`, the mesh law, rhs, outputs, bearing loads
  and the reactions of each body's two bearings
* :mod:`.integrator`  fixed-step ExpRK3 :func:`advance` / :func:`simulate`, DOP853 :func:`reference_solution`
* :mod:`.analysis`    statics, textbook helical force components, modal analysis, energy balance

Coordinates and signs are derived in docs/theory-3d.md (with a figure); the paper's
6-DOF model (``gearmodel.dynamics``) stays the reproduction mode: with mu = 0 and
lock_tilt this model reduces to it (tested).

References
----------
.. [1] The reference paper (shared/paper/helical-gear-friction-paper.txt): the dynamic
   parameters m, c_m, c_b, k_b, T1, P; friction sums with arms l_i and D - l_i.
.. [2] P. Velex, M. Maatar, "A mathematical model for analyzing the influence of shape
   deviations and mounting errors on gear dynamic behaviour", J. Sound Vib. 191 (1996)
   629-660: rigid gear bodies with 6 DOF, the mesh as elastic foundation along the contact
   lines, structure vector of the normal approach.
.. [3] P. Velex, V. Cahouet, "Experimental and numerical investigations on the influence of
   tooth friction in spur and helical gear dynamics", J. Mech. Des. 122 (2000) 515-522:
   friction forces in the tooth plane, normal to the line of action, and their effect on
   the bearing forces.
.. [4] M. Hochbruck, A. Ostermann, "Explicit exponential Runge-Kutta methods for semilinear
   parabolic problems", SIAM J. Numer. Anal. 43 (2005) 1069-1090: the third-order scheme
   c = (0, 1/3, 2/3), b2 = 0 (as gearmodel.dynamics).
.. [5] C. Van Loan, "Computing integrals involving the matrix exponential", IEEE Trans.
   Autom. Control 23 (1978) 395-404 (phi-function blocks); N. J. Higham, SIAM J. Matrix
   Anal. Appl. 26 (2005) 1179-1193 (the expm of gearmodel.dynamics).
.. [6] M. Vaishya, R. Singh, J. Sound Vib. 248 (2001) 671-694: friction along sgn(v_s),
   smoothed (tanh) for integration.
.. [7] A. Kahraman, "Dynamic analysis of a multi-mesh helical gear train", J. Mech. Des.
   116 (1994) 706-712: transverse, axial, torsional and rocking DOF of each helical gear,
   mesh deflection projected on the tooth normal.
.. [8] J. L. Meriam, L. G. Kraige, Engineering Mechanics: Dynamics, Wiley, appendix B:
   moments of inertia of a hollow circular cylinder (polar m (r_o^2 + r_i^2)/2, about a
   diameter through the centre m (3 (r_o^2 + r_i^2) + L^2)/12).
.. [9] R. G. Budynas, J. K. Nisbett, Shigley's Mechanical Engineering Design, 10th ed.,
   McGraw-Hill 2015, section 13-16 (force analysis of helical gearing: W_r = W_t tan phi_t,
   W_a = W_t tan psi); G. Niemann, H. Winter, Maschinenelemente II, Springer 1989
   (the same at the working pitch circle, and the axial force's tilting moment F_a d_w/2).
.. [10] S. He, R. Gunda, R. Singh, "Effect of sliding friction on the dynamics of spur gear
   pair with realistic time-varying stiffness", J. Sound Vib. 301 (2007) 927-949: the
   off-line-of-action response excited by friction, growing with mu.
"""
from __future__ import annotations

from .parameters import (BEARING_DOFS, DOF_PER_GEAR, N_DOF, N_STATE, STATE_NAMES, STATE_UNITS, TILT_DOFS,
                         Parameters3D, blank_inertias, resolve_inertias)
from .table3d import GRID_ARRAYS, MeshTable3D, mesh_table_3d, slice_sums
from .model import (Model3D, bearing_loads, bearing_positions, bearing_reactions, from_gear_frame, generalised_forces,
                    load_torque, mesh_law, outputs, prepare, reactions_to_gear_frame, rhs, to_gear_frame)
from .integrator import MAX_SUBSTEPS, advance, internal_step, reference_solution, simulate, step_matrices
from .analysis import (energy_balance, energy_powers, helical_force_components, linear_matrices,
                       mean_load_torque, modal_damping_ratios, natural_frequencies, quasi_static_load,
                       static_equilibrium, steady_summary)
