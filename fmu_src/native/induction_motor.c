/* InductionMotor model unit: the rotor of an induction motor on a Kloss torque-speed curve.
 *
 * A C port of the pythonfmu slave fmu_src/components/induction_motor.py, same physics and
 * operation order, so that both FMUs agree to round-off. The block behaves like an
 * inertia: it takes the shaft torque tau and gives the rotor angle and speed:
 *
 *     J w' = tau_em(w) - tau,    phi' = w,
 *     tau_em(w) = 2 T_b s s_b / (s^2 + s_b^2),    s = (omega_sync - w) / omega_sync.
 *
 * tau_em is Kloss's steady-state torque of an induction machine with the stator
 * resistance neglected: its maximum T_b is reached at the breakdown slip s_b, and the
 * machine generates for s < 0. Written this way, the formula has no singularity at
 * s = 0 (unlike the usual 2 T_b / (s/s_b + s_b/s)). omega_sync is the mechanical
 * synchronous speed, 2 pi f_supply / pole pairs. Electrical transients are not modelled.
 * Source: M. Kloss (1911); e.g. I. Boldea, S. A. Nasar, The Induction Machine Handbook,
 * CRC Press 2002, ch. 11 (steady state, torque-slip curve).
 *
 * tau is the torque of the coupling shaft on the rotor (positive brakes the motor).
 * Within one communication step h, the input is held and the state is advanced by
 * classical RK4 in equal sub-steps (rotor.c, shared with the other inertia-like unit).
 * State: (phi, w). */
#include <math.h>

#include "rotor.h"
#include "fmu_config.h"   /* VR_<NAME>: value references from the contract */

/* Kloss torque at rotor speed w (InductionMotor.torque). */
static double kloss_torque(const double *v, double w)
{
    double s = (v[VR_OMEGA_SYNC] - w) / v[VR_OMEGA_SYNC];
    double sb = v[VR_S_BREAKDOWN];
    return 2.0 * v[VR_T_BREAKDOWN] * s * sb / (s * s + sb * sb);
}

const RotorDefinition rotor_definition = {kloss_torque, 1, VR_TAU, VR_J, VR_PHI_START, VR_W_START,
                                          VR_MAX_INTERNAL_STEP, VR_INPUT_EXTRAPOLATION,
                                          "induction motor"};

/* Inputs are read before any output is written (out_values may be ``values``). */
void model_outputs(const Model *m, const double *values, const double *state, double *out_values)
{
    double phi = state[ROTOR_PHI], w = state[ROTOR_W];
    double t_em = kloss_torque(values, w);
    (void)m;
    out_values[VR_PHI] = phi;
    out_values[VR_W] = w;
    out_values[VR_TAU_EM] = t_em;
    out_values[VR_P_EM] = t_em * w;
}
