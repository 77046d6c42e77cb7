/* scara_proj.h: the model projected on a fixed path (path-projected coefficients).
 *
 * While a path is fixed, q(gamma), its gamma-derivatives, M(q), the Coriolis and gravity
 * terms are functions of gamma alone. Projected on the path (model.md sec. 1-5; ' = d/dgamma,
 * gd, gdd, gddd the time derivatives of gamma):
 *
 *   qd   = q' gd,   qdd = q' gdd + q'' gd^2,   qddd = q' gddd + 3 q'' gd gdd + q''' gd^3
 *   tau  = a gdd + b gd^2 + g + tau_f(qd) + P e gd / S
 *   tau_dot = a gddd + (a' + 2 b) gd gdd + b' gd^3 + tau_f_dot(qd, qdd)
 *           + P (e' gd^2 / S + e (eps_t^2 gdd - s' gd^4 / 2) / S^3)
 *
 * with a = M q', b = M q'' + c(q, q'), g = G, and for the tip contact (planar joints)
 * u = J q' (the tip's r'), e = J^T u, s = |u|^2, S = sqrt(s gd^2 + eps_t^2), P = mu f_n
 * (coulomb; the viscous model has P e gd and P (e' gd^2 + e gdd) instead). The motor turns
 * tau into I, dI and U as in scara_motor.h. These are the formulas of scara_eval rearranged:
 * the same physics, joint friction, contact and scara_rrp's gravity included; tested against
 * scara_eval_sample and finite differences.
 *
 * Tabulate the coefficients once per gamma (scara_proj_point, about the cost of one
 * scara_eval_sample); each evaluation at that gamma then costs tens of flops plus the friction
 * tanh, with exact partials. Caller-owned memory, no heap, no state: thread safe on distinct
 * outputs. scara_proj_point_t is 52 reals (416 bytes in double).
 */
#ifndef SCARA_PROJ_H
#define SCARA_PROJ_H

#include "scara_config.h"
#include "scara_eval.h"
#include "scara_kin.h"
#include "scara_robot.h"
#include "scara_status.h"

/* The coefficients at one gamma; [k] is the k-th gamma-derivative. */
typedef struct
{
    scara_real_t gamma;
    scara_real_t r[2][3];                /* tip r and r' */
    scara_real_t q[5][SCARA_MAX_JOINTS]; /* q .. q'''' */
    scara_real_t a[3][SCARA_MAX_JOINTS]; /* a = M q' and two derivatives */
    scara_real_t b[3][SCARA_MAX_JOINTS]; /* b = M q'' + c(q, q') and two derivatives */
    scara_real_t g[SCARA_MAX_JOINTS];    /* gravity G (constant along the path) */
    scara_real_t e[3][2];                /* contact: e = J^T J q' (joints 1, 2) and two derivatives */
    scara_real_t s[3];                   /* contact: s = |J q'|^2 and two derivatives */
} scara_proj_point_t;

/* The per-plan constants: friction, contact and motors, combined once. */
typedef struct
{
    unsigned n_joints;
    scara_contact_model_t contact;
    scara_real_t p;      /* mu f_n */
    scara_real_t eps_t2; /* eps_t^2 */
    scara_real_t inv_eps_v;
    scara_real_t fv[SCARA_MAX_JOINTS], fs[SCARA_MAX_JOINTS];
    scara_real_t k[SCARA_MAX_JOINTS];   /* 1 / (N Kt): current per unit torque */
    scara_real_t r[SCARA_MAX_JOINTS];   /* R */
    scara_real_t l[SCARA_MAX_JOINTS];   /* L */
    scara_real_t kbn[SCARA_MAX_JOINTS]; /* Kb N */
} scara_proj_model_t;

/* The constants of a robot and its motors (motors has robot->n_joints entries). Cannot fail
 * for a valid robot. */
void scara_proj_model(const scara_robot_t *robot, const scara_motor_t motors[], scara_proj_model_t *model);

/* The coefficients from joint-space geometry computed by scara_jpath_eval at gamma. */
void scara_proj_from_geom(const scara_robot_t *robot, const scara_jgeom_t *geom, scara_real_t gamma,
                          scara_proj_point_t *pt);

/* The coefficients at n gammas (pts has n entries). Statuses: those of scara_jpath_eval for
 * the first point that fails (*fail_index, if not NULL, receives its index; the points before
 * it are filled), SCARA_E_ARG for NULL pointers. */
scara_status_t scara_proj_points(const scara_jpath_t *jpath, const scara_real_t gamma[], unsigned n,
                                 scara_proj_point_t pts[], unsigned *fail_index);

/* The same for evaluations without partials (scara_proj_eval with grad NULL): every field
 * those read is computed exactly as scara_proj_points computes it, bit for bit; the second
 * gamma-derivatives of a, b, e and s, which only the partials read, are NaN (so that partials
 * from such a point are NaN, never silently wrong). Most of either's cost is scara_jpath_eval:
 * this one saves about a sixth (callgrind, thesis_spiral, the calls of one point with n = 1: 1666
 * instructions a point, 2007; `valgrind --tool=callgrind build/bin/scara-plan
 * tools/tasks/thesis_spiral.json -o OUT -q`, callgrind_annotate --inclusive=yes). */
scara_status_t scara_proj_points_values(const scara_jpath_t *jpath, const scara_real_t gamma[], unsigned n,
                                        scara_proj_point_t pts[], unsigned *fail_index);

/* Every constrained quantity at (pt->gamma, gd, gdd, gddd), as scara_eval_sample gives it, and
 * (grad not NULL) its partials d/d(gamma, gamma_d, gamma_dd, gamma_ddd) in the layout of
 * scara_sample_grad_t. Cannot fail; non-finite input gives non-finite output. */
void scara_proj_eval(const scara_proj_model_t *model, const scara_proj_point_t *pt, scara_real_t gd,
                     scara_real_t gdd, scara_real_t gddd, scara_sample_t *out, scara_sample_grad_t *grad);

/* scara_proj_points_values at one gamma, then scara_proj_eval without partials there: out bit
 * for bit what the two give, without the table point between them (a check that visits every
 * gamma once: thesis_spiral's dense check, 1985 instructions a point against 2088 for the two
 * calls, measured as above). Statuses: those of scara_jpath_eval, SCARA_E_ARG for NULL
 * pointers. */
scara_status_t scara_proj_sample_values(const scara_jpath_t *jpath, const scara_proj_model_t *model,
                                        scara_real_t gamma, scara_real_t gd, scara_real_t gdd,
                                        scara_real_t gddd, scara_sample_t *out);

/* scara_proj_eval without partials at two accelerations of one speed: out0 at (gd, gdd0, gddd),
 * out1 at (gd, gdd1, gddd), each bit for bit what scara_proj_eval gives there, with what the two
 * share (the friction's tanh, the contact's square root) computed once. (The phase-plane start
 * takes every limit's slope in gamma_dd from such a pair.) */
void scara_proj_eval_pair(const scara_proj_model_t *model, const scara_proj_point_t *pt, scara_real_t gd,
                          scara_real_t gdd0, scara_real_t gdd1, scara_real_t gddd, scara_sample_t *out0,
                          scara_sample_t *out1);

#endif /* SCARA_PROJ_H */
