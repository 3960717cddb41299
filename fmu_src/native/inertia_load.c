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
 * classical RK4 (Kutta 1901; Hairer, Norsett, Wanner, Solving ODEs I, 2nd ed., 1993,
 * II.1) in n = max(1, ceil(h / max_internal_step - 1e-9)) equal sub-steps, as
 * rk4() in fmu_src/components/fmi_common.py. State: (phi, w). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>

#include "model.h"

/* Value references: the order of INERTIA_LOAD in gearmodel/fmu_contract.py
 * (inputs, parameters, outputs). */
enum {
    VR_TAU = 0,
    VR_J = 1,
    VR_K_V = 2,
    VR_K_Q = 3,
    VR_PHI_START = 4,
    VR_W_START = 5,
    VR_MAX_INTERNAL_STEP = 6,
    VR_PHI = 7,
    VR_W = 8,
    VR_TAU_LOAD = 9,
    VR_P_LOAD = 10
};

enum { ST_PHI = 0, ST_W = 1, N_STATES = 2 };

typedef struct {
    double J, k_v, k_q, max_internal_step;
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
    p.k_v = values[VR_K_V];
    p.k_q = values[VR_K_Q];
    p.max_internal_step = values[VR_MAX_INTERNAL_STEP];
    return p;
}

/* Load torque at speed w (InertiaLoad.load_torque). */
static double load_torque(const Params *p, double w)
{
    return p->k_v * w + p->k_q * w * fabs(w);
}

/* x' = f(x) with the input tau held. */
static void deriv(const Params *p, double tau, const double x[N_STATES], double dx[N_STATES])
{
    dx[ST_PHI] = x[ST_W];
    dx[ST_W] = (tau - load_torque(p, x[ST_W])) / p->J;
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
    (void)resource_dir; /* the load needs no resources */
    if (alloc == NULL || alloc->calloc_fn == NULL || alloc->free_fn == NULL) {
        fail(msg, msg_len, "no memory functions were given");
        return NULL;
    }
    m = (Model *)alloc->calloc_fn(1, sizeof *m);
    if (m == NULL) {
        fail(msg, msg_len, "out of memory allocating the inertia load");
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
    if (!(isfinite(x[ST_PHI]) && isfinite(x[ST_W]) && isfinite(load_torque(&m->p, x[ST_W]) * x[ST_W])))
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
    double t_l = load_torque(&p, w);
    (void)m;
    out_values[VR_PHI] = phi;
    out_values[VR_W] = w;
    out_values[VR_TAU_LOAD] = t_l;
    out_values[VR_P_LOAD] = t_l * w;
}

const char *model_input_warning(const Model *m, const double *values)
{
    (void)m;
    (void)values;
    return NULL;
}
