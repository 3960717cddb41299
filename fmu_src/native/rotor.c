/* The model.h life cycle of the inertia-like components (rotor.h): the state (phi, w)
 * advanced by classical RK4 (Kutta 1901; Hairer, Norsett, Wanner, Solving ODEs I, 2nd
 * ed., Springer 1993, II.1) in n = max(1, ceil(h / max_internal_step - 1e-9)) equal
 * sub-steps with the input held, or with input_extrapolation = 1 the input extrapolated
 * linearly from this step's and the last step's values, tau(t) = tau_n + (tau_n -
 * tau_prev) / h_prev * t (a second-order coupling: the error of the held torque is first
 * order in h; docs/drivetrain.md), in the operation order of rk4() and rk4_input() in
 * fmu_src/components/fmi_common.py, so that the native and the pythonfmu components
 * agree bit for bit. */
#include <math.h>

#include "rotor.h"
#include "unit_support.h"

struct Model {
    ModelAllocator alloc;   /* a copy: the glue's struct need not outlive model_new */
    double max_internal_step;
    int extrapolate;        /* input_extrapolation = 1 */
    int prepared;
};

/* x' = f(x) with the input tau held. */
static void deriv(const double *values, double tau, const double x[2], double dx[2])
{
    const RotorDefinition *d = &rotor_definition;
    double J = values[d->vr_J];
    dx[ROTOR_PHI] = x[ROTOR_W];
    dx[ROTOR_W] = d->law_drives ? (d->law(values, x[ROTOR_W]) - tau) / J : (tau - d->law(values, x[ROTOR_W])) / J;
}

/* The integrated part of the state: phi and w. */
enum { N_ODE = 2 };

/* n RK4 steps of size h with the input held (extrapolate 0) or tau + rate t, t from the
 * first step's start (stages at each step's start, middle and end). */
static void rk4(const double *values, double tau, double rate, int extrapolate, double h, long n, double x[N_ODE])
{
    long i;
    int j;
    for (i = 0; i < n; ++i) {
        double k1[N_ODE], k2[N_ODE], k3[N_ODE], k4[N_ODE], y[N_ODE], u1 = tau, u2 = tau, u4 = tau;
        if (extrapolate) {
            double t0 = (double)i * h;
            u1 = tau + rate * t0;
            u2 = tau + rate * (t0 + 0.5 * h);
            u4 = tau + rate * (t0 + h);
        }
        deriv(values, u1, x, k1);
        for (j = 0; j < N_ODE; ++j) y[j] = x[j] + 0.5 * h * k1[j];
        deriv(values, u2, y, k2);
        for (j = 0; j < N_ODE; ++j) y[j] = x[j] + 0.5 * h * k2[j];
        deriv(values, u2, y, k3);
        for (j = 0; j < N_ODE; ++j) y[j] = x[j] + h * k3[j];
        deriv(values, u4, y, k4);
        for (j = 0; j < N_ODE; ++j) x[j] = x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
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

/* Beyond the contract ranges (checked by the glue): input_extrapolation is 0 or 1, as the
 * Python slaves check it. */
int model_prepare(Model *m, const double *values, char *msg, size_t msg_len)
{
    double e;
    if (m == NULL || values == NULL) return unit_fail(msg, msg_len, "model_prepare was called without a model or values");
    e = values[rotor_definition.vr_input_extrapolation];
    if (!(e == 0.0 || e == 1.0))
        return unit_fail(msg, msg_len, "parameter input_extrapolation=%.17g must be 0 (torque held) or 1 "
                         "(extrapolated linearly)", e);
    m->max_internal_step = values[rotor_definition.vr_max_internal_step];
    m->extrapolate = e == 1.0;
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
    state[ROTOR_TAU_PREV] = 0.0;
    state[ROTOR_H_PREV] = 0.0;
    return 0;
}

int model_step(Model *m, const double *values, double t, double h, const double *state_in, double *state_out,
               char *msg, size_t msg_len)
{
    const RotorDefinition *d = &rotor_definition;
    double x[N_ODE], n_real, tau = values[rotor_definition.vr_tau], rate = 0.0;
    int extrapolate;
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
    extrapolate = m->extrapolate && state_in[ROTOR_H_PREV] > 0.0;
    if (extrapolate) rate = (tau - state_in[ROTOR_TAU_PREV]) / state_in[ROTOR_H_PREV];
    rk4(values, tau, rate, extrapolate, h / (double)n, n, x);
    /* as the Python slaves: refuse a step whose state or outputs are not finite */
    if (!(isfinite(x[ROTOR_PHI]) && isfinite(x[ROTOR_W]) && isfinite(d->law(values, x[ROTOR_W]) * x[ROTOR_W])))
        return unit_fail(msg, msg_len, "the step of %.15g s ends in a non-finite state or output "
                    "(phi=%g rad, w=%g rad/s)", h, x[ROTOR_PHI], x[ROTOR_W]);
    state_out[ROTOR_PHI] = x[ROTOR_PHI];
    state_out[ROTOR_W] = x[ROTOR_W];
    state_out[ROTOR_TAU_PREV] = tau;
    state_out[ROTOR_H_PREV] = h;
    return 0;
}

const char *model_input_warning(const Model *m, const double *values)
{
    (void)m; (void)values;
    return NULL;
}
