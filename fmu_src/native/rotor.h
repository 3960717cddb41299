/* The shared part of the inertia-like component units (induction motor, inertia load):
 * a rotor J w' = +-(tau_law(w) - tau), phi' = w, integrated by classical RK4 with the
 * input tau held over the step or (parameter input_extrapolation = 1) extrapolated linearly
 * from its last two values. rotor.c implements the model.h life cycle for them; each unit
 * gives its torque law and value references in `rotor_definition` and writes its outputs. */
#ifndef GEARMODEL_ROTOR_H
#define GEARMODEL_ROTOR_H

#include "model.h"

typedef struct {
    /* The speed-dependent torque [N m] at speed w with the parameters in `values`. */
    double (*law)(const double *values, double w);
    /* 1: the law drives the rotor, J w' = law(w) - tau (a motor); 0: it brakes it,
     * J w' = tau - law(w) (a driven machine). */
    int law_drives;
    int vr_tau, vr_J, vr_phi_start, vr_w_start, vr_max_internal_step, vr_input_extrapolation;
    const char *name;   /* for messages */
} RotorDefinition;

/* Defined by the unit. */
extern const RotorDefinition rotor_definition;

/* State layout: angle, speed, and the torque input of the last step with that step's length
 * (0: no step yet), from which the input is extrapolated. */
enum { ROTOR_PHI = 0, ROTOR_W = 1, ROTOR_TAU_PREV = 2, ROTOR_H_PREV = 3, ROTOR_N_STATES = 4 };

#endif
