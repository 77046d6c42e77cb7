/* scara_sim.c: forward simulation with SUNDIALS CVODE (see scara_sim.h for the model).
 *
 * State vector y (n joints, nl of them with L > 0, joint order):
 *   y[0 .. n)            q
 *   y[n .. 2n)           qd
 *   y[2n .. 2n+nl)       I of the joints with L > 0
 *   then the energy integrals: e_in, e_friction, e_contact, and int I_j^2 dt (n of them)
 * The integrals do not feed back into the plant, so the Jacobian is formed by finite
 * differences over the first 2n + nl columns only (the others are exactly zero).
 *
 * Sections: constants; plant (right-hand side); segments of the voltage; CVODE driver;
 * helpers (energy, nearest path point, perturbations).
 */
#define _POSIX_C_SOURCE 200809L

#include "scara_sim.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include "scara_dyn.h"
#include "scara_kin.h"

#ifdef SCARA_USE_FLOAT
#error "lib/sim is host-only and double precision (CVODE's sunrealtype)"
#endif

/* ---- constants ----------------------------------------------------------------------------- */

#define N_ENERGY      3 /* e_in, e_friction, e_contact */
#define MAX_STATES    (3 * SCARA_MAX_JOINTS + N_ENERGY + SCARA_MAX_JOINTS)
#define JAC_REL_INC   1.4901161193847656e-8 /* sqrt(DBL_EPSILON) */
#define JAC_MIN_SCALE 1e-2                  /* floor of |y_j| for the increment */
#define TIME_EPS      1e-12                 /* s: "the same time" for outputs */

/* ---- plant ----------------------------------------------------------------------------- */

/* One piece of the voltage: U_j(t) = u0[j] + slope[j] (t - t0) on [t0, t1]. */
typedef struct
{
    double t0, t1;
    double u0[SCARA_MAX_JOINTS], slope[SCARA_MAX_JOINTS];
    int phase;
} segment_t;

typedef struct
{
    const scara_robot_t *robot;
    const scara_motor_t *motors;
    unsigned n;                         /* joints */
    int has_l[SCARA_MAX_JOINTS];        /* L > 0: the current is a state */
    unsigned i_index[SCARA_MAX_JOINTS]; /* its index in y */
    unsigned n_dyn;                     /* 2n + nl */
    unsigned e_index;                   /* first energy integral */
    unsigned n_state;
    segment_t seg; /* the segment being integrated */
    long jac_rhs_evals;
    char message[256];
} sim_ctx_t;

/* Everything the right-hand side knows at one (t, y). */
typedef struct
{
    double u[SCARA_MAX_JOINTS], i[SCARA_MAX_JOINTS], di[SCARA_MAX_JOINTS];
    double qdd[SCARA_MAX_JOINTS];
    double p_in, p_friction, p_contact; /* W */
} plant_t;

/* Solve M x = b for symmetric positive definite M (n <= 3; M is not modified), by Cholesky.
 * Returns 0, or -1 if M is not positive definite. */
static int spd_solve(unsigned n, scara_real_t m[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS], const double b[],
                     double x[])
{
    double l[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS] = {{0}};
    for (unsigned r = 0; r < n; ++r)
    {
        for (unsigned c = 0; c <= r; ++c)
        {
            double s = m[r][c];
            for (unsigned k = 0; k < c; ++k)
            {
                s -= l[r][k] * l[c][k];
            }
            if (r == c)
            {
                if (!(s > 0))
                {
                    return -1;
                }
                l[r][r] = sqrt(s);
            }
            else
            {
                l[r][c] = s / l[c][c];
            }
        }
    }
    double z[SCARA_MAX_JOINTS];
    for (unsigned r = 0; r < n; ++r)
    {
        double s = b[r];
        for (unsigned k = 0; k < r; ++k)
        {
            s -= l[r][k] * z[k];
        }
        z[r] = s / l[r][r];
    }
    for (unsigned r = n; r-- > 0;)
    {
        double s = z[r];
        for (unsigned k = r + 1; k < n; ++k)
        {
            s -= l[k][r] * x[k];
        }
        x[r] = s / l[r][r];
    }
    return 0;
}

/* The plant at (t, y) under segment seg. Returns 0, or -1 if something is not finite. */
static int plant_eval(const sim_ctx_t *c, const segment_t *seg, double t, const double *y, plant_t *o)
{
    const unsigned n = c->n;
    const scara_robot_t *rb = c->robot;
    const double *q = y, *qd = y + n;
    double tau_minus_n[SCARA_MAX_JOINTS];
    scara_real_t passive[SCARA_MAX_JOINTS], mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];
    o->p_in = 0;
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_motor_t *m = &c->motors[j];
        o->u[j] = seg->u0[j] + seg->slope[j] * (t - seg->t0);
        const double emf = m->kb * m->gear * qd[j];
        if (c->has_l[j])
        {
            o->i[j] = y[c->i_index[j]];
            o->di[j] = (o->u[j] - m->r * o->i[j] - emf) / m->l;
        }
        else
        {
            o->i[j] = (o->u[j] - emf) / m->r; /* algebraic; di filled below */
        }
        o->p_in += o->u[j] * o->i[j];
    }
    scara_dyn_passive(rb, q, qd, passive);
    scara_dyn_mass(rb, q, mass);
    for (unsigned j = 0; j < n; ++j)
    {
        tau_minus_n[j] = c->motors[j].gear * c->motors[j].kt * o->i[j] - passive[j];
    }
    if (spd_solve(n, mass, tau_minus_n, o->qdd) != 0)
    {
        return -1;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_motor_t *m = &c->motors[j];
        if (!c->has_l[j])
        {
            o->di[j] = (seg->slope[j] - m->kb * m->gear * o->qdd[j]) / m->r;
        }
    }
    /* dissipation: joint friction and contact (rates are not needed: qdd = 0 passed) */
    scara_real_t zero[SCARA_MAX_JOINTS] = {0}, tau_f[SCARA_MAX_JOINTS], tau_f_dot[SCARA_MAX_JOINTS];
    scara_real_t force[2], force_dot[2], tau_ext[SCARA_MAX_JOINTS], tau_ext_dot[SCARA_MAX_JOINTS];
    scara_dyn_friction(rb, qd, zero, tau_f, tau_f_dot);
    scara_dyn_contact(rb, q, qd, zero, force, force_dot, tau_ext, tau_ext_dot);
    o->p_friction = 0;
    o->p_contact = 0;
    for (unsigned j = 0; j < n; ++j)
    {
        o->p_friction += tau_f[j] * qd[j];
        o->p_contact -= tau_ext[j] * qd[j];
    }
    int finite = isfinite(o->p_in) && isfinite(o->p_friction) && isfinite(o->p_contact);
    for (unsigned j = 0; j < n; ++j)
    {
        finite = finite && isfinite(o->qdd[j]) && isfinite(o->di[j]);
    }
    return finite ? 0 : -1;
}

/* CVODE right-hand side. */
static int rhs(sunrealtype t, N_Vector yv, N_Vector ydotv, void *user)
{
    const sim_ctx_t *c = user;
    const double *y = N_VGetArrayPointer(yv);
    double *yd = N_VGetArrayPointer(ydotv);
    const unsigned n = c->n;
    plant_t o;
    if (plant_eval(c, &c->seg, t, y, &o) != 0)
    {
        return 1; /* recoverable: CVODE retries with a smaller step, then reports the flag */
    }
    for (unsigned j = 0; j < n; ++j)
    {
        yd[j] = y[n + j];
        yd[n + j] = o.qdd[j];
        if (c->has_l[j])
        {
            yd[c->i_index[j]] = o.di[j];
        }
        yd[c->e_index + N_ENERGY + j] = o.i[j] * o.i[j];
    }
    yd[c->e_index + 0] = o.p_in;
    yd[c->e_index + 1] = o.p_friction;
    yd[c->e_index + 2] = o.p_contact;
    return 0;
}

/* Dense Jacobian by forward differences over the plant states (see the file comment). */
static int jacobian(sunrealtype t, N_Vector yv, N_Vector fy, SUNMatrix jac, void *user, N_Vector tmp1,
                    N_Vector tmp2, N_Vector tmp3)
{
    (void)tmp3;
    sim_ctx_t *c = user;
    double *ywork = N_VGetArrayPointer(tmp1);
    const double *y = N_VGetArrayPointer(yv), *f0 = N_VGetArrayPointer(fy);
    const double *f1 = N_VGetArrayPointer(tmp2);
    SUNMatZero(jac);
    memcpy(ywork, y, c->n_state * sizeof *ywork);
    for (unsigned k = 0; k < c->n_dyn; ++k)
    {
        const double inc = JAC_REL_INC * fmax(fabs(y[k]), JAC_MIN_SCALE);
        ywork[k] = y[k] + inc;
        int rv = rhs(t, tmp1, tmp2, user);
        c->jac_rhs_evals++;
        ywork[k] = y[k];
        if (rv != 0)
        {
            return rv;
        }
        double *col = SUNDenseMatrix_Column(jac, (sunindextype)k);
        for (unsigned r = 0; r < c->n_state; ++r)
        {
            col[r] = (f1[r] - f0[r]) / inc;
        }
    }
    return 0;
}

static void error_handler(int code, const char *module, const char *function, char *msg, void *user)
{
    (void)code;
    sim_ctx_t *c = user;
    (void)snprintf(c->message, sizeof c->message, "%s: %s: %s", module, function, msg);
}

/* ---- segments of the voltage -------------------------------------------------------------- */

static unsigned motion_segments(const scara_sim_drive_t *d, scara_sim_hold_t hold)
{
    return hold == SCARA_SIM_HOLD_LINEAR ? d->n_samples + 1u : d->n_samples;
}

/* Knot s of the linear hold: 0, then (s - 1/2) T for 1 <= s <= N, then N T. */
static double linear_knot(const scara_sim_drive_t *d, unsigned s)
{
    if (s == 0)
    {
        return 0.0;
    }
    if (s > d->n_samples)
    {
        return (double)d->n_samples * d->period;
    }
    return ((double)s - 0.5) * d->period;
}

static void get_segment(const sim_ctx_t *c, const scara_sim_drive_t *d, const scara_sim_opts_t *o, unsigned s,
                        segment_t *seg)
{
    const uint32_t nsamp = d->n_samples;
    const unsigned nm = motion_segments(d, o->hold);
    memset(seg, 0, sizeof *seg);
    if (s >= nm) /* settle */
    {
        seg->t0 = (double)nsamp * d->period;
        seg->t1 = seg->t0 + o->settle_time;
        seg->phase = SCARA_SIM_PHASE_SETTLE;
        for (unsigned j = 0; j < c->n; ++j)
        {
            seg->u0[j] = o->settle[j] == SCARA_SIM_SETTLE_HOLD_LAST ? d->volts[j][nsamp - 1] : 0.0;
        }
        return;
    }
    seg->phase = SCARA_SIM_PHASE_MOTION;
    if (o->hold == SCARA_SIM_HOLD_ZOH)
    {
        seg->t0 = (double)s * d->period;
        seg->t1 = (double)(s + 1u) * d->period;
        for (unsigned j = 0; j < c->n; ++j)
        {
            seg->u0[j] = d->volts[j][s];
        }
        return;
    }
    seg->t0 = linear_knot(d, s);
    seg->t1 = linear_knot(d, s + 1u);
    for (unsigned j = 0; j < c->n; ++j)
    {
        if (s == 0)
        {
            seg->u0[j] = d->volts[j][0];
        }
        else if (s == nsamp)
        {
            seg->u0[j] = d->volts[j][nsamp - 1];
        }
        else
        {
            seg->u0[j] = d->volts[j][s - 1];
            seg->slope[j] = (d->volts[j][s] - d->volts[j][s - 1]) / d->period;
        }
    }
}

/* Does the voltage change its formula between a (ending) and b (starting)? */
static int segments_differ(unsigned n, const segment_t *a, const segment_t *b)
{
    for (unsigned j = 0; j < n; ++j)
    {
        double ua = a->u0[j] + a->slope[j] * (a->t1 - a->t0);
        if (ua != b->u0[j] || a->slope[j] != b->slope[j])
        {
            return 1;
        }
    }
    return 0;
}

/* ---- CVODE driver ------------------------------------------------------------------------- */

static double e_kin_pot(const sim_ctx_t *c, const double *y, double *e_pot)
{
    const unsigned n = c->n;
    scara_real_t mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];
    scara_dyn_mass(c->robot, y, mass);
    double ek = 0;
    for (unsigned r = 0; r < n; ++r)
    {
        for (unsigned k = 0; k < n; ++k)
        {
            ek += 0.5 * y[n + r] * mass[r][k] * y[n + k];
        }
    }
    *e_pot = c->robot->model == SCARA_MODEL_RRP ? -c->robot->m3 * c->robot->g * y[2] : 0.0;
    return ek;
}

static void make_point(const sim_ctx_t *c, double t, const double *y, const segment_t *left,
                       const segment_t *right, int boundary, scara_sim_point_t *p)
{
    const unsigned n = c->n;
    plant_t pr, pl;
    memset(p, 0, sizeof *p);
    (void)plant_eval(c, right, t, y, &pr);
    if (left != NULL)
    {
        (void)plant_eval(c, left, t, y, &pl);
    }
    else /* before playback: 0 V */
    {
        segment_t zero = *right;
        memset(zero.u0, 0, sizeof zero.u0);
        memset(zero.slope, 0, sizeof zero.slope);
        (void)plant_eval(c, &zero, t, y, &pl);
    }
    p->t = t;
    p->phase = left != NULL ? left->phase : right->phase; /* t = N T belongs to the motion */
    p->boundary = boundary;
    p->e_ind = 0;
    for (unsigned j = 0; j < n; ++j)
    {
        p->q[j] = y[j];
        p->qd[j] = y[n + j];
        p->qdd[j] = pr.qdd[j];
        p->i[j] = pr.i[j];
        p->di[j] = pr.di[j];
        p->di_left[j] = pl.di[j];
        p->u[j] = pr.u[j];
        p->u_left[j] = pl.u[j];
        p->i2_int[j] = y[c->e_index + N_ENERGY + j];
        p->e_copper += c->motors[j].r * p->i2_int[j];
        if (c->has_l[j])
        {
            p->e_ind += 0.5 * c->motors[j].l * pr.i[j] * pr.i[j];
        }
    }
    p->e_in = y[c->e_index + 0];
    p->e_friction = y[c->e_index + 1];
    p->e_contact = y[c->e_index + 2];
    p->e_kin = e_kin_pot(c, y, &p->e_pot);
}

static void add_stats(void *mem, scara_sim_stats_t *s)
{
    long v = 0;
    if (CVodeGetNumSteps(mem, &v) == CV_SUCCESS)
    {
        s->steps += v;
    }
    if (CVodeGetNumRhsEvals(mem, &v) == CV_SUCCESS)
    {
        s->rhs_evals += v;
    }
    if (CVodeGetNumJacEvals(mem, &v) == CV_SUCCESS)
    {
        s->jac_evals += v;
    }
    if (CVodeGetNumErrTestFails(mem, &v) == CV_SUCCESS)
    {
        s->err_test_fails += v;
    }
    if (CVodeGetNumNonlinSolvIters(mem, &v) == CV_SUCCESS)
    {
        s->nonlin_iters += v;
    }
    if (CVodeGetNumNonlinSolvConvFails(mem, &v) == CV_SUCCESS)
    {
        s->nonlin_conv_fails += v;
    }
}

static double monotonic_seconds(void)
{
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void scara_sim_opts_default(scara_sim_opts_t *opts)
{
    if (opts == NULL)
    {
        return;
    }
    memset(opts, 0, sizeof *opts);
    opts->hold = SCARA_SIM_HOLD_ZOH;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        opts->settle[j] = SCARA_SIM_SETTLE_ZERO;
    }
    opts->settle_time = 0.5;
    opts->rtol = 1e-9;
    opts->atol_q = 1e-10;
    opts->atol_qd = 1e-9;
    opts->atol_i = 1e-9;
    opts->atol_energy = 1e-9;
    opts->max_steps = 100000;
    opts->max_step = 0;
    opts->out_dt = 0;
}

static int positive_finite(double x)
{
    return isfinite(x) && x > 0;
}

/* The plant, start state and integrator options (shared by scara_sim_run and the stepper). */
static scara_status_t check_plant(const scara_robot_t *robot, const scara_motor_t motors[],
                                  const scara_real_t q0[], const scara_real_t i0[], const scara_sim_opts_t *o)
{
    if (robot == NULL || motors == NULL || q0 == NULL || i0 == NULL || o == NULL)
    {
        return SCARA_E_ARG;
    }
    const unsigned n = robot->n_joints;
    if (n < 2 || n > SCARA_MAX_JOINTS)
    {
        return SCARA_E_ARG;
    }
    if (!positive_finite(o->rtol) || !positive_finite(o->atol_q) || !positive_finite(o->atol_qd) ||
        !positive_finite(o->atol_i) || !positive_finite(o->atol_energy) || o->max_steps <= 0 ||
        !(isfinite(o->max_step) && o->max_step >= 0))
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        const scara_motor_t *m = &motors[j];
        if (!positive_finite(m->r) || !(isfinite(m->l) && m->l >= 0) || !positive_finite(m->kt) ||
            !(isfinite(m->kb) && m->kb >= 0) || !positive_finite(m->gear))
        {
            return SCARA_E_ARG;
        }
        if (!isfinite(q0[j]) || !isfinite(i0[j]))
        {
            return SCARA_E_NONFINITE;
        }
    }
    return SCARA_OK;
}

static scara_status_t check_inputs(const scara_robot_t *robot, const scara_motor_t motors[],
                                   const scara_real_t q0[], const scara_real_t i0[],
                                   const scara_sim_drive_t *d, const scara_sim_opts_t *o)
{
    if (d == NULL)
    {
        return SCARA_E_ARG;
    }
    scara_status_t st = check_plant(robot, motors, q0, i0, o);
    if (st == SCARA_E_ARG)
    {
        return st;
    }
    const unsigned n = robot->n_joints;
    if (d->n_joints != n || d->n_samples == 0 || !positive_finite(d->period))
    {
        return SCARA_E_ARG;
    }
    if ((o->hold != SCARA_SIM_HOLD_ZOH && o->hold != SCARA_SIM_HOLD_LINEAR) ||
        !(isfinite(o->settle_time) && o->settle_time >= 0) || !(isfinite(o->out_dt) && o->out_dt >= 0) ||
        (o->n_extra > 0 && o->extra_times == NULL))
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        if (d->volts[j] == NULL ||
            (o->settle[j] != SCARA_SIM_SETTLE_ZERO && o->settle[j] != SCARA_SIM_SETTLE_HOLD_LAST))
        {
            return SCARA_E_ARG;
        }
    }
    if (st != SCARA_OK)
    {
        return st;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        for (uint32_t k = 0; k < d->n_samples; ++k)
        {
            if (!isfinite(d->volts[j][k]))
            {
                return SCARA_E_NONFINITE;
            }
        }
    }
    return SCARA_OK;
}

/* Record a failed SUNDIALS call in the result. */
static scara_status_t fail(scara_sim_result_t *res, const sim_ctx_t *c, const char *call, int flag, double t,
                           scara_status_t status)
{
    (void)snprintf(res->failed_call, sizeof res->failed_call, "%s", call);
    res->cvode_flag = flag;
    char *name = CVodeGetReturnFlagName(flag);
    (void)snprintf(res->cvode_flag_name, sizeof res->cvode_flag_name, "%s", name != NULL ? name : "?");
    free(name);
    (void)snprintf(res->message, sizeof res->message, "%s", c->message);
    res->fail_time = t;
    return status;
}

/* The SUNDIALS objects of one integration (freed by cvode_close, safe on a partial set). */
typedef struct
{
    SUNContext sunctx;
    N_Vector y, abstol;
    SUNMatrix a;
    SUNLinearSolver ls;
    void *mem;
} cvode_t;

static void ctx_init(sim_ctx_t *ctx, const scara_robot_t *robot, const scara_motor_t motors[])
{
    memset(ctx, 0, sizeof *ctx);
    ctx->robot = robot;
    ctx->motors = motors;
    ctx->n = robot->n_joints;
    unsigned next = 2 * ctx->n;
    for (unsigned j = 0; j < ctx->n; ++j)
    {
        ctx->has_l[j] = motors[j].l > 0;
        if (ctx->has_l[j])
        {
            ctx->i_index[j] = next++;
        }
    }
    ctx->n_dyn = next;
    ctx->e_index = next;
    ctx->n_state = next + N_ENERGY + ctx->n;
}

static void cvode_close(cvode_t *cv)
{
    if (cv->mem != NULL)
    {
        CVodeFree(&cv->mem);
    }
    if (cv->ls != NULL)
    {
        (void)SUNLinSolFree(cv->ls);
    }
    if (cv->a != NULL)
    {
        SUNMatDestroy(cv->a);
    }
    if (cv->abstol != NULL)
    {
        N_VDestroy(cv->abstol);
    }
    if (cv->y != NULL)
    {
        N_VDestroy(cv->y);
    }
    if (cv->sunctx != NULL)
    {
        (void)SUNContext_Free(&cv->sunctx);
    }
    memset(cv, 0, sizeof *cv);
}

/* CVODE at t = 0 from rest at q0 with currents i0, integrating ctx->seg (set by the caller). On
 * failure everything is freed and result names the call. */
static scara_status_t cvode_open(sim_ctx_t *ctx, const scara_sim_opts_t *opts, const scara_real_t q0[],
                                 const scara_real_t i0[], cvode_t *cv, scara_sim_result_t *result)
{
    memset(cv, 0, sizeof *cv);
    const unsigned n = ctx->n;
    int flag = 0;
    scara_status_t st = SCARA_OK;
    if (SUNContext_Create(NULL, &cv->sunctx) != 0)
    {
        cv->sunctx = NULL;
        return fail(result, ctx, "SUNContext_Create", 0, 0, SCARA_E_INTERNAL);
    }
    cv->y = N_VNew_Serial((sunindextype)ctx->n_state, cv->sunctx);
    cv->abstol = N_VNew_Serial((sunindextype)ctx->n_state, cv->sunctx);
    cv->a = SUNDenseMatrix((sunindextype)ctx->n_state, (sunindextype)ctx->n_state, cv->sunctx);
    if (cv->y == NULL || cv->abstol == NULL || cv->a == NULL)
    {
        cvode_close(cv);
        return fail(result, ctx, "N_VNew_Serial/SUNDenseMatrix", 0, 0, SCARA_E_INTERNAL);
    }
    cv->ls = SUNLinSol_Dense(cv->y, cv->a, cv->sunctx);
    cv->mem = CVodeCreate(CV_BDF, cv->sunctx);
    if (cv->ls == NULL || cv->mem == NULL)
    {
        cvode_close(cv);
        return fail(result, ctx, "SUNLinSol_Dense/CVodeCreate", 0, 0, SCARA_E_INTERNAL);
    }
    double *yd = N_VGetArrayPointer(cv->y), *ad = N_VGetArrayPointer(cv->abstol);
    memset(yd, 0, ctx->n_state * sizeof *yd);
    for (unsigned j = 0; j < n; ++j)
    {
        yd[j] = q0[j];
        ad[j] = opts->atol_q;
        ad[n + j] = opts->atol_qd;
        if (ctx->has_l[j])
        {
            yd[ctx->i_index[j]] = i0[j];
            ad[ctx->i_index[j]] = opts->atol_i;
        }
    }
    for (unsigned k = ctx->e_index; k < ctx->n_state; ++k)
    {
        ad[k] = opts->atol_energy; /* J, and A^2 s for the I^2 integrals: of the same order here */
    }
#define OPEN_CHECK(call, expr)                                                                               \
    do                                                                                                       \
    {                                                                                                        \
        flag = (expr);                                                                                       \
        if (flag < 0)                                                                                        \
        {                                                                                                    \
            st = fail(result, ctx, call, flag, 0.0, SCARA_E_INTERNAL);                                       \
            cvode_close(cv);                                                                                 \
            return st;                                                                                       \
        }                                                                                                    \
    } while (0)
    OPEN_CHECK("CVodeInit", CVodeInit(cv->mem, rhs, 0.0, cv->y));
    OPEN_CHECK("CVodeSetUserData", CVodeSetUserData(cv->mem, ctx));
    OPEN_CHECK("CVodeSetErrHandlerFn", CVodeSetErrHandlerFn(cv->mem, error_handler, ctx));
    OPEN_CHECK("CVodeSVtolerances", CVodeSVtolerances(cv->mem, opts->rtol, cv->abstol));
    OPEN_CHECK("CVodeSetLinearSolver", CVodeSetLinearSolver(cv->mem, cv->ls, cv->a));
    OPEN_CHECK("CVodeSetJacFn", CVodeSetJacFn(cv->mem, jacobian));
    OPEN_CHECK("CVodeSetMaxNumSteps", CVodeSetMaxNumSteps(cv->mem, opts->max_steps));
    if (opts->max_step > 0)
    {
        OPEN_CHECK("CVodeSetMaxStep", CVodeSetMaxStep(cv->mem, opts->max_step));
    }
#undef OPEN_CHECK
    return SCARA_OK;
}

scara_status_t scara_sim_run(const scara_robot_t *robot, const scara_motor_t motors[],
                             const scara_real_t q0[], const scara_real_t i0[], const scara_sim_drive_t *drive,
                             const scara_sim_opts_t *opts, scara_sim_observer_t observer, void *user,
                             scara_sim_result_t *result)
{
    if (result == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(result, 0, sizeof *result);
    scara_status_t st = check_inputs(robot, motors, q0, i0, drive, opts);
    if (st != SCARA_OK)
    {
        return st;
    }
    const double wall0 = monotonic_seconds();
    sim_ctx_t ctx;
    cvode_t cv;
    const unsigned n = robot->n_joints;
    const unsigned n_motion = motion_segments(drive, opts->hold);
    const unsigned n_seg = n_motion + (opts->settle_time > 0 ? 1u : 0u);
    const double out_dt = opts->out_dt > 0 ? opts->out_dt : drive->period;
    void *mem = NULL;
    int flag = 0;
    double t = 0;
    ctx_init(&ctx, robot, motors);
    get_segment(&ctx, drive, opts, 0, &ctx.seg);
    st = cvode_open(&ctx, opts, q0, i0, &cv, result);
    mem = cv.mem;
    if (st != SCARA_OK)
    {
        goto done;
    }
    double *yd = N_VGetArrayPointer(cv.y);
#define CHECK(call, expr)                                                                                    \
    do                                                                                                       \
    {                                                                                                        \
        flag = (expr);                                                                                       \
        if (flag < 0)                                                                                        \
        {                                                                                                    \
            st = fail(result, &ctx, call, flag, t, SCARA_E_INTERNAL);                                        \
            goto done;                                                                                       \
        }                                                                                                    \
    } while (0)

    make_point(&ctx, 0.0, yd, NULL, &ctx.seg, 1, &result->start);
    result->end_motion = result->start;
    result->end_settle = result->start;
    if (observer != NULL && observer(&result->start, user) != 0)
    {
        result->stopped = 1;
        goto done;
    }
    size_t extra = 0;
    for (unsigned s = 0; s < n_seg; ++s)
    {
        segment_t seg;
        get_segment(&ctx, drive, opts, s, &seg);
        if (s > 0 && segments_differ(n, &ctx.seg, &seg))
        {
            add_stats(mem, &result->stats);
            CHECK("CVodeReInit", CVodeReInit(mem, seg.t0, cv.y));
            result->stats.restarts++;
        }
        ctx.seg = seg;
        if (seg.t1 <= seg.t0)
        {
            continue;
        }
        CHECK("CVodeSetStopTime", CVodeSetStopTime(mem, seg.t1));
        result->stats.segments++;
        unsigned long m = 1; /* next regular output: seg.t0 + m out_dt */
        while (extra < opts->n_extra && opts->extra_times[extra] <= seg.t0 + TIME_EPS)
        {
            extra++; /* at or before the segment start: already reported (or < 0) */
        }
        for (;;)
        {
            double tout = seg.t0 + (double)m * out_dt;
            if (extra < opts->n_extra && opts->extra_times[extra] < tout)
            {
                tout = opts->extra_times[extra];
            }
            const int at_end = tout >= seg.t1 - TIME_EPS;
            if (at_end)
            {
                tout = seg.t1;
            }
            double tret = t;
            flag = CVode(mem, tout, cv.y, &tret, CV_NORMAL);
            if (flag < 0)
            {
                add_stats(mem, &result->stats);
                st = fail(result, &ctx, "CVode", flag, tret, SCARA_E_NOT_CONVERGED);
                goto done;
            }
            t = tout;
            while (seg.t0 + (double)m * out_dt <= tout + TIME_EPS)
            {
                m++;
            }
            while (extra < opts->n_extra && opts->extra_times[extra] <= tout + TIME_EPS)
            {
                extra++;
            }
            scara_sim_point_t p;
            if (at_end)
            {
                segment_t after = seg;
                if (s + 1 < n_seg)
                {
                    get_segment(&ctx, drive, opts, s + 1, &after);
                }
                make_point(&ctx, t, yd, &seg, &after, 1, &p);
            }
            else
            {
                make_point(&ctx, t, yd, &seg, &seg, 0, &p);
            }
            if (at_end && s + 1 == n_motion)
            {
                result->end_motion = p;
            }
            result->end_settle = p;
            if (observer != NULL && observer(&p, user) != 0)
            {
                result->stopped = 1;
                add_stats(mem, &result->stats);
                goto done;
            }
            if (at_end)
            {
                break;
            }
        }
    }
    add_stats(mem, &result->stats);
#undef CHECK

done:
    result->stats.rhs_evals += ctx.jac_rhs_evals;
    result->stats.sim_time = t;
    cvode_close(&cv);
    result->stats.wall_time = monotonic_seconds() - wall0;
    return st;
}

/* ---- stepping ----------------------------------------------------------------------------- */

struct scara_sim_stepper
{
    sim_ctx_t ctx;
    cvode_t cv;
    scara_robot_t robot; /* copies: the caller's may go away */
    scara_motor_t motors[SCARA_MAX_JOINTS];
    double t;
    int started;              /* a step has been taken since the last (re)initialisation */
    scara_sim_stats_t banked; /* statistics of closed integration spans (before ReInit) */
    scara_sim_result_t result;
    double wall0;
};

scara_status_t scara_sim_stepper_create(const scara_robot_t *robot, const scara_motor_t motors[],
                                        const scara_real_t q0[], const scara_real_t i0[],
                                        const scara_sim_opts_t *opts, scara_sim_stepper_t **stepper)
{
    if (stepper == NULL)
    {
        return SCARA_E_ARG;
    }
    *stepper = NULL;
    scara_status_t st = check_plant(robot, motors, q0, i0, opts);
    if (st != SCARA_OK)
    {
        return st;
    }
    scara_sim_stepper_t *s = calloc(1, sizeof *s);
    if (s == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    s->wall0 = monotonic_seconds();
    s->robot = *robot;
    memcpy(s->motors, motors, sizeof(scara_motor_t) * robot->n_joints);
    ctx_init(&s->ctx, &s->robot, s->motors);
    s->ctx.seg.t0 = 0.0;
    s->ctx.seg.t1 = 0.0;
    s->ctx.seg.phase = SCARA_SIM_PHASE_MOTION;
    st = cvode_open(&s->ctx, opts, q0, i0, &s->cv, &s->result);
    if (st != SCARA_OK)
    {
        free(s);
        return st;
    }
    *stepper = s;
    return SCARA_OK;
}

static void stepper_segment(const scara_sim_stepper_t *s, const double u[], double t1, segment_t *seg)
{
    memset(seg, 0, sizeof *seg);
    seg->t0 = s->t;
    seg->t1 = t1;
    seg->phase = SCARA_SIM_PHASE_MOTION;
    for (unsigned j = 0; j < s->ctx.n; ++j)
    {
        seg->u0[j] = u[j];
    }
}

double scara_sim_stepper_time(const scara_sim_stepper_t *s)
{
    return s != NULL ? s->t : 0.0;
}

scara_status_t scara_sim_stepper_point(scara_sim_stepper_t *s, const double u_next[], scara_sim_point_t *p)
{
    if (s == NULL || u_next == NULL || p == NULL)
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < s->ctx.n; ++j)
    {
        if (!isfinite(u_next[j]))
        {
            return SCARA_E_NONFINITE;
        }
    }
    segment_t right;
    stepper_segment(s, u_next, s->t, &right);
    segment_t left = s->ctx.seg; /* the voltage applied until now (0 V before the first step) */
    left.t1 = s->t;
    make_point(&s->ctx, s->t, N_VGetArrayPointer(s->cv.y), s->started || s->t > 0 ? &left : NULL, &right, 1,
               p);
    return SCARA_OK;
}

scara_status_t scara_sim_stepper_step(scara_sim_stepper_t *s, const double u[], double t1,
                                      scara_sim_point_t *end)
{
    if (s == NULL || u == NULL || !(isfinite(t1) && t1 > s->t))
    {
        return SCARA_E_ARG;
    }
    for (unsigned j = 0; j < s->ctx.n; ++j)
    {
        if (!isfinite(u[j]))
        {
            return SCARA_E_NONFINITE;
        }
    }
    segment_t seg;
    stepper_segment(s, u, t1, &seg);
    int flag = 0;
    if (s->started && segments_differ(s->ctx.n, &s->ctx.seg, &seg))
    {
        add_stats(s->cv.mem, &s->banked);
        flag = CVodeReInit(s->cv.mem, s->t, s->cv.y);
        if (flag < 0)
        {
            return fail(&s->result, &s->ctx, "CVodeReInit", flag, s->t, SCARA_E_INTERNAL);
        }
        s->banked.restarts++;
    }
    else if (!s->started && s->t > 0)
    {
        /* never happens: the first step starts at t = 0 */
        return SCARA_E_INTERNAL;
    }
    s->ctx.seg = seg;
    s->started = 1;
    flag = CVodeSetStopTime(s->cv.mem, t1);
    if (flag < 0)
    {
        return fail(&s->result, &s->ctx, "CVodeSetStopTime", flag, s->t, SCARA_E_INTERNAL);
    }
    s->banked.segments++;
    double tret = s->t;
    flag = CVode(s->cv.mem, t1, s->cv.y, &tret, CV_NORMAL);
    if (flag < 0)
    {
        return fail(&s->result, &s->ctx, "CVode", flag, tret, SCARA_E_NOT_CONVERGED);
    }
    s->t = t1;
    if (end != NULL)
    {
        make_point(&s->ctx, t1, N_VGetArrayPointer(s->cv.y), &seg, &seg, 1, end);
    }
    return SCARA_OK;
}

scara_status_t scara_sim_stepper_stats(const scara_sim_stepper_t *s, scara_sim_stats_t *stats)
{
    if (s == NULL || stats == NULL)
    {
        return SCARA_E_ARG;
    }
    *stats = s->banked;
    if (s->started)
    {
        add_stats(s->cv.mem, stats);
    }
    stats->rhs_evals += s->ctx.jac_rhs_evals;
    stats->sim_time = s->t;
    stats->wall_time = monotonic_seconds() - s->wall0;
    return SCARA_OK;
}

const scara_sim_result_t *scara_sim_stepper_failure(const scara_sim_stepper_t *s)
{
    return s != NULL ? &s->result : NULL;
}

void scara_sim_stepper_free(scara_sim_stepper_t *s)
{
    if (s == NULL)
    {
        return;
    }
    cvode_close(&s->cv);
    free(s);
}

/* ---- helpers ------------------------------------------------------------------------------ */

void scara_sim_rest_current(const scara_robot_t *robot, const scara_motor_t motors[], const scara_real_t q[],
                            scara_real_t i0[])
{
    scara_real_t zero[SCARA_MAX_JOINTS] = {0}, tau[SCARA_MAX_JOINTS], tau_dot[SCARA_MAX_JOINTS];
    scara_dyn_inverse(robot, q, zero, zero, zero, tau, tau_dot);
    for (unsigned j = 0; j < robot->n_joints; ++j)
    {
        i0[j] = tau[j] / (motors[j].gear * motors[j].kt);
    }
}

double scara_sim_energy_residual(const scara_sim_point_t *p0, const scara_sim_point_t *p)
{
    const double stored0 = p0->e_kin + p0->e_pot + p0->e_ind;
    const double stored = p->e_kin + p->e_pot + p->e_ind;
    return (p->e_in - p0->e_in) - (p->e_copper - p0->e_copper) - (p->e_friction - p0->e_friction) -
           (p->e_contact - p0->e_contact) - (stored - stored0);
}

double scara_sim_path_nearest(const scara_path_t *path, int planar, const double p[3], double *gamma)
{
    const double gf = path->gamma_f;
    const unsigned dims = planar ? 2u : 3u;
    double g = fmin(fmax(*gamma, 0.0), gf);
    scara_real_t r[SCARA_PATH_ORDERS][3];
    for (int it = 0; it < 50; ++it)
    {
        scara_path_eval(path, g, r);
        double f = 0, r1r1 = 0, dr2 = 0;
        for (unsigned k = 0; k < dims; ++k)
        {
            double d = r[0][k] - p[k];
            f += d * r[1][k];
            r1r1 += r[1][k] * r[1][k];
            dr2 += d * r[2][k];
        }
        if (!(r1r1 > 0))
        {
            break;
        }
        double fp = r1r1 + dr2;
        if (!(fp > 0.1 * r1r1))
        {
            fp = r1r1; /* Gauss-Newton where the curvature term would spoil descent */
        }
        double step = -f / fp;
        const double max_step = 0.05 * gf;
        step = fmax(fmin(step, max_step), -max_step);
        double gn = fmin(fmax(g + step, 0.0), gf);
        if (gn == g)
        {
            break;
        }
        g = gn;
        if (fabs(step) <= 1e-14 * (1.0 + gf))
        {
            break;
        }
    }
    scara_path_eval(path, g, r);
    double d2 = 0;
    for (unsigned k = 0; k < dims; ++k)
    {
        d2 += (r[0][k] - p[k]) * (r[0][k] - p[k]);
    }
    *gamma = g;
    return sqrt(d2);
}

scara_status_t scara_sim_perturb_parse(const char *spec, scara_sim_perturb_t *perturb, char *err,
                                       size_t errlen)
{
    static const char *const keys[] = {"inertia", "friction", "contact", "R", "L", "Kt", "Kb", "Km"};
    if (spec == NULL || perturb == NULL)
    {
        return SCARA_E_ARG;
    }
    scara_sim_perturb_t out;
    memset(&out, 0, sizeof out);
    double *fields[] = {&out.inertia, &out.friction, &out.contact, &out.r, &out.l, &out.kt, &out.kb, &out.km};
    const char *s = spec;
    while (*s != '\0')
    {
        const char *eq = strchr(s, '=');
        if (eq == NULL)
        {
            if (err != NULL && errlen > 0)
            {
                (void)snprintf(err, errlen, "perturbation \"%s\": expected key=+N%%", s);
            }
            return SCARA_E_FORMAT;
        }
        size_t klen = (size_t)(eq - s);
        int which = -1;
        for (size_t k = 0; k < sizeof keys / sizeof keys[0]; ++k)
        {
            if (strlen(keys[k]) == klen && strncmp(keys[k], s, klen) == 0)
            {
                which = (int)k;
            }
        }
        if (which < 0)
        {
            if (err != NULL && errlen > 0)
            {
                (void)snprintf(err, errlen,
                               "perturbation key \"%.*s\" unknown (inertia friction contact R L Kt Kb Km)",
                               (int)klen, s);
            }
            return SCARA_E_FORMAT;
        }
        char *end = NULL;
        errno = 0;
        double v = strtod(eq + 1, &end);
        if (end == eq + 1 || *end != '%' || errno != 0 || !isfinite(v) || v <= -100.0)
        {
            if (err != NULL && errlen > 0)
            {
                (void)snprintf(err, errlen,
                               "perturbation of %s: expected a signed percentage above -100, e.g. +10%%",
                               keys[which]);
            }
            return SCARA_E_FORMAT;
        }
        *fields[which] = v / 100.0;
        s = end + 1;
        if (*s == ',')
        {
            ++s;
            if (*s == '\0')
            {
                if (err != NULL && errlen > 0)
                {
                    (void)snprintf(err, errlen, "perturbation: trailing comma");
                }
                return SCARA_E_FORMAT;
            }
        }
        else if (*s != '\0')
        {
            if (err != NULL && errlen > 0)
            {
                (void)snprintf(err, errlen, "perturbation: expected ',' after %s", keys[which]);
            }
            return SCARA_E_FORMAT;
        }
    }
    *perturb = out;
    return SCARA_OK;
}

void scara_sim_perturb_apply(const scara_sim_perturb_t *perturb, scara_robot_t *robot, scara_motor_t motors[])
{
    const double fi = 1.0 + perturb->inertia, ff = 1.0 + perturb->friction;
    robot->zz1r *= fi;
    robot->zz2 *= fi;
    robot->l1mx2 *= fi;
    robot->l1my2 *= fi;
    robot->m3 *= fi;
    robot->mu *= 1.0 + perturb->contact;
    for (unsigned j = 0; j < robot->n_joints; ++j)
    {
        robot->ia[j] *= fi;
        robot->fv[j] *= ff;
        robot->fs[j] *= ff;
        motors[j].r *= 1.0 + perturb->r;
        motors[j].l *= 1.0 + perturb->l;
        motors[j].kt *= (1.0 + perturb->kt) * (1.0 + perturb->km);
        motors[j].kb *= (1.0 + perturb->kb) * (1.0 + perturb->km);
    }
}
