/* scara_config.h: compile-time sizes and the one real type of the model library.
 *
 * Override any default with -D, or put the overrides in a header named by
 * SCARA_CONFIG_HEADER. Build with -DSCARA_USE_FLOAT for single precision (the MCU build);
 * the default is double (host tools, planner, tests).
 */
#ifndef SCARA_CONFIG_H
#define SCARA_CONFIG_H

#ifdef SCARA_CONFIG_HEADER
#include SCARA_CONFIG_HEADER
#endif

#include <math.h>
#include <stddef.h>

/* Maximum joint count of any robot model (scara_rrp has 3). */
#ifndef SCARA_MAX_JOINTS
#define SCARA_MAX_JOINTS 3
#endif
#if SCARA_MAX_JOINTS != 3
#error "SCARA_MAX_JOINTS must be 3: the per-joint arrays of scara_rrp need it"
#endif

/* Maximum number of interpolation points of a spline path. */
#ifndef SCARA_SPLINE_MAX_POINTS
#define SCARA_SPLINE_MAX_POINTS 32
#endif
#if SCARA_SPLINE_MAX_POINTS < 3 || SCARA_SPLINE_MAX_POINTS > 1024
#error "SCARA_SPLINE_MAX_POINTS must be in 3..1024"
#endif

/* Samples of the joint-1 unwrapping table along a path (scara_jpath_t). q1 may turn by at
 * most SCARA_JPATH_MAX_STEP between neighbouring samples, so 256 samples allow paths whose
 * joint 1 turns up to 64 pi. */
#ifndef SCARA_JPATH_SCAN
#define SCARA_JPATH_SCAN 256
#endif
#if SCARA_JPATH_SCAN < 16
#error "SCARA_JPATH_SCAN must be at least 16"
#endif

#ifdef SCARA_USE_FLOAT
typedef float scara_real_t;
#define SCARA_R(x)  (x##f)
#define SCARA_SIN   sinf
#define SCARA_COS   cosf
#define SCARA_SQRT  sqrtf
#define SCARA_ATAN2 atan2f
#define SCARA_TANH  tanhf
#define SCARA_FABS  fabsf
#define SCARA_FLOOR floorf
#define SCARA_EPS   SCARA_R(1.1920929e-7)
#else
typedef double scara_real_t;
#define SCARA_R(x)  (x)
#define SCARA_SIN   sin
#define SCARA_COS   cos
#define SCARA_SQRT  sqrt
#define SCARA_ATAN2 atan2
#define SCARA_TANH  tanh
#define SCARA_FABS  fabs
#define SCARA_FLOOR floor
#define SCARA_EPS   SCARA_R(2.220446049250313e-16)
#endif

#define SCARA_PI SCARA_R(3.14159265358979323846)

/* tanh(x), without the call where it is +-1 to the last bit: fdlibm, glibc and newlib return
 * exactly +-1 for |x| >= 22 (tanh(22) = 1 - 1.6e-19, far below half an ulp of 1 in double and
 * in float), and so does this; NaN and everything below goes to SCARA_TANH. The friction's
 * smoothing makes |qd / eps_v| > 22 on most of a motion (thesis_spiral: three tanh in four). */
static inline scara_real_t scara_tanh(scara_real_t x)
{
    return x >= SCARA_R(22.0) ? SCARA_R(1.0) : (x <= SCARA_R(-22.0) ? SCARA_R(-1.0) : SCARA_TANH(x));
}

/* "No limit": a limit field holding this value is not enforced. */
#define SCARA_NO_LIMIT ((scara_real_t)INFINITY)

#endif /* SCARA_CONFIG_H */
