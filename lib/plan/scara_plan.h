/* scara_plan.h: the offline planner: minimum time along the path under every limit.
 *
 * Host module (NLopt SLSQP with the analytic partials of scara_eval; allocates its work
 * arrays). model.md sec. 6-7; the method is described in lib/plan/README.md.
 *   - SCARA_METHOD_AUTO: the phase form of scara_profile_t: gamma = gamma_f P7(xi) and
 *     xi_dot = w(xi), w a positive degree-5 B-spline with control_points coefficients on knots
 *     that adapt to the solution. The end conditions hold for every w.
 *   - SCARA_METHOD_THESIS: the time form: one polynomial of the task's degree n in s = t / tf
 *     (Bernstein basis) with its first min_power and last four coefficients fixed, which is
 *     exactly the thesis's family sum_{i=i0..n} a_i t^i with its four end conditions solved
 *     (model.md sec. 7), written in a well-conditioned basis.
 * Limits are imposed on the task's grid, then checked on a grid dense_factor times finer and
 * on the table as a drive plays it (each sample held); a plan that fails a check is tightened
 * and solved again, and never reported as a success.
 */
#ifndef SCARA_PLAN_H
#define SCARA_PLAN_H

#include <stdint.h>

#include "scara_eval.h"
#include "scara_path.h"
#include "scara_robot.h"

#define SCARA_PLAN_MAX_COEF  200u
#define SCARA_PLAN_MAX_KNOTS (SCARA_PLAN_MAX_COEF + 32u)
#define SCARA_PLAN_SUB       8u /* time table points per knot interval of a phase profile */

/* gamma(t) on [0, tf], in one of two forms (for t outside [0, tf] the motion is at rest at the
 * nearer end):
 *   time form (phase = 0): gamma = sum c_i N_i(t / tf), coef in rad (or m) of gamma;
 *   phase form (phase = 1): gamma = gamma_f P7(xi) with the 7th-order smoothstep P7, whose
 *     first three derivatives vanish at both ends, and xi_dot = w(xi) = sum c_i N_i(xi) > 0,
 *     coef in 1/s; t_sub holds the time at xi_sub. The path speed is then a function of
 *     the position on the path, as in time-optimal phase-plane methods, while the end
 *     conditions hold for any w. */
typedef struct
{
    int phase;
    double gamma_f;
    unsigned degree;
    unsigned n_coef;
    double knots[SCARA_PLAN_MAX_KNOTS]; /* n_coef + degree + 1 values on [0, 1] */
    double coef[SCARA_PLAN_MAX_COEF];
    unsigned n_sub; /* phase: table of t at xi_sub */
    double xi_sub[SCARA_PLAN_MAX_COEF * SCARA_PLAN_SUB + 1];
    double t_sub[SCARA_PLAN_MAX_COEF * SCARA_PLAN_SUB + 1];
    double tf; /* s */
} scara_profile_t;

/* x = (gamma, gamma_d, gamma_dd, gamma_ddd) at time t. */
void scara_profile_eval(const scara_profile_t *profile, double t, double x[4]);

/* Every limit kind the planner enforces (model.md sec. 6). */
typedef enum
{
    SCARA_LIM_U = 0,
    SCARA_LIM_I,
    SCARA_LIM_DI,
    SCARA_LIM_QD,
    SCARA_LIM_QDD,
    SCARA_LIM_QDDD,
    SCARA_LIM_Q,
    SCARA_LIM_I_RMS,
    SCARA_LIM_COUNT
} scara_limit_kind_t;

/* "U", "I", "dI", "qd", "qdd", "qddd", "q", "I_rms". */
const char *scara_limit_str(scara_limit_kind_t kind);

typedef struct
{
    unsigned iteration;     /* objective evaluations so far */
    unsigned round;         /* solve round (tightening restarts) */
    double tf;              /* s */
    double worst_violation; /* max over the grid of |value| / limit - 1 */
} scara_plan_progress_t;

typedef enum
{
    SCARA_METHOD_AUTO = 0,  /* "auto": the phase form, the project's best method */
    SCARA_METHOD_THESIS = 1 /* "thesis": the thesis's polynomial family (model.md sec. 7) */
} scara_method_t;

/* The one tolerance on every limit (relative, 1e-3 = 0.1 %): a plan is accepted when no limit
 * is exceeded by more than this on the check grid and on the held table, and an accepted plan
 * that exceeds one by less says so in its warnings (plan.json and scara-plan's stderr). The
 * default of scara_plan_settings_t.tolerance; the simulator's verdict on a replayed plan uses
 * the same constant. */
#define SCARA_PLAN_TOLERANCE 1e-3

/* How to plan: the task file's "planner" section and the solver's own knobs, in one struct.
 * scara_plan_settings_default gives the values a task file gets when it says nothing. */
typedef struct
{
    scara_method_t method; /* default SCARA_METHOD_AUTO */
    unsigned grid;         /* constraint intervals over the motion, 10..200000, default 5000 */
    double table_dt;       /* voltage table period, s, (0, 0.1], default 0.001 */
    unsigned degree;       /* thesis: highest power n, 5..20, default 10 */
    unsigned min_power;    /* thesis: lowest power i0, 4 or 5, default 5, < degree - 3 */
    double tf_init;        /* initial t_f guess, s; 0 = none */
    /* Share of u_max and i_max kept free for the drive's feedback loop, [0, 0.5): the plan
     * meets (1 - u_headroom) u_max and (1 - i_headroom) i_max. Default SCARA_PLAN_U_HEADROOM,
     * SCARA_PLAN_I_HEADROOM (the task fields planner.u_headroom, planner.i_headroom). */
    double u_headroom;
    double i_headroom;
    /* The table scara_plan_render writes: 2 (default) feed-forward and position reference for
     * the drive's loop, with gains from scara_tune (lib/core/scara_tune.h) for a crossover of
     * loop_bandwidth_hz and loop_phase_margin_deg; 1 the open-loop voltages alone. */
    unsigned table_version;
    double loop_bandwidth_hz;     /* default SCARA_PLAN_LOOP_BANDWIDTH_HZ */
    double loop_phase_margin_deg; /* default SCARA_PLAN_LOOP_PHASE_MARGIN_DEG */
    unsigned control_points;      /* auto: number of B-spline coefficients, 10..SCARA_PLAN_MAX_COEF
                                   * (default 60); see control_points_fixed */
    /* auto, 0 (the default): control_points is where the count starts: before optimising, the
     * fastest second-order motion is fitted on the knots, and where that fit is predicted to
     * lose more than 0.44 % of the interior's time the plan uses 4/3 of control_points
     * coefficients (5/3 if 4/3 still loses more; lib/plan/README.md, "Issue 9: the coefficients
     * and knots per task (round 6)"). 1: exactly control_points (scara-plan --control-points K,
     * control_points= of the Python plan). Either way that is the count the solve rounds
     * optimise; the plan may then end on a finer basis where that is shorter: without a jerk
     * limit the move to (K + 1) / 3 more coefficients (the result's warm_from, warm_kept;
     * README.md, "Issue 9: warm starts at finer knots (round 7)"), with one the refine, 2/3 as
     * many knots again ("Issue 9: the refine (round 7)"). The plan's count is the result's
     * profile.n_coef. */
    int control_points_fixed;
    unsigned dense_factor; /* the check grid is this many times finer (>= 10) */
    double tolerance;      /* accepted violation, relative; default SCARA_PLAN_TOLERANCE */
    unsigned max_eval;     /* objective evaluations per solve round */
    unsigned max_rounds;   /* tightening restarts */
    unsigned adapt_rounds; /* auto: re-solves on knots moved to the last solution; one
                            * that is not faster is undone and ends them (default 0) */
    void (*progress)(void *ctx, const scara_plan_progress_t *p); /* may be NULL */
    void *progress_ctx;
} scara_plan_settings_t;

void scara_plan_settings_default(scara_plan_settings_t *settings);

/* Defaults of the closed-loop settings, chosen from the robustness figures (lib/plan/README.md,
 * "Closed-loop tables"). */
#define SCARA_PLAN_U_HEADROOM            0.15
#define SCARA_PLAN_I_HEADROOM            0.20
#define SCARA_PLAN_LOOP_BANDWIDTH_HZ     30.0
#define SCARA_PLAN_LOOP_PHASE_MARGIN_DEG 40.0

/* One planning problem: the arm, its motors, the limits, the path and how to plan. Filled by
 * lib/task from a task file, or by the caller. Joint arrays hold robot.n_joints entries. */
typedef struct
{
    scara_robot_t robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_limits_t limits;
    scara_path_t path;
    scara_plan_settings_t settings;
} scara_plan_problem_t;

#define SCARA_PLAN_MAX_SPANS 64u

/* A time span in which a limit binds (value within 1 % of it) on the check grid: t0 and t1
 * its first and last binding point. */
typedef struct
{
    scara_limit_kind_t limit;
    unsigned joint;
    double t0, t1;
} scara_plan_span_t;

/* One SLSQP run as NLopt reported it. */
typedef struct
{
    int nlopt_result;     /* nlopt_optimize's return code (nlopt_result: > 0 success, < 0 failure;
                           * NLOPT_FORCED_STOP: a first-round run the planner stopped early, where
                           * it ran far over a limit it did not see; the next run sees it) */
    unsigned evaluations; /* nlopt_get_numevals: objective evaluations of this run */
    unsigned round;       /* solve round (scara_plan_progress_t.round) */
    unsigned grid;        /* intervals of the grid it optimised on */
    unsigned constraints; /* constraints it saw (after screening) */
    double tf;            /* s, at NLopt's returned point (before any stretch to feasibility) */
} scara_plan_solve_record_t;

#define SCARA_PLAN_MAX_SOLVES 32u

typedef struct
{
    scara_status_t status;   /* SCARA_OK or why not */
    char message[320];       /* one line for people: what failed and where */
    double fail_gamma;       /* refused path or infeasible limit: where (NAN if none) */
    scara_profile_t profile; /* the motion (valid when status is SCARA_OK) */
    unsigned iterations;     /* objective evaluations over all rounds */
    unsigned rounds;
    double wall_s; /* monotonic clock across scara_plan_solve */
    /* CPU time of the calling thread in scara_plan_solve (CLOCK_THREAD_CPUTIME_ID): what the
     * plan cost, whatever else the machine runs; 0 where the clock is not available */
    double cpu_s;
    unsigned grid, dense_grid; /* intervals of the optimisation and the check grid */
    /* the check grid's largest spacing in t, s (tf / dense_grid in the time form; the phase
     * form's grid is graded in its own coordinate, not uniform in t) */
    double dense_dt_max;
    double tf_start; /* tf of the feasible start (the scaled initial shape) */
    double max_violation_grid, max_violation_dense;
    /* |dI/dt| / dI_max - 1 at the table's sample boundaries as a drive plays it (each sample
     * held for a period, so the voltage steps); -INFINITY when no joint has dI_max and L > 0 */
    double max_violation_hold;
    double peak_di_hold[SCARA_MAX_JOINTS]; /* that |dI/dt|, A/s */
    scara_limit_kind_t worst_limit;
    unsigned worst_joint;
    double worst_t;
    /* Per limit kind and joint, on the check grid: peak |value| (I_rms: the RMS) and the limit
     * (SCARA_NO_LIMIT when not enforced; for q the half-width of [q_min, q_max]). */
    double peak[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    double limit[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    /* Per limit kind and joint, on the check grid: the worst |value| / limit - 1 (q: against
     * [q_min, q_max]; I_rms: the RMS); -INFINITY when not enforced. Positive up to the
     * tolerance in an accepted plan, which then warns. */
    double excess[SCARA_LIM_COUNT][SCARA_MAX_JOINTS];
    unsigned n_spans;
    scara_plan_span_t spans[SCARA_PLAN_MAX_SPANS];
    /* Newton steps of the log-barrier solve that replaces SLSQP when joint speeds (and ranges)
     * are the only limits (a convex problem, plan_speed.c); 0 when SLSQP solved the plan */
    unsigned newton_steps;
    /* The refine after SLSQP (plan_refine.c; where the knots are predicted to lose time): the
     * Newton steps of its convex subproblems (0: it did not run) and t_f on the optimisation
     * grid before and after it, s (0 when it did not run; equal when it kept no step, and the
     * plan is then SLSQP's, on its knots) */
    unsigned refine_steps;
    double tf_refine_in, tf_refine_out;
    unsigned n_solves; /* SLSQP runs, in order (the first SCARA_PLAN_MAX_SOLVES are recorded) */
    scara_plan_solve_record_t solves[SCARA_PLAN_MAX_SOLVES];
    /* auto: the move to a finer basis after the solve rounds (lib/plan/README.md, "Issue 9: warm
     * starts at finer knots (round 7)"): the coefficients of the plan it started from (0: it did
     * not run: that plan's knots were not predicted to lose enough), that plan's tf on the
     * task's grid before the checks, s, and whether the finer plan replaced it (1) or it stood (0) */
    unsigned warm_from;
    double warm_tf_from;
    int warm_kept;
} scara_plan_result_t;

/* Plan the problem. Statuses: SCARA_E_UNREACHABLE / SCARA_E_SINGULAR (path refused before any
 * optimisation, fail_gamma set), SCARA_E_INFEASIBLE (message names the limit and where),
 * SCARA_E_NOT_CONVERGED (no plan passed the check), SCARA_E_ARG, SCARA_E_INTERNAL (NLopt or
 * allocation failure). res is always filled.
 *
 * Memory: scara_plan_result_t is about 30 KB (the profile's arrays): keep it off small
 * stacks. The work arrays are allocated per call and freed before it returns.
 * Threads: no global state; concurrent calls on different results are safe (NLopt's SLSQP
 * keeps its state in the nlopt_opt of the call). progress runs on the calling thread. */
scara_status_t scara_plan_solve(const scara_plan_problem_t *problem, scara_plan_result_t *res);

/* ---- before planning: the path in joint space and what no motion can meet ---------------- */

/* The path analysed on n_scan + 1 uniform gamma points (scara_plan_path_analyse). */
typedef struct
{
    scara_status_t status; /* SCARA_OK, or SCARA_E_UNREACHABLE / SCARA_E_SINGULAR / SCARA_E_PATH */
    double fail_gamma;     /* the first refused gamma (NAN when status is SCARA_OK) */
    char message[160];     /* "path refused at gamma = ...: ..." when refused */
    unsigned n_scan;
    double q_min[SCARA_MAX_JOINTS], q_max[SCARA_MAX_JOINTS]; /* joint range over the path */
    double dq_max[SCARA_MAX_JOINTS];                         /* peak |dq/dgamma| */
    double first_move[SCARA_MAX_JOINTS];     /* first scanned gamma where |dq/dgamma| > 1e-6; NAN: never */
    double min_abs_sin_q2, gamma_min_sin_q2; /* distance from the singularities, and where */
    double min_reach, max_reach;             /* planar distance of the tip from the base, m */
    /* velocity limits alone: the integral of max_i |q_i'| / qd_max_i over gamma (trapezoid on the
     * scan), the shortest time any motion can take; 0 without velocity limits. s */
    double t_velocity;
} scara_plan_path_info_t;

#define SCARA_PLAN_PATH_SCAN 20000u /* the planner's scan */

/* Set up jpath for the problem's robot and path (scara_jpath_init) and scan the path at
 * n_scan + 1 uniform gamma points (n_scan >= 2); the one path analysis of the planner,
 * scara-info and scara-table-from-profile. jpath keeps pointers into problem. Returns
 * info->status (SCARA_E_ARG for NULL arguments or n_scan < 2). */
scara_status_t scara_plan_path_analyse(const scara_plan_problem_t *problem, unsigned n_scan,
                                       scara_jpath_t *jpath, scara_plan_path_info_t *info);

/* At rest on the path (gravity: scara_rrp's axis 3), per joint. */
typedef struct
{
    scara_status_t status; /* SCARA_OK or SCARA_E_INFEASIBLE */
    char message[200];     /* which joint, which limit, where */
    double fail_gamma;     /* 0 for holding, the joint's first move for breakaway; NAN if feasible */
    double hold_torque[SCARA_MAX_JOINTS];       /* G at the start, N m (N), signed */
    double hold_current[SCARA_MAX_JOINTS];      /* |G| / (N Kt), A */
    double breakaway_torque[SCARA_MAX_JOINTS];  /* |G| + Fs: to start moving, N m (N) */
    double breakaway_current[SCARA_MAX_JOINTS]; /* A */
} scara_plan_static_t;

/* Limits no motion can meet, before any optimisation: a path that leaves a joint's range
 * [q_min, q_max] on the scan by more than the settings' tolerance of its half-width (of the
 * joint's travel along the path for a one-sided range; out->fail_gamma the first scan point
 * over it), a joint that must hold against gravity beyond I_max or I_rms_max, or that must move
 * (info->first_move) but whose Coulomb friction needs more than I_max, or more than U_max
 * through R (I_max and U_max less the settings' headroom). jpath and info from
 * scara_plan_path_analyse. Returns out->status. */
scara_status_t scara_plan_static_check(const scara_plan_problem_t *problem, const scara_jpath_t *jpath,
                                       const scara_plan_path_info_t *info, scara_plan_static_t *out);

/* ---- how far from its own optimum: refinement in the number of coefficients ------------- */

#define SCARA_PLAN_GAP_LEVELS 3u

/* A plan's gap to its own K -> infinity extrapolation (auto method): the problem planned with
 * K = control_points and with 4/3 and 5/3 of it coefficients, and t_f(K) = tf_fit + C K^-p
 * through the three (p and tf_fit from the three equations).
 *
 * Where no limit is above first order (joint speeds and ranges alone: no U, I, dI, I_rms, qdd
 * or qddd limit on any joint) the limit K -> infinity is known in
 * closed form: the infimum of t_f over every motion, tf_inf = int max_j |dq_j / dgamma| /
 * qd_max_j dgamma (each point at the speed limit of the joint that binds there, trapezoid on the
 * SCARA_PLAN_PATH_SCAN scan: scara_plan_path_info_t.t_velocity). It needs an infinite
 * acceleration at both ends, so no plan with the C3 start and stop reaches it, but the optimum
 * over the basis approaches it as K grows and the end intervals shrink; the gap is then taken
 * to it (infimum = 1), whatever the three levels look like. */
typedef struct
{
    scara_status_t status; /* SCARA_OK, or the first level's failure */
    char message[360];
    unsigned k[SCARA_PLAN_GAP_LEVELS]; /* coefficients per level, the settings' first */
    double tf[SCARA_PLAN_GAP_LEVELS];  /* s */
    double wall_s[SCARA_PLAN_GAP_LEVELS];
    int monotone;  /* tf decreases with K with an order p >= 1: the model fits; otherwise
                      * tf_fit is the smallest tf (the gap to it is then a lower bound) */
    double tf_fit; /* s: the levels' extrapolation (or their smallest tf) */
    int infimum;   /* 1: joint speeds and ranges alone, tf_inf is the closed-form infimum */
    double tf_inf; /* s: the infimum where infimum is 1, otherwise tf_fit */
    double p, c;
    double gap; /* tf[0] / tf_inf - 1 */
} scara_plan_gap_t;

/* The number of coefficients scara_plan_solve uses for the problem: settings.control_points,
 * or, for the auto method with control_points_fixed 0, the automatic count (scara_plan_settings_t)
 * from the path analysis and the second-order motion alone (no optimisation). loss (may
 * be NULL): the share of the interior's time the knots of settings.control_points coefficients
 * are predicted to lose, the figure the automatic count compares with 0.44 % (NaN for the thesis
 * method, and where nothing bounds the acceleration: those keep control_points). SCARA_E_ARG for
 * NULL problem or k; a path that cannot be analysed gives its status. */
scara_status_t scara_plan_control_points(const scara_plan_problem_t *problem, unsigned *k, double *loss);

/* Plan the problem at the three levels and extrapolate: K = the count the default plan uses
 * (scara_plan_control_points; settings.control_points when control_points_fixed is 1), 4/3 and
 * 5/3 of it, each with exactly that many coefficients. The settings' method must be
 * SCARA_METHOD_AUTO (else SCARA_E_ARG). Costs three plans (the finer ones slower); work arrays
 * as scara_plan_solve, plus one result (about 30 KB) on the heap. */
scara_status_t scara_plan_gap(const scara_plan_problem_t *problem, scara_plan_gap_t *gap);

/* Every limit at one time of a finished plan: value, limit and violation |v| / limit - 1 per
 * kind and joint (I_rms excluded). For the CLI's outputs and for tests. */
typedef struct
{
    scara_sample_t sample;
    double x[4];
} scara_plan_point_t;

scara_status_t scara_plan_point(const scara_plan_problem_t *problem, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double t, scara_plan_point_t *pt);

/* The voltage table of a plan: sample k of joint j, volts[j * n_samples + k], is the mean of
 * the planned U over [k period, (k + 1) period] (composite Simpson, SCARA_PLAN_TABLE_SUB
 * sub-intervals; after tf the motion is at rest), which a zero-order hold then plays. */
#define SCARA_PLAN_TABLE_SUB 8u
scara_status_t scara_plan_table(const scara_plan_problem_t *problem, const scara_jpath_t *jpath,
                                const scara_profile_t *profile, double period, uint32_t n_samples,
                                double *volts);

/* ---- output files ---------------------------------------------------------------------- */

/* A finished plan as the files scara-plan writes (README.md, "Outputs"), in memory: plan.json,
 * table.vtab, table.csv, trajectory.csv, in the order of scara_plan_file_index_t. Every writer
 * of plan outputs (the CLI, the Python binding) renders them here, so all write the same
 * bytes; where and how they reach the disk is the caller's business. */
typedef enum
{
    SCARA_PLAN_FILE_JSON = 0,
    SCARA_PLAN_FILE_VTAB,
    SCARA_PLAN_FILE_TABLE_CSV,
    SCARA_PLAN_FILE_TRAJECTORY_CSV,
    SCARA_PLAN_N_FILES
} scara_plan_file_index_t;

#define SCARA_PLAN_MAX_WARNINGS 8u

typedef struct
{
    const char *name; /* "plan.json", ... (static) */
    char *data;       /* heap, freed by scara_plan_files_free */
    size_t len;
} scara_plan_file_t;

/* What the render decided for the drive's loop, per joint (table version 2). */
typedef struct
{
    double j;                 /* the inertia the rule used: mean of M_jj along the table, kg m^2 */
    double bandwidth_hz;      /* the crossover designed (the setting, or lower if it failed) */
    double kp, ki, kd, tau_d; /* as written into the table (float32) */
    double phase_margin_deg, gain_margin_db;
    double u_sat;          /* V */
    double u_hold;         /* V */
    int safe_hold;         /* SCARA_VTAB_SAFE_HOLD */
    double q_lsb;          /* rad (m) */
    double q_quantisation; /* largest |q_ref - q_plan|, rad (m) */
} scara_plan_loop_t;

typedef struct
{
    scara_plan_file_t file[SCARA_PLAN_N_FILES];
    uint32_t n_samples;                          /* table samples per joint */
    unsigned table_version;                      /* 1 or 2 */
    scara_plan_loop_t loop[SCARA_MAX_JOINTS];    /* version 2 */
    double quantisation_error[SCARA_MAX_JOINTS]; /* largest |table - exact|, V */
    unsigned n_warnings;                         /* also in plan.json "warnings" */
    char warnings[SCARA_PLAN_MAX_WARNINGS][200];
    char message[160]; /* why rendering failed */
} scara_plan_files_t;

/* Render the outputs of a successful plan res of problem (name: the task's, for plan.json).
 * SCARA_E_ARG if res is not a success, SCARA_E_CAPACITY if the table would exceed
 * SCARA_VTAB_MAX_SAMPLES, SCARA_E_RANGE if a voltage does not fit the table's int16,
 * SCARA_E_INTERNAL out of memory; on failure no buffer is left allocated and message says
 * what failed. Release with scara_plan_files_free (safe on a failed or zeroed struct). */
scara_status_t scara_plan_render(const char *name, const scara_plan_problem_t *problem,
                                 const scara_plan_result_t *res, scara_plan_files_t *files);
void scara_plan_files_free(scara_plan_files_t *files);

/* scara_plan_solve, then on success scara_plan_render of its plan: the same result and the same
 * bytes as the two calls, with the table sampled once (the accepted held-table check's table is
 * the table rendered; the two calls sample it twice). Returns the solve's status if it failed
 * (res says why; files is then empty, as after a failed scara_plan_render, and safe to free),
 * else the render's (files->message says why). res->wall_s and cpu_s cover the solve only.
 * Release files with scara_plan_files_free in either case. */
scara_status_t scara_plan_solve_render(const char *name, const scara_plan_problem_t *problem,
                                       scara_plan_result_t *res, scara_plan_files_t *files);

#endif /* SCARA_PLAN_H */
