/* scara_status.h: the one status enum of the scara-mtp C libraries.
 *
 * Zero is success, negative values are failures. Functions that cannot fail return void.
 * The same enum serves the model core, the table format, the task reader, the planner and
 * the simulator, so a status can travel up unchanged and be printed once.
 */
#ifndef SCARA_STATUS_H
#define SCARA_STATUS_H

typedef enum
{
    SCARA_OK = 0,
    SCARA_E_ARG = -1,            /* invalid argument: NULL, out of range, wrong joint count */
    SCARA_E_NONFINITE = -2,      /* NaN or infinity where a finite number is required */
    SCARA_E_UNREACHABLE = -3,    /* point outside the workspace annulus (|c2| > 1) */
    SCARA_E_SINGULAR = -4,       /* near-singular: |sin q2| < SCARA_KIN_SINGULAR_TOL */
    SCARA_E_CAPACITY = -5,       /* a compile-time maximum would be exceeded */
    SCARA_E_PATH = -6,           /* path not usable (degenerate geometry, too fast-turning) */
    SCARA_E_FORMAT = -7,         /* malformed data (bad magic, bad field, bad JSON) */
    SCARA_E_VERSION = -8,        /* unsupported format version */
    SCARA_E_TRUNCATED = -9,      /* data shorter than its header says */
    SCARA_E_CRC = -10,           /* checksum mismatch */
    SCARA_E_RANGE = -11,         /* value does not fit the encoding (e.g. table quantisation) */
    SCARA_E_IO = -12,            /* host tools only: file could not be read or written */
    SCARA_E_INFEASIBLE = -13,    /* no motion can satisfy the limits */
    SCARA_E_NOT_CONVERGED = -14, /* optimiser or integrator failed to reach its target */
    SCARA_E_INTERNAL = -15,      /* an external library failed unexpectedly */
    SCARA_STATUS_LAST = -16      /* sentinel, not a status */
} scara_status_t;

/* Short English description of a status, never NULL (unknown values give "unknown status"). */
const char *scara_status_str(scara_status_t status);

#endif /* SCARA_STATUS_H */
