/*
 * The part of the libcosimc C API (Open Simulation Platform, libcosim 0.11) that
 * cosim_host.c calls. The libcosimpy wheel ships libcosimc.so but no header, so the
 * declarations are restated here; the types and the status struct follow the ctypes
 * bindings of libcosimpy 0.0.6 (CosimExecution.py, CosimLogging.py).
 *
 * Conventions of the library: functions returning int give 0 on success and -1 on
 * failure (then cosim_last_error_code / cosim_last_error_message tell why); the
 * create functions return NULL on failure. Times and durations are integer
 * nanoseconds.
 */
#ifndef GEARMODEL_TESTS_COSIM_MIN_H
#define GEARMODEL_TESTS_COSIM_MIN_H

#include <stddef.h>
#include <stdint.h>

typedef int64_t cosim_time_point;   /* ns since the epoch of the simulation */
typedef int64_t cosim_duration;     /* ns */
typedef uint32_t cosim_value_reference;
typedef int cosim_slave_index;

/* opaque handles */
typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_slave_s cosim_slave;
typedef struct cosim_observer_s cosim_observer;

typedef enum {
    COSIM_LOG_TRACE = 0, COSIM_LOG_DEBUG, COSIM_LOG_INFO, COSIM_LOG_WARNING, COSIM_LOG_ERROR, COSIM_LOG_FATAL
} cosim_log_severity_level;

typedef enum { COSIM_EXECUTION_STOPPED = 0, COSIM_EXECUTION_RUNNING, COSIM_EXECUTION_ERROR } cosim_execution_state;

typedef struct {
    cosim_time_point current_time;
    cosim_execution_state state;
    int error_code;
    double real_time_factor;
    double rolling_average_real_time_factor;
    double real_time_factor_target;
    int is_real_time_simulation;
    int steps_to_monitor;
} cosim_execution_status;

/* errors and logging */
int cosim_last_error_code(void);
const char *cosim_last_error_message(void);
int cosim_log_setup_simple_console_logging(void);
void cosim_log_set_output_level(cosim_log_severity_level level);

/* an execution with the fixed-step algorithm */
cosim_execution *cosim_execution_create(cosim_time_point start_time, cosim_duration step_size);
int cosim_execution_destroy(cosim_execution *execution);
int cosim_execution_step(cosim_execution *execution, size_t num_steps);
int cosim_execution_get_status(cosim_execution *execution, cosim_execution_status *status);

/* a slave running the FMU in this process */
cosim_slave *cosim_local_slave_create(const char *fmu_path, const char *instance_name);
int cosim_local_slave_destroy(cosim_slave *slave);
cosim_slave_index cosim_execution_add_slave(cosim_execution *execution, cosim_slave *slave);

/* an observer keeping the latest value of every variable */
cosim_observer *cosim_last_value_observer_create(void);
int cosim_observer_destroy(cosim_observer *observer);
int cosim_execution_add_observer(cosim_execution *execution, cosim_observer *observer);
int cosim_observer_slave_get_real(cosim_observer *observer, cosim_slave_index slave,
                                  const cosim_value_reference variables[], size_t nv, double values[]);

#endif
