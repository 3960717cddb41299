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
 * classical RK4 (Kutta 1901; Hairer, Norsett, Wanner, Solving ODEs I, 2nd ed., 1993,
 * II.1) in n = max(1, ceil(h / max_internal_step - 1e-9)) equal sub-steps, as
 * rk4() in fmu_src/components/fmi_common.py. State: (phi, w). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>

#include "model.h"

/* Value references: the order of INDUCTION_MOTOR in gearmodel/fmu_contract.py
 * (inputs, parameters, outputs). */
enum {
    VR_TAU = 0,
    VR_J = 1,
    VR_OMEGA_SYNC = 2,
    VR_T_BREAKDOWN = 3,
    VR_S_BREAKDOWN = 4,
    VR_PHI_START = 5,
    VR_W_START = 6,
    VR_MAX_INTERNAL_STEP = 7,
    VR_PHI = 8,
    VR_W = 9,
    VR_TAU_EM = 10,
    VR_P_EM = 11
};

enum { ST_PHI = 0, ST_W = 1, N_STATES = 2 };

typedef struct {
    double J, omega_sync, T_breakdown, s_breakdown, max_internal_step;
} Params;

struct Model {
    ModelAllocator alloc;   /* a copy: the glue's struct need not outlive this call */
    Params p;       /* the parameters fixed by model_prepare */
    int prepared;
};

/* Write one sentence into msg (at most msg_len bytes, terminated); return 1 (failure). */
#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static int fail(char *msg, size_t msg_len, const char *fmt, ...)
{
    va_list ap;
    if (msg != NULL && msg_len > 0) {
        va_start(ap, fmt);
        vsnprintf(msg, msg_len, fmt, ap);
        va_end(ap);
    }
    return 1;
}

static Params params_of(const double *values)
{
    Params p;
    p.J = values[VR_J];
    p.omega_sync = values[VR_OMEGA_SYNC];
    p.T_breakdown = values[VR_T_BREAKDOWN];
    p.s_breakdown = values[VR_S_BREAKDOWN];
    p.max_internal_step = values[VR_MAX_INTERNAL_STEP];
    return p;
}

/* Kloss torque at rotor speed w (InductionMotor.torque). */
static double kloss_torque(const Params *p, double w)
{
    double s = (p->omega_sync - w) / p->omega_sync;
    double sb = p->s_breakdown;
    return 2.0 * p->T_breakdown * s * sb / (s * s + sb * sb);
}

/* x' = f(x) with the input tau held. */
static void deriv(const Params *p, double tau, const double x[N_STATES], double dx[N_STATES])
{
    dx[ST_PHI] = x[ST_W];
    dx[ST_W] = (kloss_torque(p, x[ST_W]) - tau) / p->J;
}

/* n classical RK4 steps of size h, in place. */
static void rk4(const Params *p, double tau, double h, long n, double x[N_STATES])
{
    long i;
    int j;
    for (i = 0; i < n; ++i) {
        double k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], y[N_STATES];
        deriv(p, tau, x, k1);
        for (j = 0; j < N_STATES; ++j) y[j] = x[j] + 0.5 * h * k1[j];
        deriv(p, tau, y, k2);
        for (j = 0; j < N_STATES; ++j) y[j] = x[j] + 0.5 * h * k2[j];
        deriv(p, tau, y, k3);
        for (j = 0; j < N_STATES; ++j) y[j] = x[j] + h * k3[j];
        deriv(p, tau, y, k4);
        for (j = 0; j < N_STATES; ++j) x[j] = x[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
}

size_t model_n_states(void) { return N_STATES; }

Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len)
{
    Model *m;
    (void)resource_dir; /* the motor needs no resources */
    if (alloc == NULL || alloc->calloc_fn == NULL || alloc->free_fn == NULL) {
        fail(msg, msg_len, "no memory functions were given");
        return NULL;
    }
    m = (Model *)alloc->calloc_fn(1, sizeof *m);
    if (m == NULL) {
        fail(msg, msg_len, "out of memory allocating the induction motor");
        return NULL;
    }
    m->alloc = *alloc;
    return m;
}

void model_free(Model *m)
{
    if (m != NULL) m->alloc.free_fn(m);
}

/* Nothing to check beyond the contract ranges (the Python slave checks only those). */
int model_prepare(Model *m, const double *values, char *msg, size_t msg_len)
{
    if (m == NULL || values == NULL) return fail(msg, msg_len, "model_prepare was called without a model or values");
    m->p = params_of(values);
    m->prepared = 1;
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

int model_initial_state(Model *m, const double *values, double *state, char *msg, size_t msg_len)
{
    (void)m;
    (void)msg;
    (void)msg_len;
    state[ST_PHI] = values[VR_PHI_START];
    state[ST_W] = values[VR_W_START];
    return 0;
}

int model_step(Model *m, const double *values, double t, double h, const double *state_in, double *state_out,
               char *msg, size_t msg_len)
{
    double x[N_STATES], n_real;
    long n;
    (void)t;
    if (!m->prepared) return fail(msg, msg_len, "model_step was called before model_prepare");
    if (!(isfinite(h) && h > 0.0)) return fail(msg, msg_len, "the step size %.15g s is not finite and > 0", h);
    n_real = ceil(h / m->p.max_internal_step - 1e-9);
    if (!(n_real <= (double)MODEL_MAX_SUBSTEPS))
        return fail(msg, msg_len, "the step size %.15g s would need %.15g internal steps of "
                    "max_internal_step=%.15g s (at most %ld are allowed)",
                    h, n_real, m->p.max_internal_step, MODEL_MAX_SUBSTEPS);
    n = n_real < 1.0 ? 1 : (long)n_real;
    x[ST_PHI] = state_in[ST_PHI];
    x[ST_W] = state_in[ST_W];
    rk4(&m->p, values[VR_TAU], h / (double)n, n, x);
    /* as the Python slave: refuse a step whose state or outputs are not finite */
    if (!(isfinite(x[ST_PHI]) && isfinite(x[ST_W]) && isfinite(kloss_torque(&m->p, x[ST_W]) * x[ST_W])))
        return fail(msg, msg_len, "the step of %.15g s ends in a non-finite state or output "
                    "(phi=%g rad, w=%g rad/s)", h, x[ST_PHI], x[ST_W]);
    state_out[ST_PHI] = x[ST_PHI];
    state_out[ST_W] = x[ST_W];
    return 0;
}

/* The parameters come from ``values`` rather than the prepared copy, so that this also
 * gives provisional outputs before model_prepare. Inputs are read before any output is
 * written (out_values may be ``values``). */
void model_outputs(const Model *m, const double *values, const double *state, double *out_values)
{
    Params p = params_of(values);
    double phi = state[ST_PHI], w = state[ST_W];
    double t_em = kloss_torque(&p, w);
    (void)m;
    out_values[VR_PHI] = phi;
    out_values[VR_W] = w;
    out_values[VR_TAU_EM] = t_em;
    out_values[VR_P_EM] = t_em * w;
}

const char *model_input_warning(const Model *m, const double *values)
{
    (void)m;
    (void)values;
    return NULL;
}
