/* plan_internal.h (private to lib/plan): the planner's working state and the functions its
 * files share. The public contract is scara_plan.h; nothing here is installed.
 *
 *   plan_bspline.c   B-spline spans, basis functions, knot insertion
 *   plan_profile.c   the two profile forms: P7, the phase map, time tables, evaluation
 *   plan_limits.c    limit kinds, bounds, values
 *   plan_problem.c   the NLP SLSQP sees: evaluation, constraints, objective, screening
 *   plan_setup.c     settings, path analysis, static feasibility, grids, knots, start shape
 *   plan_check.c     the dense check, the table, the held-table check
 *   plan_phase.c     the phase-plane start of the auto method
 *   plan_path.c      the path analysis and the static check (public, shared with the CLIs)
 *   plan_gap.c       the gap to the K -> infinity extrapolation
 *   plan_solve.c     SLSQP rounds and scara_plan_solve
 *   plan_polish.c    the end polish: SLSQP over v's first and last coefficients alone
 *   plan_warm.c      the move to a finer basis where no joint has a jerk limit
 *   plan_refine.c    the refine at finer knots where one has: a convex step by barrier Newton
 *   plan_fmt.c       numbers as text for the output files
 */
#ifndef PLAN_INTERNAL_H
#define PLAN_INTERNAL_H

#include <math.h>
#include <nlopt.h>
#include <stddef.h>
#include <stdint.h>

#include "scara_plan.h"
#include "scara_proj.h"

#define PLAN_MAX_P           21u /* highest B-spline degree (thesis degree up to 20) */
#define PLAN_ORDERS          4u  /* gamma and three derivatives */
#define PLAN_AUTO_DEGREE     5u
#define PLAN_BINDING         0.99 /* a limit "binds" where |value| >= 99 % of it */
#define PLAN_V_MIN           1e-6 /* phase: lower bound of v's coefficients (v > 0 on [0, 1]) */
#define PLAN_SELECT_FRACTION 0.6  /* a block enters a solve when its value reaches 60 % of the limit */
#ifndef PLAN_BLOCKS_PER_COEF
#define PLAN_BLOCKS_PER_COEF 2u /* auto: constraint blocks per coefficient (the largest value of each) */
#endif
/* phase form: the knots. Graded towards both ends, density 1 + h / (d + h0) with d the
 * distance to the nearer end and h the uniform spacing (the motion starts and stops within a
 * few ms, a few hundredths of xi, where the current's ramp, the C3 start and the held table's
 * first and last periods are); where something bounds the acceleration, also denser where
 * the fastest second-order motion bends (where the limit that decides switches: the spline
 * rounds those corners, at a cost of order h^2 each). */
#define PLAN_KNOT_END_H0      0.25 /* h0 / h */
#define PLAN_KNOT_BASE_MASS   1.17 /* integral of the graded density for K = 60 (1 + 2 h ln(1 / (2 h0))) */
#define PLAN_KNOT_BEND_SHARE  0.5  /* share of the knots that go to the bends */
/* where something bounds the acceleration and no joint has a jerk limit: h0 / h of the bend
 * knots, and the distance from either end (in knot intervals) within which the bend monitor is
 * not used. Measured at headroom 0 on the distinct non-jerk tasks (lib/plan/README.md, "Knots
 * and grids"): cut 0.75 .. 2 with h0 / h 0.1 .. 0.25 moved thesis_spiral by -0.17 .. -0.33 %,
 * but 1.5 and 2 cost arc, line and line_with_gamma_f up to +0.7 % (a coarse first interval:
 * repair passes of +3 %), 0.5 cost q_max_only +48 %, h0 / h 0.13 left thesis_spiral at
 * 2.84853 s. With a jerk limit, cut 2 or 3 cost thesis_rrp, rrp_base_params_ia,
 * rrp_spline_2d_points and rrp_arc_2d_points_mean_z0 +6 .. +47 % (cut 1: -0.3 .. +0.3 %), so
 * those tasks keep h0 = PLAN_KNOT_END_H0 and no cut. */
#define PLAN_KNOT_BEND_H0     0.1
#define PLAN_KNOT_END_CUT     1.0
#define PLAN_TOPP_KNOT_POINTS 1200u /* points of the second-order motion the bends are found on */
/* Automatic coefficient count (settings.control_points_fixed = 0): where the knots of
 * control_points coefficients are predicted to lose more than PLAN_COEF_LOSS of the interior's
 * time (plan_topp_knots' loss, xi in [PLAN_COEF_LOSS_END, 1 - PLAN_COEF_LOSS_END]), the plan
 * uses 4/3 of them, or 5/3 if 4/3 still loses more (README.md, round 6: the threshold sits
 * between all_joint_limits, 0.47 % at headroom 0, and thesis_spiral_torque, 0.41 % at its own
 * headroom, whose plan at K = 80 costs 2.7x the instructions) */
#define PLAN_COEF_LOSS        0.0044
#define PLAN_COEF_LOSS_END    0.1
/* the blocks within this share of xi of either end are constrained from the first run on: the
 * start is least like the optimum there */
#define PLAN_END_SELECT       0.03
/* SLSQP: its own stopping tests (relative change of x and of the objective) */
#define PLAN_XTOL             1e-5
#define PLAN_FTOL             1e-6
/* a run that stops within this many evaluations is run once more from its best (early on,
 * SLSQP's test stops it when one shortened step gains little) */
#define PLAN_MIN_EVALS        45u
/* repair: lowering v locally, at most this many sweeps, each reduction spread over this many
 * coefficients on either side (fading) and at most halving v per sweep */
#define PLAN_REPAIR_SWEEPS    12u
#define PLAN_REPAIR_SPREAD    3
/* a pass whose candidate the repair lowered by more than this share of tf is followed by
 * another pass, from the best so far (time form: by more than PLAN_RESTART, again from this
 * pass's start) */
#define PLAN_PASS_TOL         1e-3
#define PLAN_RESTART          0.05
/* a first run whose iterate exceeds a limit the run does not see by this factor is stopped
 * there (plan_mark_runaway) and the pass starts again with what it ran into, instead of
 * spending a whole run on an optimum the repair would then lower by more than PLAN_RESTART;
 * only where every limit is of first or second order (see solve_round) */
#define PLAN_RUNAWAY          1.2
/* ... at most this many times (each stop comes within a few evaluations; measured on
 * thesis_spiral_torque: 1 stop, 138 -> 79 evaluations without headroom; with the task's
 * headroom 3 stops, 223 -> 187, where 1 stop made it 265) */
#define PLAN_RUNAWAY_STOPS    3u
/* after a failed check, a repair that costs at most this share of tf is taken instead of a
 * new solve */
#define PLAN_REPAIR_ACCEPT    2e-3
/* phase form: SLSQP starts its quasi-Newton matrix at the identity; with tf of a few seconds
 * and gradients of order tf / K per coefficient its first steps would be K times too short, so
 * its objective is tf scaled to this at each run's start */
#define PLAN_F_SCALE          100.0
#define PLAN_WJ               (3u + PLAN_ORDERS * 3u)
#define PLAN_GV               (3u + PLAN_ORDERS)

/* ---- B-splines (plan_bspline.c) ---- */

unsigned plan_find_span(unsigned n_coef, unsigned p, const double *knots, double s);
/* ders[k][j] = d^k N_{span-p+j} / ds^k, k < PLAN_ORDERS (The NURBS Book, A2.3). */
void plan_basis_ders(unsigned span, unsigned p, const double *knots, double s,
                     double ders[PLAN_ORDERS][PLAN_MAX_P + 1]);
/* The same for k < 3 (ders[3] is left as it was): the bits plan_basis_ders gives those. */
void plan_basis_ders3(unsigned span, unsigned p, const double *knots, double s,
                      double ders[PLAN_ORDERS][PLAN_MAX_P + 1]);
/* Values only (A2.2). */
void plan_basis_vals(unsigned span, unsigned p, const double *knots, double s, double n[PLAN_MAX_P + 1]);
/* Insert knot u (strictly inside (0, 1)) once, Boehm's algorithm (The NURBS Book, A5.1): *n_coef
 * grows by one; knots (n_coef + p + 1 values) and coef (n_coef values) need room for one more;
 * the spline represented is the same (each new coefficient a convex combination of two old). */
void plan_insert_knot(unsigned *n_coef, unsigned p, double *knots, double *coef, double u);
/* Solve h x = b by Cholesky, h symmetric positive definite, n x n row-major, zero outside the
 * band of half width bw (a B-spline Gram matrix: coefficients more than p apart share no sample;
 * a Hessian of rows that each span a few coefficients). The lower triangle is factored in place
 * within the band (the factor keeps the band: its entries outside are exactly 0, so the band
 * alone gives the same sums in the same order), x overwrites b. 0 if h is not positive definite. */
int plan_band_solve(unsigned n, unsigned bw, double *h, double *b);

/* ---- profiles (plan_profile.c) ---- */

/* (plan_fmax, plan_fmin, plan_p7, plan_phase_x and plan_w_from_v are defined here, inline: they
 * run at every point of every grid and check, from several files, and a call cost as much as
 * their arithmetic.) */
/* fmax and fmin: the larger (smaller) number, the number when the other is NaN; of +0 and -0 the
 * second, as glibc's x86-64 fmax and fmin return (other libraries may differ there; no caller
 * compares zeros of both signs). */
static inline double plan_fmax(double a, double b)
{
    return a > b ? a : (b == b ? b : a);
}

static inline double plan_fmin(double a, double b)
{
    return a < b ? a : (b == b ? b : a);
}

/* The 7th-order smoothstep P7 and its derivatives: P7' = P7'' = P7''' = 0 at both ends, which
 * is what makes gamma_d, gamma_dd, gamma_ddd vanish at rest whatever w is. */
static inline void plan_p7(double xi, double out[4])
{
    double x2 = xi * xi, x3 = x2 * xi;
    out[0] = x2 * x2 * (35.0 - 84.0 * xi + 70.0 * x2 - 20.0 * x3);
    out[1] = 140.0 * x3 * (1.0 - xi) * (1.0 - xi) * (1.0 - xi);
    out[2] = 420.0 * x2 - 1680.0 * x3 + 2100.0 * x2 * x2 - 840.0 * x2 * x3;
    out[3] = 840.0 * xi - 5040.0 * x2 + 8400.0 * x3 - 4200.0 * x2 * x2;
}

/* Phase form: (gamma, gamma_d, gamma_dd, gamma_ddd) from P7 at xi and xi_dot = w, with w' and
 * w'' its xi-derivatives; d[k][i] = d x_k / d(w, w', w'')_i. */
static inline void plan_phase_x(double gamma_f, const double p[4], double w, double w1, double w2,
                                double x[4], double d[4][3])
{
    x[0] = gamma_f * p[0];
    x[1] = gamma_f * p[1] * w;
    x[2] = gamma_f * (p[2] * w * w + p[1] * w * w1);
    x[3] = gamma_f * (p[3] * w * w * w + 3.0 * p[2] * w * w * w1 + p[1] * (w * w * w2 + w * w1 * w1));
    if (d != NULL)
    {
        d[0][0] = d[0][1] = d[0][2] = 0.0;
        d[1][0] = gamma_f * p[1];
        d[1][1] = d[1][2] = 0.0;
        d[2][0] = gamma_f * (2.0 * p[2] * w + p[1] * w1);
        d[2][1] = gamma_f * p[1] * w;
        d[2][2] = 0.0;
        d[3][0] = gamma_f * (3.0 * p[3] * w * w + 6.0 * p[2] * w * w1 + p[1] * (2.0 * w * w2 + w1 * w1));
        d[3][1] = gamma_f * (3.0 * p[2] * w * w + 2.0 * p[1] * w * w1);
        d[3][2] = gamma_f * p[1] * w * w;
    }
}
/* w, w', w'' of a phase profile at xi; w alone. */
void plan_profile_w(const scara_profile_t *prof, double xi, double w[3]);
double plan_profile_w0(const scara_profile_t *prof, double xi);
/* Fill t_sub / xi_sub and tf of a phase profile. */
void plan_phase_times(scara_profile_t *prof);
/* Evaluation at increasing times (the table's): each from the last, as scara_profile_eval. */
typedef struct
{
    const scara_profile_t *prof;
    unsigned lo;
    double t_prev, xi_prev, w_prev;
    double *pp; /* phase: v on each nonzero knot interval in Taylor form (NULL: stateless) */
} plan_cursor_t;
void plan_cursor_init(plan_cursor_t *c, const scara_profile_t *prof);
void plan_cursor_eval(plan_cursor_t *c, double t, double x[4]);
void plan_cursor_free(plan_cursor_t *c);
/* w, w', w'' at xi (phase form), as plan_profile_w; increasing xi walk forward. */
void plan_cursor_w(plan_cursor_t *c, double xi, double w[3]);
/* The B-spline (degree p, n_coef coefficients) on each nonzero knot interval in Taylor form
 * about its left end: pp[q (p + 1) + k] = v^(k)(a_q) / k! (pp holds n_coef (p + 1)). */
void plan_pp_form(unsigned n_coef, unsigned p, const double *knots, const double *coef, double *pp);

/* ---- limits (plan_limits.c) ---- */

/* bound and centre of each limit (bound = SCARA_NO_LIMIT when not enforced) */
typedef struct
{
    double bound[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    double centre[SCARA_MAX_JOINTS];
} plan_limits_t;

void plan_problem_limits(const scara_plan_problem_t *pr, plan_limits_t *lim);
/* The value a limit applies to, centred so that the limit reads |v| <= bound. */
double plan_limit_value(const scara_sample_t *smp, scara_limit_kind_t kind, unsigned j, double centre);
const scara_real_t *plan_limit_grad(const scara_sample_grad_t *g, scara_limit_kind_t kind, unsigned j);

/* ---- the problem (plan_problem.c) ---- */

/* A constrained quantity of one joint: a limit kind, or (hold set, kind SCARA_LIM_DI) the current
 * rate as a drive playing the table at table_dt makes it: the voltage is held over each period
 * at its mean, so where a period starts at t the rate is dI(t) + (mean of U over [t, t + T] -
 * U(t)) / L, and where one ends at t, the same with [t - T, t] (the current follows the plan
 * at the period boundaries to first order). The phase form bounds both at every grid point (a
 * boundary may fall anywhere), U linear in time between the points; the held-table check then
 * judges the table itself. */
typedef struct
{
    scara_limit_kind_t kind;
    unsigned joint;
    int hold;
} plan_group_t;

/* dI's bound times factor on [xi0, xi1] (where the held table needs a lower smooth dI). */
#define PLAN_MAX_CAPS 128u
typedef struct
{
    unsigned joint;
    double xi0, xi1, factor;
} plan_cap_t; /* |v| <= bound for one limit of one joint */

#define PLAN_MAX_GROUPS ((SCARA_LIM_COUNT + 1) * SCARA_MAX_JOINTS)

/* A grid's points and basis (plan_set_grid keeps the task grid's while a coarser one is used). */
typedef struct
{
    unsigned grid, knot_gen;
    double *xi, *ders, *weight;
    unsigned *span;
    double (*pv)[4];
} plan_grid_keep_t;

typedef struct
{
    const scara_plan_problem_t *pr;
    const scara_plan_settings_t *opts;
    scara_plan_result_t *res;
    scara_jpath_t jpath;
    plan_limits_t lim;
    double tighten[SCARA_LIM_COUNT][SCARA_MAX_JOINTS]; /* effective bound = bound * tighten */
    /* basis */
    unsigned p, n_coef, n_free;
    unsigned lo; /* coefficients fixed at the start: 1 (auto) or min_power (thesis) */
    unsigned hi; /* coefficients fixed at the end: 0 (auto) or 4 (thesis) */
    int bounded; /* some limit bounds the acceleration (not joint speeds and ranges alone) */
    int phase;   /* auto: xi_dot = sqrt(v(xi)) / (z t_scale), gamma = gamma_f P7(xi); thesis: gamma(t / tf) */
    double (*pv)[4]; /* phase: P7 and its three derivatives at every grid point */
    double knots[SCARA_PLAN_MAX_KNOTS];
    double coef[SCARA_PLAN_MAX_COEF]; /* current coefficients in units of gamma_f */
    double gamma_f, t_scale;
    double z_fixed;                      /* phase: z during an SLSQP run, which sees the coefficients only */
    double *x_full;                      /* phase: the run's point with z appended (n_free + 1) */
    double x_scale[SCARA_PLAN_MAX_COEF]; /* phase: SLSQP sees coefficient i divided by this */
    double *g_full;                      /* phase: gradients with the z column, m x (n_free + 1) */
    double f_scale; /* phase: SLSQP's objective is tf * f_scale (PLAN_F_SCALE at a run's start) */
    /* grid: points xi[m], m = 0..grid (phase form: the same number in every knot interval, evenly
     * spaced within it; time form: m / grid), and their basis */
    unsigned grid, n_pts;
    double *xi;
    unsigned knot_gen; /* bumped whenever the knots move (the projected tables follow the grid) */
    unsigned grid_gen; /* knot_gen when this grid's points and basis were built */
    /* phase form: the task grid's points and basis, kept while a coarser grid is used (taken
     * back by plan_set_grid for the same knots) */
    plan_grid_keep_t grid_keep;
    unsigned *span;
    double *ders;   /* n_pts x PLAN_ORDERS x (p + 1) */
    double *weight; /* trapezoid weights for the RMS integral, sum 1 */
    /* constraint layout */
    unsigned n_groups, block, n_blocks, n_rms, n_con;
    plan_group_t groups[PLAN_MAX_GROUPS];
    unsigned rms_joint[SCARA_MAX_JOINTS];
    /* phase form: the model projected on the path at the grid's gammas (gamma = gamma_f P7(xi)
     * is fixed per grid point), one table per grid size used so far */
    scara_proj_model_t pm;
    scara_proj_point_t *proj;
    struct
    {
        unsigned grid, knot_gen;
        scara_proj_point_t *pts;
    } proj_cache[2];
    /* per-point results of the last evaluation */
    double *tm;                         /* time at each point (trapezoid on dt = tf dxi / w), s */
    double *seg;                        /* tm[m + 1] - tm[m], s */
    double *hold_a[SCARA_MAX_JOINTS];   /* held-rate groups: the rate with a period starting at m, A/s */
    double *hold_b[SCARA_MAX_JOINTS];   /* ... and with a period ending at m */
    double hold_il[SCARA_MAX_JOINTS];   /* 1 / L */
    double hold_k[SCARA_MAX_JOINTS];    /* kappa: the period-start jump's factor (2 - kappa at the end) */
    double hold_a_rl[SCARA_MAX_JOINTS]; /* R / L, 1/s */
    scara_sample_t *smp;
    scara_sample_grad_t *grad;
    /* phase form, per grid point of the last evaluation: w, w', w'' and (with partials)
     * d(gamma_d, gamma_dd, gamma_ddd rows of x) / d(v, v', v''), PLAN_WJ values each: the
     * chain rule of every constraint at that point reads them */
    double *wj;
    /* phase form, per grid point of the last evaluation with partials: d(x_k) / d(coefficient
     * first + j) = sum_i wj[3 + 3 k + i] N_j^(i), PLAN_ORDERS x (p + 1) values (plan_chain's inner
     * sums, the same bits, once per point instead of once per constraint that reads it; NULL:
     * not allocated, plan_chain sums them itself). Valid while cache_valid == 2. */
    double *dk;
    double (*xs)[4];
    scara_status_t eval_status;
    double eval_fail_gamma;
    int eval_keep;  /* the end polish: evaluate keeps the points whose coefficients did not move */
    int point_rows; /* the refine: plan_constraints' block peaks are the grid points' values (no parabola) */
    double *x_cached;
    int cache_valid;
    /* plan_grid_violation (phase form): w, w', w'' and the motion before the time scale at every
     * grid point (PLAN_GV values each) for the coefficients gv_coef (gv_valid): a search in z
     * alone then evaluates the model only. Freed with the grid. */
    double *gv_raw;
    double gv_coef[SCARA_PLAN_MAX_COEF];
    int gv_valid;
    unsigned evals;
    unsigned round;
    /* the iterate with the smallest tf * (1 + violation) seen in this round: SLSQP's own best
     * is only what met the constraints to its tolerance */
    double *cand;
    double cand_score;
    /* screening: the (group, block) pairs given to SLSQP, those within reach of their limit at
     * the start of a solve; all of them when select_all is set */
    unsigned *sel, n_sel, n_pairs;
    uint32_t *blk_mask;                 /* aggregated: per block, the selected groups (bit gi) */
    unsigned *sel_blk, n_sel_blk;       /* aggregated: the blocks with any group selected */
    double *di_local[SCARA_MAX_JOINTS]; /* per grid point: factor on the held rate's bound (caps) */
    unsigned n_caps;
    plan_cap_t caps[PLAN_MAX_CAPS]; /* those caps in xi (every grid applies them) */
    unsigned char *mask;            /* pairs selected so far in this solve round (they stay selected) */
    int select_all;
    /* phase form: the SLSQP run to stop when an iterate runs over a limit it does not see
     * (NULL: not watched), and whether it was stopped so */
    nlopt_opt run_opt;
    int runaway;
    unsigned pass_no; /* solve_round's pass under way (0: the first) */
    /* phase form: the predicted loss of the knots in use (plan_topp_knots; NaN or 0: none) */
    double coef_loss;
    double loss_int[SCARA_PLAN_MAX_COEF];    /* ... its share from each knot interval (sum coef_loss) */
    double loss_knots[SCARA_PLAN_MAX_KNOTS]; /* ... of these knots (plan_setup's: adapt_rounds moves them) */
    unsigned loss_n;                         /* ... for this many coefficients (0: none) */
} plan_t;

/* The phase form's speed: the B-spline is v = xi_dot^2 (before the time scale), so that
 * gamma_d^2 and gamma_dd are linear in its coefficients (gamma_d^2 = (gamma_f P7')^2 v,
 * gamma_dd = gamma_f (P7'' v + P7' v' / 2)) and the second-order limits nearly so.
 * w = sqrt(v) and its xi-derivatives from v, v', v''; jac (may be NULL) receives
 * d(w, w', w'') / d(v, v', v''). */
static inline void plan_w_from_v(const double v[3], double w[3], double jac[3][3])
{
    const double r = sqrt(v[0]), inv = 1.0 / r, inv3 = inv * inv * inv;
    w[0] = r;
    w[1] = 0.5 * v[1] * inv;
    w[2] = 0.5 * v[2] * inv - 0.25 * v[1] * v[1] * inv3;
    if (jac != NULL)
    {
        jac[0][0] = 0.5 * inv;
        jac[0][1] = jac[0][2] = 0.0;
        jac[1][0] = -0.25 * v[1] * inv3;
        jac[1][1] = 0.5 * inv;
        jac[1][2] = 0.0;
        jac[2][0] = -0.25 * v[2] * inv3 + 0.375 * v[1] * v[1] * inv3 * inv * inv;
        jac[2][1] = -0.5 * v[1] * inv3;
        jac[2][2] = 0.5 * inv;
    }
}
/* Phase form: w, w', w'' at grid point m from the current coefficients (jac as plan_w_from_v). */
void plan_phase_w(const plan_t *pb, unsigned m, double w[3], double jac[3][3]);
/* ... w alone (the same value as plan_phase_w's w[0]). */
double plan_phase_w0(const plan_t *pb, unsigned m);
/* (gamma, gamma_d, gamma_dd, gamma_ddd) at grid point m for the current coefficients and tf. */
void plan_point_x(const plan_t *pb, unsigned m, double tf, double out[4]);
/* out += w * d(quantity)/dx, from its partials g by (gamma, gamma_d, gamma_dd, gamma_ddd) at grid
 * point m (the phase form's out has the coefficients only). */
void plan_chain(const plan_t *pb, unsigned m, double tf, const scara_real_t g[4], double w, double *out);
/* ... of group g at grid point m (the held rate may be capped locally, where the held table
 * needs it). */
double plan_point_bound(const plan_t *pb, const plan_group_t *g, unsigned m);
/* The bound a limit is held to now (with the tightening of earlier rounds). */
double plan_bound(const plan_t *pb, scara_limit_kind_t kind, unsigned j);
/* The field that a limit of this kind on joint bounds, as an offset in reals into scara_sample_t
 * (joint ranges: q). */
size_t plan_sample_field(scara_limit_kind_t kind, unsigned joint);
/* Decision vector: free coefficients (in units of gamma_f), then z = tf / t_scale. */
void plan_set_coef(plan_t *pb, const double *x);
void plan_constraints(unsigned m_con, double *result, unsigned n, const double *x, double *grad, void *data);
double plan_objective(unsigned n, const double *x, double *grad, void *data);
/* tf in units of t_scale. */
double plan_motion_time(plan_t *pb, const double *x);
/* Largest violation on the current grid (values only, every block). */
double plan_grid_violation(plan_t *pb, const double *x);
/* The same from a fresh evaluation: the largest of plan_constraints with every pair selected
 * (the time form's path, and the bits the phase form's cached path must give). */
double plan_grid_violation_fresh(plan_t *pb, const double *x);
/* Per grid point of x the largest |value| / bound over the groups (not the RMS) and how it
 * scales with v there (r / v^alpha is about constant). */
void plan_point_worst(plan_t *pb, const double *x, double *r, double *alpha);
/* Add to the selection the blocks whose value at x reaches PLAN_SELECT_FRACTION of the limit. */
void plan_mark_blocks(plan_t *pb, const double *x);
/* At the point last evaluated: mark the pairs the run under way does not see whose value
 * exceeds `above` times their limit; returns how many. */
unsigned plan_mark_runaway(plan_t *pb, double above);
/* The blocks for the next solve; returns the constraint count SLSQP will see. */
unsigned plan_select_blocks(plan_t *pb, const double *x);

/* Record an SLSQP run in res->solves (x: its result, coefficients then z). */
void plan_record_run(plan_t *pb, int code, unsigned evaluations, unsigned constraints, const double *x);

/* ---- set-up (plan_setup.c) ---- */

double plan_now_s(void); /* monotonic clock, s */
double plan_cpu_s(void); /* this thread's CPU time, s (0 without the clock) */
void plan_fail(scara_plan_result_t *res, scara_status_t st, double gamma, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
scara_status_t plan_setup(plan_t *pb);
void plan_free(plan_t *pb);
/* (Re)build the constraint grid of `grid` intervals. */
scara_status_t plan_set_grid(plan_t *pb, unsigned grid);
/* The points of a grid of n intervals on knots (phase form): n_int = the nonzero knot intervals,
 * interval i holds floor((i + 1) n / n_int) - floor(i n / n_int) of them, evenly spaced; xi
 * has n + 1 entries. */
void plan_grid_xi(unsigned n_coef, unsigned p, const double *knots, unsigned n, double *xi);
/* The first grid point at or after x (binary search in pb->xi). */
unsigned plan_grid_index(const plan_t *pb, double x);
void plan_adapt_knots(plan_t *pb, double *x);
/* Inner knots (phase form) equidistributing a density rho > 0 given at n increasing samples xi
 * on [0, 1] (linear between them). */
void plan_knots_from_density(plan_t *pb, unsigned n, const double *xi, const double *rho);
/* Least-squares fit of a phase B-spline on pb->knots to (xi[k], target[k]) with weights (NULL:
 * 1): coefficients first..n_coef-1 free, the others kept from pb->coef; all n_coef in coef.
 * 0 if the fit failed (memory, or a basis function without samples). */
int plan_fit_spline(const plan_t *pb, unsigned n_samples, const double *xi, const double *target,
                    const double *weight, unsigned first, double *coef);
void plan_initial_shape(plan_t *pb);
/* Smallest z >= z_lo at which the current shape meets every limit on the grid; INFINITY if
 * even 2^24 z_lo does not. */
double plan_feasible_z(plan_t *pb, double *x, double z_lo);
/* Phase form: lower v locally (the coefficients under each point over a limit) until every
 * point of the grid meets its limits, then the smallest z (smaller or larger than x's) at which
 * the grid holds. Returns that z (in x too), INFINITY if none. */
double plan_repair(plan_t *pb, double *x);

/* ---- the phase-plane start (plan_phase.c) ---- */

/* x (free coefficients, z) from the fastest second-order motion on the current grid, fitted by
 * the phase B-spline (not yet stretched to feasibility). 0 if it cannot be had. */
int plan_phase_start(plan_t *pb, double *x, unsigned stride);
/* The knots from the fastest second-order motion on n + 1 uniform xi points: graded towards
 * the ends, and denser where that profile bends (where the limit that decides switches). 0 if
 * the path could not be evaluated (the knots are kept). loss (may be NULL; NaN if the fit
 * failed): the share of t_f those knots are predicted to lose in the interior, from that
 * motion's v fitted on them (plan_phase.c, basis_loss; "Issue 9: the coefficients and knots
 * per task (round 6)" in README.md). */
int plan_topp_knots(plan_t *pb, unsigned n, double *loss);

/* ---- the move to a finer basis (plan_warm.c) ---- */

/* The move to a finer basis after the solve rounds (scara_plan_solve, warm_finer): where no joint
 * has a jerk limit and the knots in use are predicted to lose more than PLAN_WARM_LOSS of the
 * interior's time (coef_loss; between arc, 0.150 %, the highest of the tasks without a jerk limit
 * below it, where the step gained nothing, and the thesis_spiral tasks without headroom, 0.225 %),
 * (K + 1) / 3 more knots are inserted; SLSQP moves the new coefficients and PLAN_WARM_MARGIN on
 * either side of them for at most PLAN_WARM_EVALS evaluations (plan_polish_set, ungated, in
 * c^PLAN_POLISH_POWER). The SLSQP runs of the rounds before it stop at PLAN_WARM_FTOL instead of
 * PLAN_FTOL: the warm run goes on from there, and that pays for it (thesis_spiral at its own
 * headroom: 1.223 -> 1.129 G instructions; at PLAN_FTOL 1.372 G; 1e-5: null_motor_limits without
 * headroom +0.012 % instead of -0.187 %). README.md, "Issue 9: warm starts at finer knots (round
 * 7)": on thesis_spiral_torque without headroom 8, 12, 16 evaluations gave 2.91592, 2.91475,
 * 2.91475 s (K = 80 from the start: 2.91531 s in 3.7x the instructions); margin 2, a split
 * share of 1/2, 10 or 27 more knots, c^1: no better. */
#define PLAN_WARM_LOSS   0.002
#define PLAN_WARM_FTOL   5e-6
#define PLAN_WARM_MARGIN 1u
#define PLAN_WARM_EVALS  12u
#define PLAN_WARM_SPLIT                                                                                      \
    0.125 /* a split interval's halves each keep this share of its loss (h^2 over half the width) */
/* Knots for n_new > n_coef coefficients that contain the current ones, and the current
 * coefficients (pb->coef) on them: the same v exactly (Boehm's knot insertion). One knot at a
 * time goes to the middle of the knot interval with the largest predicted loss (loss_int, of
 * the interior only, spread evenly over each of loss_knots' intervals where the knots have moved
 * since), whose halves then keep PLAN_WARM_SPLIT of it each. 0 where no interval
 * is predicted to lose anything; pb is left as it was. */
int plan_warm_knots(plan_t *pb, unsigned n_new, double *knots, double *coef);
/* Make (knots, coef) of n_new coefficients pb's basis: x (free coefficients, then z, which is
 * kept; room for n_new + 1) receives the coefficients; the per-point caches are dropped and the
 * knot generation bumped. The caller rebuilds the grid. */
scara_status_t plan_warm_basis(plan_t *pb, unsigned n_new, const double *knots, const double *coef,
                               double *x);
/* The basis a move to finer knots changes (the warm start, the refine), kept to be put back. */
typedef struct
{
    unsigned n_coef, knot_gen;
    double knots[SCARA_PLAN_MAX_KNOTS];
} plan_basis_keep_t;
void plan_basis_keep(const plan_t *pb, plan_basis_keep_t *keep);
/* The kept basis back: count, knots and generation (its projected tables are cached by it), the
 * per-point caches dropped. The grid and the coefficients are the caller's. */
void plan_basis_back(plan_t *pb, const plan_basis_keep_t *keep);
/* *a grown to n doubles, its values kept; 1 if it was, 0 (and *a as it was) if not. */
int plan_grow(double **a, unsigned n);

/* in[i] (n_new entries) = 1 where coefficient i of knots has no counterpart in old_knots (its
 * support's knots are not the knots of an old coefficient), and within margin of one. */
void plan_warm_changed(unsigned p, unsigned n_old, const double *old_knots, unsigned n_new,
                       const double *knots, unsigned margin, unsigned char *in);

/* ---- the end polish (plan_polish.c) ---- */

/* the polish's own stopping tests; its size and length (round 5: 4 .. 14 coefficients at each
 * end, 20 .. 60 evaluations, 10 and 30 the best balance of gain and evaluations; round 6,
 * lib/plan/README.md "Issue 9: the end polish (round 6)": 6, 8, 10 coefficients at 5 .. 10
 * evaluations, 8 and 8 the largest gain over the shipped and corpus tasks at which thesis_spiral's
 * default plan costs no more instructions than without the polish) */
#define PLAN_POLISH_XTOL         1e-7
#define PLAN_POLISH_FTOL         1e-9
#define PLAN_POLISH_COEFS        8u
#define PLAN_POLISH_EVALS        8u
/* the gate, at SLSQP's first step (the linearised problem's optimum): the run goes on only if
 * that step is faster than the input by PLAN_POLISH_GAIN and runs at most PLAN_POLISH_RUNAWAY
 * over a limit it sees (a relative excess). Over the shipped and corpus tasks no run it stops
 * would have gained anything in its 8 evaluations (first steps 0.003 .. 0.007 % faster on the
 * RRP tasks, 51 .. 138 % over a limit on arc and line at their own headroom, thesis_spiral and
 * all_joint_limits without, ...); every run that gains had a first step 0.023 .. 0.099 % faster
 * and 2.5 .. 13 % over */
#define PLAN_POLISH_GAIN         1e-4
#define PLAN_POLISH_RUNAWAY      0.5
/* without a third-order limit, the coefficients whose whole support lies within this many
 * table periods of an end are held: nothing the planner sees bounds how fast the motion leaves
 * rest there, and what the motion does within a period is played as that period's mean. Not a
 * bound derived from the drive: thesis_spiral_torque's table replayed open loop (scara-sim
 * --open-loop, final error after the 0.5 s settle at 0 V, tolerance 0.1 mm) at 0, 1, 2, 3
 * periods held 0.075, 0.012, 0.105, 0.026 mm (main 0.017 mm); polished over 10 coefficients
 * for 30 evaluations, 0 and 1 period held 0.136 and 0.134 mm off its path, 2 and 3 within
 * 0.0013 mm. The error scatters with the shape of the first and last milliseconds; 3 is the
 * smallest that passed with both polishes */
#define PLAN_POLISH_HOLD_PERIODS 3.0
/* SLSQP sees c^P of each polished coefficient c: the limits that decide the ends grow like
 * v^(1/2) (speed), v (acceleration, current) and v^(3/2) (jerk), so in c^(3/2) none is convex
 * and a linearised step does not run far over them (linear in c, the first step ran 60 .. 165 %
 * over a jerk limit of the first block and SLSQP did not get back within its 30 evaluations) */
#define PLAN_POLISH_POWER        1.5
/* an iterate within this much of the limits it sees is a candidate by its tf alone (the
 * repair lowers such an excess at a cost of order excess times the share of tf at the ends) */
#define PLAN_POLISH_EXCESS       1e-2
/* Phase form: one SLSQP run (at most max_eval evaluations, recorded in res->solves; stopped
 * with NLOPT_FORCED_STOP after its first step by the gate above) over the first and last n_end
 * free coefficients of best alone, the others and z held (and, where no jerk, voltage or
 * current-rate limit applies, those within PLAN_POLISH_HOLD_PERIODS table periods of an end),
 * constrained by every limit in the blocks those coefficients' support meets (and the RMS
 * currents); its best iterates repaired on the current grid (plan_repair) replace best only if
 * faster. The selection of the solve (blk_mask, sel_blk) is replaced. No-op for the time form,
 * where nothing bounds the acceleration (speed limits alone), or when 4 n_end > n_free. */
scara_status_t plan_polish(plan_t *pb, double *best, unsigned n_end, unsigned max_eval);
/* The same run over the free coefficients i with in[i] set (plan_polish's are the ends): gated
 * (1) as plan_polish's, or not (0); SLSQP sees each coefficient c as c^power (scaled by its
 * curvature). */
scara_status_t plan_polish_set(plan_t *pb, double *best, const unsigned char *in, unsigned max_eval,
                               int gated, double power);

/* ---- joint speeds (and ranges) alone (plan_speed.c) ---- */

/* 1 when the problem's only limits are joint speeds and ranges, with a speed limit (no limit
 * above first order: scara_plan_gap's closed-form infimum). */
int plan_first_order_only(const scara_plan_problem_t *pr);
/* ... and the planner is the auto method on it. */
int plan_speed_only(const plan_t *pb);
/* That case solved as the convex problem it is, on its own knots: x (coefficients, z = 1) the
 * optimum, the grid rebuilt on the knots. x is left as it was if the path cannot be evaluated. */
scara_status_t plan_speed_solve(plan_t *pb, double *x);

/* ---- the refine after SLSQP (plan_refine.c) ---- */

/* The refine runs where the knots' predicted loss (coef_loss) reaches this (README.md, "Issue 9:
 * the refine (round 7)": fitted between thesis_spiral at its own headroom, 0.2781 %, whose
 * default plan has no time to spare, and thesis_rrp and rrp_base_params_ia without headroom,
 * 0.2823 and 0.2849 %) */
#ifndef PLAN_REFINE_LOSS
#define PLAN_REFINE_LOSS 0.0028
#endif
/* knots the refine inserts into a basis of k coefficients (README.md, round 7: k / 3 left
 * thesis_spiral_torque 2.91680 s, 2k / 3 2.91419 s, in about the same instructions) */
#define PLAN_REFINE_INSERT(k) (2u * (k) / 3u)
/* 1 where the refine can run: the auto method with something bounding the acceleration (not
 * the speed-only case, which plan_speed.c solves to its optimum); ... and where it is wanted:
 * knots predicted to lose at least PLAN_REFINE_LOSS. */
int plan_refine_applies(const plan_t *pb);
/* 1 where some joint has a jerk limit (the refine runs there, the move to a finer basis,
 * plan_solve.c's warm_finer, elsewhere: README.md, round 7) */
int plan_jerk_limited(const plan_t *pb);
int plan_refine_wanted(const plan_t *pb);
/* Put best (n_free + 1, coefficients then z; feasible on the current grid) on knots with
 * n_insert more inserted in the interior (the same v), then shorten it by sequential convex
 * steps, each repaired on the grid and kept only if faster. best, work, pb->cand and the
 * evaluation buffers are grown to the new size; the grid keeps its points per knot interval.
 * If no step was kept, the knots, count, grid and best are as they were. Newton steps are
 * counted in res->refine_steps, t_f in res->tf_refine_in / tf_refine_out. No-op where
 * plan_refine_applies is 0 or the count would exceed SCARA_PLAN_MAX_COEF. SCARA_E_INTERNAL on
 * allocation failure. */
scara_status_t plan_refine(plan_t *pb, double **best, double **work, unsigned n_insert);

/* ---- checks (plan_check.c) ---- */

/* The table boundaries where the held-table check found dI over its limit. */
#define PLAN_MAX_HOLD_HITS 64u
typedef struct
{
    unsigned n;
    double t[PLAN_MAX_HOLD_HITS];
    unsigned joint[PLAN_MAX_HOLD_HITS];
    double excess[PLAN_MAX_HOLD_HITS]; /* rate / dI_max - 1 */
} plan_hold_hits_t;

void plan_profile_from(const plan_t *pb, const double *x, scara_profile_t *prof);
/* Peaks, worst violation and binding spans of a profile on a grid of n intervals. */
double plan_check_dense(plan_t *pb, const scara_profile_t *prof, unsigned n,
                        double viol[SCARA_LIM_COUNT][SCARA_MAX_JOINTS], int record);
/* The table a drive plays for prof at the task's table_dt: heap, n_joints x *ns as
 * scara_plan_table writes it (the caller frees it); NULL on failure. */
double *plan_table_of(const plan_t *pb, const scara_profile_t *prof, uint32_t *ns);
/* The held-table current-rate check; table (may be NULL) receives the table it checked (heap,
 * n_joints x samples as scara_plan_table writes it; the caller frees it). */
double plan_check_hold(plan_t *pb, const scara_profile_t *prof, double viol[SCARA_MAX_JOINTS],
                       double peak[SCARA_MAX_JOINTS], plan_hold_hits_t *hits, double **table);
/* Phase form: cap dI's bound locally (di_local) at the grid points near each hit, below the
 * value x has there. */
void plan_cap_di(plan_t *pb, const double *x, const plan_hold_hits_t *hits, double dt);
/* Fill di_local of the current grid from the caps. */
void plan_apply_caps(plan_t *pb);

/* scara_plan_solve that also hands out, when table is not NULL and the plan succeeded, the table
 * its accepted held-table check sampled from res->profile (heap, volts[j * n_samples + k] as
 * scara_plan_table writes it; the caller frees it); *table is NULL otherwise. */
scara_status_t plan_solve_keep(const scara_plan_problem_t *pr, scara_plan_result_t *res, double **table);

/* ---- numbers as text (plan_fmt.c) ---- */

/* x as printf "%.<prec>g" (prec 1..17) and "%.<decimals>f" (0..9) write it in the C locale,
 * byte for byte, whatever the process's locale; out receives the text and a NUL, the return
 * is its length. */
#define PLAN_FMT_G_MAX 32u
#define PLAN_FMT_F_MAX 352u
size_t plan_fmt_g(char out[PLAN_FMT_G_MAX], double x, int prec);
size_t plan_fmt_f(char out[PLAN_FMT_F_MAX], double x, int decimals);

#endif /* PLAN_INTERNAL_H */
