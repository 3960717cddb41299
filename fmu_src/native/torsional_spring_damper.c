/* TorsionalSpringDamper model unit: a shaft or coupling as a torsional spring-damper.
 *
 * A C port of the pythonfmu slave fmu_src/components/torsional_spring_damper.py, same
 * physics and operation order. The block takes the angles and speeds of its two
 * flanges and gives the torque, with the constitutive law of
 * Modelica.Mechanics.Rotational.Components.SpringDamper (Modelica Standard Library 4.0):
 *
 *     tau = k (phi_a - phi_b - phi_rel0) + d (w_a - w_b),    P_loss = d (w_a - w_b)^2.
 *
 * tau is the torque carried from flange a to flange b (it drives the body at b with
 * +tau and brakes the body at a with -tau); P_loss is the power the damper dissipates.
 * The block has no state: its outputs are direct feedthrough of the inputs, and a
 * step only succeeds. (A solid steel shaft of diameter D and length L has
 * k = G pi D^4 / (32 L), G = 80 GPa; an elastic coupling adds its own stiffness in
 * series.) */

#include "model.h"
#include "unit_support.h"
#include "fmu_config.h"   /* VR_<NAME>: value references from the contract */

struct Model {
    ModelAllocator alloc;   /* a copy: the glue's struct need not outlive this call */
};

size_t model_n_states(void) { return 0; }

Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len)
{
    (void)resource_dir;   /* no resources */
    return (Model *)unit_allocate(alloc, sizeof(Model), "torsional spring-damper", msg, msg_len);
}

void model_free(Model *m)
{
    if (m != NULL) m->alloc.free_fn(m);
}

/* Nothing to check beyond the contract ranges (the Python slave checks only those), and
 * nothing to precompute: the outputs are read from ``values`` when they are needed. */
int model_prepare(Model *m, const double *values, char *msg, size_t msg_len)
{
    if (m == NULL || values == NULL) return unit_fail(msg, msg_len, "model_prepare was called without a model or values");
    return 0;
}

int model_check_inputs(const Model *m, const double *values, char *msg, size_t msg_len)
{
    (void)m;
    (void)values;
    (void)msg;
    (void)msg_len;
    return 0;
}

/* No state: nothing to write (``state`` may be NULL). */
int model_initial_state(Model *m, const double *values, double *state, char *msg, size_t msg_len)
{
    (void)m;
    (void)values;
    (void)state;
    (void)msg;
    (void)msg_len;
    return 0;
}

/* No state: every step succeeds (the state vectors have length 0 and may be NULL). */
int model_step(Model *m, const double *values, double t, double h, const double *state_in, double *state_out,
               char *msg, size_t msg_len)
{
    (void)m;
    (void)values;
    (void)t;
    (void)h;
    (void)state_in;
    (void)state_out;
    (void)msg;
    (void)msg_len;
    return 0;
}

/* Direct feedthrough of the current inputs (TorsionalSpringDamper.outputs). Inputs and
 * parameters are read before any output is written (out_values may be ``values``). */
void model_outputs(const Model *m, const double *values, const double *state, double *out_values)
{
    double k = values[VR_K], d = values[VR_D];
    double dw = values[VR_W_A] - values[VR_W_B];
    double tau = k * (values[VR_PHI_A] - values[VR_PHI_B] - values[VR_PHI_REL0]) + d * dw;
    double p_loss = d * dw * dw;
    (void)m;
    (void)state;
    out_values[VR_TAU] = tau;
    out_values[VR_P_LOSS] = p_loss;
}

const char *model_input_warning(const Model *m, const double *values)
{
    (void)m;
    (void)values;
    return NULL;
}
