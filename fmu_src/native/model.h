/* The interface between the shared FMI 2.0 glue (fmi2_glue.c) and one model unit.
 *
 * The glue owns the FMI life cycle: the state machine, value access, the step checks,
 * the FMU state (get/set/serialize) and logging. A model unit (e.g.
 * helical_gear_pair.c) owns the physics: it reads its resources, validates and
 * prepares its parameters, and advances its state vector. The variable table is
 * generated from the project's FMU contract (gearmodel/fmu_contract.py) into
 * fmu_config.c; a value reference is the index into it and into the value array.
 *
 * All model functions report problems by writing one sentence into ``msg`` (at most
 * ``msg_len`` bytes, always terminated) and returning a nonzero code. */
#ifndef GEARMODEL_MODEL_H
#define GEARMODEL_MODEL_H

#include <stddef.h>

typedef enum { VAR_INPUT = 0, VAR_PARAMETER = 1, VAR_OUTPUT = 2 } VarKind;

typedef struct {
    const char *name;
    const char *unit;
    VarKind kind;
    double start;
    double lo, hi;          /* allowed range of an input or parameter */
    int lo_open, hi_open;   /* 1: the bound itself is excluded */
    int is_integer;         /* 1: an FMI Integer (outputs only; its value is kept as a whole double) */
} FmuVariable;

/* Generated per build (fmu_config.c). */
extern const char fmu_model_name[];
extern const char fmu_guid[];
extern const FmuVariable fmu_variables[];
extern const size_t fmu_n_variables;
/* SHA-256 (hex) of the model's resource file, "" if it has none. */
extern const char fmu_resource_sha256[];

/* Memory functions of the importer (fmi2CallbackFunctions), for the model's allocations. */
typedef struct {
    void *(*calloc_fn)(size_t n, size_t size);
    void (*free_fn)(void *p);
} ModelAllocator;

typedef struct Model Model;   /* defined by the model unit */

/* Length of the model's state vector (doubles), saved and restored with the FMU state. */
size_t model_n_states(void);

/* The largest number of internal sub-steps one fmi2DoStep may take (bounded work). */
#define MODEL_MAX_SUBSTEPS 2000000L

/* Create the model's private data and read its resources (directory path, no URI).
 * NULL on failure, with the reason in msg. */
Model *model_new(const char *resource_dir, const ModelAllocator *alloc, char *msg, size_t msg_len);
void model_free(Model *m);

/* Validate the parameters in ``values`` (indexed by value reference) beyond their
 * contract ranges (which the glue checks first) and precompute what stepping needs. */
int model_prepare(Model *m, const double *values, char *msg, size_t msg_len);

/* Problems of the current inputs beyond their contract ranges (model-specific limits);
 * 0 if they may be used. Called at initialization and before every step. */
int model_check_inputs(const Model *m, const double *values, char *msg, size_t msg_len);

/* The state at the start (after model_prepare) for the values in ``values``. */
int model_initial_state(Model *m, const double *values, double *state, char *msg, size_t msg_len);

/* Advance ``state_in`` from t by h with the inputs held; write ``state_out``. Nonzero:
 * the step is refused (the glue keeps the old state). Must not touch state_in. */
int model_step(Model *m, const double *values, double t, double h, const double *state_in, double *state_out,
               char *msg, size_t msg_len);

/* Write the outputs of ``state`` into ``values`` (output entries only). */
void model_outputs(const Model *m, const double *values, const double *state, double *out_values);

/* A warning the model wants logged once per instance for these inputs (or NULL). */
const char *model_input_warning(const Model *m, const double *values);

/* The host set the inputs vr[0..nvr-1] (fmi2SetReal after initialization): the model may
 * update its state for it (the gear pair restarts the age of its far-end inputs, which it
 * extrapolates). Called before the outputs are recomputed. The units that keep nothing of
 * their inputs get a no-op from the generated fmu_config.c (gearmodel.fmu_native). */
void model_inputs_set(const Model *m, const unsigned int *vr, size_t nvr, double *state);

#endif
