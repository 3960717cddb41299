/* The model.h life cycle of the inertia-like components (rotor.h): the state (phi, w)
 * advanced by classical RK4 (Kutta 1901; Hairer, Norsett, Wanner, Solving ODEs I, 2nd
 * ed., Springer 1993, II.1) in n = max(1, ceil(h / max_internal_step - 1e-9)) equal
 * sub-steps with the input held, in the operation order of rk4() in
 * fmu_src/components/fmi_common.py, so that the native and the pythonfmu components
 * agree bit for bit. */
#include <math.h>

#include "rotor.h"
#include "unit_support.h"

struct Model {
    ModelAllocator alloc;   /* a copy: the glue's struct need not outlive model_new */
    double max_internal_step;
    int prepared;
};

/* x' = f(x) with the input tau held. */
static void deriv(const double *values, double tau, const double x[ROTOR_N_STATES], double dx[ROTOR_N_STATES])
{
    const RotorDefinition *d = &rotor_definition;
    double J = values[d->vr_J];
    dx[ROTOR_PHI] = x[ROTOR_W];
    dx[ROTOR_W] = d->law_drives ? (d->law(values, x[ROTOR_W]) - tau) / J : (tau - d->law(values, x[ROTOR_W])) / J;
}

static void rk4(const double *values, double tau, double h, long n, double x[ROTOR_N_STATES])
{
    long i;
    int j;
    for (i = 0; i < n; ++i) {
        double k1[ROTOR_N_STATES], k2[ROTOR_N_STATES], k3[ROTOR_N_STATES], k4[ROTOR_N_STATES], y[ROTOR_N_STATES];
        deriv(values, tau, x, k1);
        for (j = 0; j < ROTOR_N_STATES; ++j) y[j] = x[j] + 0.5 * h * k1[j];
        deriv(values, tau, y, k2);
        for (j = 0; j < ROTOR_N_STATES; ++j) y[j] = x[j] + 0.5 * h * k2[j];
        deriv(values, tau, y, k3);
        for (j = 0; j < ROTOR_N_STATES; ++j) y[j] = x[j] + h * k3[j];
        deriv(values, tau, y, k4);
        for (j = 0; j < ROTOR_N_STATES; ++j) x[j] = x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
}

size_t model_n_states(void) { return ROTOR_N_STATES; }

Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len)
{
    (void)resource_dir;   /* no resources */
    return (Model *)unit_allocate(alloc, sizeof(Model), rotor_definition.name, msg, msg_len);
}

void model_free(Model *m)
{
    if (m != NULL) m->alloc.free_fn(m);
}

/* Nothing to check beyond the contract ranges (the Python slaves check only those). */
int model_prepare(Model *m, const double *values, char *msg, size_t msg_len)
{
    if (m == NULL || values == NULL) return unit_fail(msg, msg_len, "model_prepare was called without a model or values");
    m->max_internal_step = values[rotor_definition.vr_max_internal_step];
    m->prepared = 1;
    return 0;
}

int model_check_inputs(const Model *m, const double *values, char *msg, size_t msg_len)
{
    (void)m; (void)values; (void)msg; (void)msg_len;
    return 0;
}

int model_initial_state(Model *m, const double *values, double *state, char *msg, size_t msg_len)
{
    (void)m; (void)msg; (void)msg_len;
    state[ROTOR_PHI] = values[rotor_definition.vr_phi_start];
    state[ROTOR_W] = values[rotor_definition.vr_w_start];
    return 0;
}

int model_step(Model *m, const double *values, double t, double h, const double *state_in, double *state_out,
               char *msg, size_t msg_len)
{
    const RotorDefinition *d = &rotor_definition;
    double x[ROTOR_N_STATES], n_real;
    long n;
    (void)t;
    if (!m->prepared) return unit_fail(msg, msg_len, "model_step was called before model_prepare");
    if (!(isfinite(h) && h > 0.0)) return unit_fail(msg, msg_len, "the step size %.15g s is not finite and > 0", h);
    n_real = ceil(h / m->max_internal_step - 1e-9);
    if (!(n_real <= (double)MODEL_MAX_SUBSTEPS))
        return unit_fail(msg, msg_len, "the step size %.15g s would need %.15g internal steps of "
                    "max_internal_step=%.15g s (at most %ld are allowed)",
                    h, n_real, m->max_internal_step, MODEL_MAX_SUBSTEPS);
    n = n_real < 1.0 ? 1 : (long)n_real;
    x[ROTOR_PHI] = state_in[ROTOR_PHI];
    x[ROTOR_W] = state_in[ROTOR_W];
    rk4(values, values[d->vr_tau], h / (double)n, n, x);
    /* as the Python slaves: refuse a step whose state or outputs are not finite */
    if (!(isfinite(x[ROTOR_PHI]) && isfinite(x[ROTOR_W]) && isfinite(d->law(values, x[ROTOR_W]) * x[ROTOR_W])))
        return unit_fail(msg, msg_len, "the step of %.15g s ends in a non-finite state or output "
                    "(phi=%g rad, w=%g rad/s)", h, x[ROTOR_PHI], x[ROTOR_W]);
    state_out[ROTOR_PHI] = x[ROTOR_PHI];
    state_out[ROTOR_W] = x[ROTOR_W];
    return 0;
}

const char *model_input_warning(const Model *m, const double *values)
{
    (void)m; (void)values;
    return NULL;
}
