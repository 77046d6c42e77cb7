/* scara_path.h: Cartesian reference paths r(gamma) and their derivatives.
 *
 * A path is a plain struct set up by one of the scara_path_init_* functions; it holds no
 * pointers, so it may be copied. Every path is defined for all finite gamma: [0, gamma_f]
 * is the path, outside it the formulas continue smoothly (splines by their end polynomials).
 * Coordinates are [x, y, z] in m; planar paths have z constant.
 */
#ifndef SCARA_PATH_H
#define SCARA_PATH_H

#include "scara_config.h"
#include "scara_status.h"

/* Derivative orders returned by scara_path_eval: r, r', r'', r''', r''''. */
#define SCARA_PATH_ORDERS 5

typedef enum
{
    SCARA_PATH_SPIRAL = 0, /* thesis eq. 5.8: r = [rho sin g, 0.5 rho cos g], rho = 0.4 - 0.1 g cos g */
    SCARA_PATH_LINE = 1,   /* gamma = arc length */
    SCARA_PATH_ARC = 2,    /* gamma = arc length, horizontal circle */
    SCARA_PATH_SPLINE = 3  /* natural quintic spline, chord-length knots (lib/core/README.md) */
} scara_path_kind_t;

typedef struct
{
    scara_path_kind_t kind;
    scara_real_t gamma_f; /* end of the path parameter, > 0 */
    int elbow;            /* +1: q2 > 0 ("positive"), -1: q2 < 0 */
    /* line: p0 + u gamma; arc: centre c, radius, theta0, direction sign */
    scara_real_t p0[3], u[3];
    scara_real_t centre[3], radius, theta0, sense;
    /* spline: knots t[0..n-1] and per segment and coordinate the coefficients of
     * sum_k coef[seg][axis][k] (gamma - t[seg])^k */
    unsigned n_points;
    scara_real_t knots[SCARA_SPLINE_MAX_POINTS];
    scara_real_t coef[SCARA_SPLINE_MAX_POINTS - 1][3][6];
} scara_path_t;

/* The thesis spiral for gamma in [0, gamma_f]. SCARA_E_ARG if gamma_f <= 0 or not finite or
 * elbow is not +1/-1. */
scara_status_t scara_path_init_spiral(scara_path_t *path, scara_real_t gamma_f, int elbow);

/* Straight line p0 -> p1 (3-D points). SCARA_E_PATH if the points coincide. */
scara_status_t scara_path_init_line(scara_path_t *path, const scara_real_t p0[3], const scara_real_t p1[3],
                                    int elbow);

/* Horizontal arc about centre (3-D; z is the arc's height) from angle theta0 to theta1 (rad,
 * either direction). SCARA_E_PATH if radius <= 0 or theta0 == theta1. */
scara_status_t scara_path_init_arc(scara_path_t *path, const scara_real_t centre[3], scara_real_t radius,
                                   scara_real_t theta0, scara_real_t theta1, int elbow);

/* Natural quintic spline through n_points 3-D points, points[3 i + axis] (3 <= n_points <=
 * SCARA_SPLINE_MAX_POINTS). SCARA_E_CAPACITY above the maximum, SCARA_E_PATH for fewer than
 * 3 points or coincident consecutive points. Cost: O(n_points), stack O(SCARA_SPLINE_MAX_POINTS). */
scara_status_t scara_path_init_spline(scara_path_t *path, const scara_real_t points[], unsigned n_points,
                                      int elbow);

/* r and its derivatives with respect to gamma: r[k][axis] = d^k r_axis / d gamma^k,
 * k = 0..4. Cannot fail for an initialised path and finite gamma. */
void scara_path_eval(const scara_path_t *path, scara_real_t gamma, scara_real_t r[SCARA_PATH_ORDERS][3]);

#endif /* SCARA_PATH_H */
