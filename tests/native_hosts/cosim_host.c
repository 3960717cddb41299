/*
 * A non-Python co-simulation host for the gear-pair FMU: libcosim's C API drives the
 * FMU with its start values (no inputs are set) on a fixed step.
 *
 *     cosim_host FMU STEP_NS N_STEPS VR...
 *
 * After every step it prints one line: the step number, the time in ns and the values
 * of the variables VR... (value references) with %.17g, which reproduces each double
 * exactly. The last line is "end <time in ns>". Exit status 0 on success; on a failure
 * a message on stderr and status 1.
 */
#include <stdio.h>
#include <stdlib.h>

#include "cosim_min.h"

#define MAX_VARS 64

static int fail(const char *what) {
    fprintf(stderr, "cosim_host: %s failed: [%d] %s\n", what, cosim_last_error_code(), cosim_last_error_message());
    return 1;
}

int main(int argc, char **argv) {
    cosim_value_reference vr[MAX_VARS];
    double value[MAX_VARS];
    cosim_execution_status status;
    cosim_execution *ex;
    cosim_slave *slave;
    cosim_observer *obs;
    cosim_slave_index index;
    long long step_ns, n_steps, k;
    int nv = argc - 4, i, rc = 0;

    if (argc < 5 || nv > MAX_VARS) {
        fprintf(stderr, "usage: cosim_host FMU STEP_NS N_STEPS VR... (at most %d value references)\n", MAX_VARS);
        return 2;
    }
    step_ns = atoll(argv[2]);
    n_steps = atoll(argv[3]);
    for (i = 0; i < nv; i++) vr[i] = (cosim_value_reference)strtoul(argv[4 + i], NULL, 10);

    cosim_log_setup_simple_console_logging();
    cosim_log_set_output_level(COSIM_LOG_WARNING);   /* the default level is very verbose */

    ex = cosim_execution_create(0, step_ns);
    if (ex == NULL) return fail("cosim_execution_create");
    slave = cosim_local_slave_create(argv[1], "gear");
    if (slave == NULL) {
        cosim_execution_destroy(ex);
        return fail("cosim_local_slave_create");
    }
    obs = cosim_last_value_observer_create();
    index = cosim_execution_add_slave(ex, slave);
    if (obs == NULL) rc = fail("cosim_last_value_observer_create");
    else if (index < 0) rc = fail("cosim_execution_add_slave");
    else if (cosim_execution_add_observer(ex, obs) != 0) rc = fail("cosim_execution_add_observer");

    for (k = 1; rc == 0 && k <= n_steps; k++) {
        if (cosim_execution_step(ex, 1) != 0) {
            fprintf(stderr, "cosim_host: step %lld: ", k);
            rc = fail("cosim_execution_step");
        } else if (cosim_observer_slave_get_real(obs, index, vr, (size_t)nv, value) != 0) {
            rc = fail("cosim_observer_slave_get_real");
        } else if (cosim_execution_get_status(ex, &status) != 0) {
            rc = fail("cosim_execution_get_status");
        } else {
            printf("%lld %lld", k, (long long)status.current_time);
            for (i = 0; i < nv; i++) printf(" %.17g", value[i]);
            printf("\n");
        }
    }
    if (rc == 0) {
        if (cosim_execution_get_status(ex, &status) != 0) rc = fail("cosim_execution_get_status");
        else printf("end %lld\n", (long long)status.current_time);
    }

    /* the execution first (it runs the slave), then the handles; destroying the slave
       removes the FMU's unpacked copy from the temporary directory */
    cosim_execution_destroy(ex);
    cosim_local_slave_destroy(slave);
    if (obs != NULL) cosim_observer_destroy(obs);
    return rc;
}
