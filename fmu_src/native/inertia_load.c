/* InertiaLoad model unit: a driven machine, an inertia with a speed-dependent load torque.
 *
 * A C port of the pythonfmu slave fmu_src/components/inertia_load.py, same physics and
 * operation order, so that both FMUs agree to round-off. The block behaves like an
 * inertia: it takes the shaft torque tau and gives the angle and speed:
 *
 *     J w' = tau - tau_load(w),    phi' = w,
 *     tau_load(w) = k_v w + k_q w |w|.
 *
 * The quadratic term is the torque of a centrifugal pump or fan, which by the affinity
 * laws grows with the square of the speed (e.g. J. F. Guelich, Centrifugal Pumps, 3rd
 * ed., Springer 2014, sec. 3.4); the linear term is viscous drag. Both oppose the
 * rotation. tau is the torque of the coupling shaft on the load (positive drives it).
 *
 * Within one communication step h, the input is held and the state is advanced by
 * classical RK4 in equal sub-steps (rotor.c, shared with the other inertia-like unit).
 * State: (phi, w). */
#include <math.h>

#include "rotor.h"
#include "fmu_config.h"   /* VR_<NAME>: value references from the contract */

/* Load torque at speed w (InertiaLoad.load_torque). */
static double load_torque(const double *v, double w)
{
    return v[VR_K_V] * w + v[VR_K_Q] * w * fabs(w);
}

const RotorDefinition rotor_definition = {load_torque, 0, VR_TAU, VR_J, VR_PHI_START, VR_W_START,
                                          VR_MAX_INTERNAL_STEP, VR_INPUT_EXTRAPOLATION,
                                          "inertia load"};

/* Inputs are read before any output is written (out_values may be ``values``). */
void model_outputs(const Model *m, const double *values, const double *state, double *out_values)
{
    double phi = state[ROTOR_PHI], w = state[ROTOR_W];
    double t_l = load_torque(values, w);
    (void)m;
    out_values[VR_PHI] = phi;
    out_values[VR_W] = w;
    out_values[VR_TAU_LOAD] = t_l;
    out_values[VR_P_LOAD] = t_l * w;
}
