/* support.h: fixtures, tolerances and helpers shared by the Unity suites of lib/core.
 *
 * The suites build twice: double (host) and float (-DSCARA_USE_FLOAT, the MCU's precision).
 * Every tolerance is named here with the reason for its size in each precision.
 */
#ifndef SUPPORT_H
#define SUPPORT_H

#include <stdint.h>

#include "scara_eval.h"
#include "scara_path.h"
#include "scara_robot.h"

#ifdef SCARA_USE_FLOAT
/* Central differences in float: step 2e-2 balances truncation (h^2 f'''/6 ~ 1e-4) against
 * rounding (eps |f| / h ~ 1e-5); relative to the scale of the quantity. */
#define TEST_FD_STEP       2e-2
#define TEST_FD_TOL        2e-2
/* Paths are polynomials and trigonometric terms evaluated with few roundings: a smaller step
 * keeps the truncation error at the spline knots (where r'''' has a kink) below tolerance. */
#define TEST_FD_STEP_PATH  3e-3
#define TEST_FD_STEP_SHARP 3e-4 /* balances rounding (1e-7 |tau| / h) and truncation (h^2 1e5 / 6) */
/* Closed-form identities (FK of IK, skew symmetry, U = R I + L dI + Kb N qd): a few
 * hundred float ulps of the largest term. */
#define TEST_IDENTITY_TOL  5e-5
/* Agreement with the independent golden samples (computed in double). */
#define TEST_GOLDEN_TOL    2e-4
#else
/* Central differences in double: step 1e-5 gives truncation ~1e-10 and rounding ~1e-11. */
#define TEST_FD_STEP       1e-5
#define TEST_FD_TOL        1e-6
#define TEST_FD_STEP_PATH  1e-5
/* Friction smoothed by tanh(qd / 0.02) has f''' ~ fs / eps^3 ~ 1e5 at a velocity reversal:
 * a smaller step keeps the truncation error h^2 f''' / 6 below 1e-7. */
#define TEST_FD_STEP_SHARP 1e-6
#define TEST_IDENTITY_TOL  1e-12
/* The golden samples promise agreement to ~1e-9 relative. */
#define TEST_GOLDEN_TOL    1e-9
#endif

/* The thesis arm and motors of model.md sec. 8 (thesis_spiral), set up without the task reader
 * so that the float build needs no cJSON. */
void fixture_thesis_robot(scara_robot_t *robot, scara_motor_t motors[SCARA_MAX_JOINTS]);
/* The thesis's RRP arm (Table 3.2: 1 kg links, 1 m lengths) with coulomb contact. */
void fixture_rrp_robot(scara_robot_t *robot, scara_motor_t motors[SCARA_MAX_JOINTS]);

/* One path of each kind inside the thesis arm's workspace (index 0..3: spiral, line, arc,
 * spline); for the RRP arm (l1 = l2 = 1) scaled by 3 and with z varying where the kind allows. */
#define FIXTURE_N_PATHS 4
void fixture_path(int index, int rrp, scara_path_t *path);

/* Deterministic uniform numbers in [lo, hi). */
typedef struct
{
    uint64_t state;
} test_rng_t;
double test_rng_uniform(test_rng_t *rng, double lo, double hi);

/* |a - b| <= tol * max(|a|, |b|, scale): relative, with an absolute floor for values that are
 * near zero because of cancellation. */
int test_close(double a, double b, double tol, double scale);

#endif /* SUPPORT_H */
