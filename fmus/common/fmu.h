/* The interface between a model and the FMI API layers (fmi2_api.c, fmi3_api.c).
 *
 * A model is one C file that defines its data (a struct of plain values, no pointers:
 * the FMU state is a byte copy of it) and fills the table `MODEL` below. The API layer
 * owns the FMI state machine, the instance, logging, FMU states and their serialization;
 * the model only gets and sets its variables, checks its parameters and integrates a
 * communication step. Both API layers are compiled from the same model source, so an
 * FMI 2.0 and an FMI 3.0 build compute bit-identical values.
 *
 * Value references are unique across all types (FMI 3.0 requires it; FMI 2.0 allows
 * it), so one model serves both versions. Value reference 0 is time (declared in the
 * FMI 3.0 model description only).
 */
#ifndef COSIM_FMU_H
#define COSIM_FMU_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifndef MODEL_GUID
#include "model_guid.h" /* written by the builder: the fingerprint of the model description */
#endif

/* The same numbers as fmi2Status and fmi3Status. */
typedef enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 } FmuStatus;

/* Where an instance is in the FMI life cycle (FMI 2.0 names; FMI 3.0 maps onto them). */
typedef enum {
    FMU_INSTANTIATED,   /* after instantiate and reset: parameters and start values settable */
    FMU_INITIALIZATION, /* between enter- and exitInitializationMode */
    FMU_STEP,           /* stepping: inputs and tunable parameters settable */
    FMU_TERMINATED,
    FMU_FAILED          /* a call returned Error: only free and reset are allowed */
} FmuPhase;

typedef struct FmuInstance FmuInstance;

/* What an event update tells the importer (FMI 2.0 fmi2EventInfo, FMI 3.0's arguments of
 * fmi3UpdateDiscreteStates). The API layer clears it before calling the model. */
typedef struct {
    bool more;              /* newDiscreteStatesNeeded: call the update again */
    bool terminate;         /* terminateSimulation */
    bool values_changed;    /* valuesOfContinuousStatesChanged: the importer reads x anew */
    bool next_time_defined; /* a time event is due at next_time */
    double next_time;
} FmuEventInfo;

typedef struct {
    const char *identifier; /* the model identifier (library name, messages) */
    size_t size;            /* sizeof the model's data */
    bool co_simulation;     /* the interfaces the model description declares */
    bool model_exchange;
    size_t nx;              /* Model Exchange: number of continuous states */

    /* start values (instantiate, reset) */
    void (*reset)(void *m);
    /* variable access; NULL: the model has no variable of that type */
    FmuStatus (*get_real)(FmuInstance *fmu, const void *m, uint32_t vr, double *value);
    FmuStatus (*set_real)(FmuInstance *fmu, void *m, uint32_t vr, double value);
    FmuStatus (*get_integer)(FmuInstance *fmu, const void *m, uint32_t vr, int32_t *value);
    FmuStatus (*set_integer)(FmuInstance *fmu, void *m, uint32_t vr, int32_t value);
    FmuStatus (*get_boolean)(FmuInstance *fmu, const void *m, uint32_t vr, bool *value);
    FmuStatus (*set_boolean)(FmuInstance *fmu, void *m, uint32_t vr, bool value);
    /* FMI 2.0 input derivatives (canInterpolateInputs); NULL: not supported */
    FmuStatus (*set_input_derivative)(FmuInstance *fmu, void *m, uint32_t vr, int order,
                                      double value);
    /* exitInitializationMode: check the parameters, set up the states */
    FmuStatus (*initialize)(FmuInstance *fmu, void *m);
    /* Co-Simulation: advance from t to t + h with the inputs set */
    FmuStatus (*do_step)(FmuInstance *fmu, void *m, double t, double h);
    /* Model Exchange: continuous states x and their derivatives at the current time */
    void (*get_states)(const void *m, double x[]);
    void (*set_states)(void *m, const double x[]);
    void (*get_derivatives)(const void *m, double dx[]);
    /* Model Exchange events; NULL: none. nz event indicators, z[i] changing sign is a
     * state event; update_discrete runs in event mode at fmu_time(fmu) (initial event,
     * time, state and step events) and fills `info` */
    size_t nz;
    void (*get_event_indicators)(const void *m, double z[]);
    FmuStatus (*update_discrete)(FmuInstance *fmu, void *m, FmuEventInfo *info);
} FmuModel;

/* Defined by the model's C file. */
extern const FmuModel MODEL;

/* Services of the API layer to the model. */

/* Log a message (printf format). OK-level messages only when logging is on; warnings and
 * errors always. Returns `status`, so a model can write `return fmu_log(fmu, FMU_ERROR, ...)`. */
FmuStatus fmu_log(FmuInstance *fmu, FmuStatus status, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* The instance's life-cycle phase (a fixed parameter may be set only before FMU_STEP). */
FmuPhase fmu_phase(const FmuInstance *fmu);
/* The current time [s]. */
double fmu_time(const FmuInstance *fmu);
/* Ask the importer to stop (fmi2Terminated status; FMI 3.0 terminateSimulation). */
void fmu_request_termination(FmuInstance *fmu);

/* "cannot set <name> after initialization" when `fmu` is stepping, else FMU_OK. */
FmuStatus fmu_fixed(FmuInstance *fmu, const char *name);

#endif
