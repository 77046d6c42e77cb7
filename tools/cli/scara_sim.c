/* scara-sim: replay a voltage table on the simulated arm (lib/sim, SUNDIALS CVODE).
 *
 *   scara-sim TASK.json TABLE.vtab -o OUTDIR [--plan TRAJECTORY.csv] [--perturb SPEC]
 *             [--hold zoh|linear] [--settle SECONDS] [--settle-voltage auto|zero|last]
 *             [--open-loop] [--encoder-cpr N] [--rtol X] [--max-steps N] [--tol-mm X]
 *             [--csv-every K] [--check]
 *
 * The arm starts at rest at the path start (IK of r(0)), with the currents that hold it there.
 *   Version-1 table (or --open-loop): the table is played as the drive plays it (zero-order
 *     hold, 0 V after the last sample); a settle phase (0.5 s) follows at 0 V, except for
 *     scara_rrp's joint 3, which carries gravity: there the last sample is held ("auto"), a
 *     reporting aid, not what the drive does.
 *   Version-2 table: closed loop. Every joint's drive core (firmware/core, the drives' own
 *     code, tools/cosim) runs at every tick against the plant, which is stepped one tick at a
 *     time (scara_sim_stepper): the drive reads the encoder (floor of q in counts of
 *     2 pi / (counts_per_rev gear)), applies sat(U_ff + feedback of the previous tick) and
 *     after the table holds the last reference; the settle phase is that hold.
 * Writes OUTDIR/sim.json (metrics) and OUTDIR/sim.csv (time series) as one set (both new, or
 * the old ones left as they were) and prints one verdict line:
 *   sim: max distance to path X mm, final error Y mm: PASS (tolerance 0.1 mm)
 * X is the largest distance of the tip from the path curve during the table, Y the larger of the
 * tip's distance from r(gamma_f) at the table's end and after settling. With --plan, the
 * time-aligned tip error against the plan is added to the line and to the verdict; in closed
 * loop, the hold error (largest tip distance from r(gamma_f) while holding) and the drives'
 * state too. Peaks count as within a limit up to the planner's tolerance (scara_plan.h).
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "cli.h"
#include "cli_task.h"
#include "scara_cosim.h"
#include "scara_kin.h"
#include "scara_plan.h"
#include "scara_sim.h"
#include "scara_task.h"
#include "scara_vtab.h"

#define TABLE_FILE_MAX                                                                                       \
    (SCARA_VTAB_V2_HEADER_SIZE + 4u * SCARA_VTAB_MAX_JOINTS * SCARA_VTAB_MAX_SAMPLES + SCARA_VTAB_CRC_SIZE)
#define PLAN_FILE_MAX (512u * 1024u * 1024u)
#define MATCH_EPS     1e-9 /* s: a plan row and an output point at the same time */
#define SETTLE_ROWS_MAX                                                                                      \
    5000u /* output points of the open-loop settle phase: bounds the work
                                 whatever the table's period (a 1 ns period once meant 5e8) */

/* Read a whole file (at most max bytes; more is an error). Returns 0, -1 (i/o, errno), -2 (too big). */
static int read_file(const char *path, size_t max, unsigned char **data, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL)
    {
        return -1;
    }
    size_t cap = 1u << 16, n = 0;
    unsigned char *p = malloc(cap);
    while (p != NULL)
    {
        if (n == cap)
        {
            if (cap > max)
            {
                break;
            }
            unsigned char *np = realloc(p, 2 * cap);
            if (np == NULL)
            {
                break;
            }
            p = np;
            cap *= 2;
        }
        size_t k = fread(p + n, 1, cap - n, f);
        n += k;
        if (k == 0)
        {
            break;
        }
    }
    int bad = p == NULL || ferror(f);
    fclose(f);
    if (bad)
    {
        free(p);
        return -1;
    }
    if (n > max)
    {
        free(p);
        return -2;
    }
    *data = p;
    *len = n;
    return 0;
}

static cJSON *num(double v)
{
    return isfinite(v) ? cJSON_CreateNumber(v) : cJSON_CreateNull();
}

static void add_num(cJSON *o, const char *name, double v)
{
    cJSON_AddItemToObject(o, name, num(v));
}

static void add_vec(cJSON *o, const char *name, const double *v, unsigned n)
{
    cJSON *a = cJSON_CreateArray();
    for (unsigned j = 0; j < n; ++j)
    {
        cJSON_AddItemToArray(a, num(v[j]));
    }
    cJSON_AddItemToObject(o, name, a);
}

/* ---- the plan (planner's trajectory.csv) ---------------------------------------------------- */

typedef struct
{
    size_t rows;
    double *t, *gamma, *q; /* q: rows x 3, NaN where the file has no q column */
    int has_q;
} plan_t;

/* Column name normalised: "q_1", "q[1]", "Q1" all become "q1". */
static void norm_name(const char *s, size_t len, char *out, size_t cap)
{
    size_t k = 0;
    for (size_t i = 0; i < len && k + 1 < cap; ++i)
    {
        char ch = s[i];
        if (ch == ' ' || ch == '\t' || ch == '\r' || ch == '_' || ch == '[' || ch == ']' || ch == '"')
        {
            continue;
        }
        out[k++] = ch >= 'A' && ch <= 'Z' ? (char)(ch - 'A' + 'a') : ch;
    }
    out[k] = '\0';
}

/* Parse the plan; returns 0 or writes a reason to err. */
static int plan_parse(char *text, size_t len, unsigned n, plan_t *plan, char *err, size_t errlen)
{
    memset(plan, 0, sizeof *plan);
    char *end = text + len;
    char *line = text, *nl = memchr(line, '\n', (size_t)(end - line));
    if (nl == NULL)
    {
        snprintf(err, errlen, "no header line");
        return -1;
    }
    int col_t = -1, col_g = -1, col_q[SCARA_MAX_JOINTS] = {-1, -1, -1},
        col_q0[SCARA_MAX_JOINTS] = {-1, -1, -1};
    int ncol = 0;
    for (char *c = line; c <= nl; ++ncol)
    {
        char *e = c;
        while (e < nl && *e != ',')
        {
            ++e;
        }
        char name[32];
        norm_name(c, (size_t)(e - c), name, sizeof name);
        if (strcmp(name, "t") == 0)
        {
            col_t = ncol;
        }
        else if (strcmp(name, "gamma") == 0)
        {
            col_g = ncol;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            char want[16];
            snprintf(want, sizeof want, "q%u", j + 1);
            if (strcmp(name, want) == 0)
            {
                col_q[j] = ncol;
            }
            snprintf(want, sizeof want, "q%u", j);
            if (strcmp(name, want) == 0)
            {
                col_q0[j] = ncol;
            }
        }
        c = e + 1;
    }
    if (col_t < 0 || col_g < 0)
    {
        snprintf(err, errlen, "the header has no column %s", col_t < 0 ? "t" : "gamma");
        return -1;
    }
    if (col_q0[0] >= 0) /* joints numbered from 0 */
    {
        memcpy(col_q, col_q0, sizeof col_q);
    }
    plan->has_q = 1;
    for (unsigned j = 0; j < n; ++j)
    {
        plan->has_q = plan->has_q && col_q[j] >= 0;
    }
    size_t cap_rows = 1024;
    plan->t = malloc(cap_rows * sizeof(double));
    plan->gamma = malloc(cap_rows * sizeof(double));
    plan->q = malloc(cap_rows * 3 * sizeof(double));
    size_t lineno = 1;
    for (line = nl + 1; line < end; line = nl + 1)
    {
        ++lineno;
        nl = memchr(line, '\n', (size_t)(end - line));
        if (nl == NULL)
        {
            nl = end;
        }
        if (nl == line || (nl == line + 1 && *line == '\r'))
        {
            continue;
        }
        if (plan->rows == cap_rows)
        {
            cap_rows *= 2;
            plan->t = realloc(plan->t, cap_rows * sizeof(double));
            plan->gamma = realloc(plan->gamma, cap_rows * sizeof(double));
            plan->q = realloc(plan->q, cap_rows * 3 * sizeof(double));
        }
        if (plan->t == NULL || plan->gamma == NULL || plan->q == NULL)
        {
            snprintf(err, errlen, "out of memory");
            return -1;
        }
        size_t r = plan->rows;
        plan->q[3 * r] = plan->q[3 * r + 1] = plan->q[3 * r + 2] = (double)NAN;
        int got_t = 0, got_g = 0;
        char *c = line;
        for (int col = 0; c <= nl && c < end + 1; ++col)
        {
            char *e = c;
            while (e < nl && *e != ',')
            {
                ++e;
            }
            char field[64];
            size_t fl = (size_t)(e - c) < sizeof field - 1 ? (size_t)(e - c) : sizeof field - 1;
            memcpy(field, c, fl);
            field[fl] = '\0';
            int wanted = col == col_t || col == col_g;
            for (unsigned j = 0; j < n; ++j)
            {
                wanted = wanted || col == col_q[j];
            }
            if (wanted)
            {
                char *fe = NULL;
                double v = strtod(field, &fe);
                while (*fe == ' ' || *fe == '\r')
                {
                    ++fe;
                }
                if (fe == field || *fe != '\0' || !isfinite(v))
                {
                    snprintf(err, errlen, "line %zu, column %d: \"%s\" is not a finite number", lineno,
                             col + 1, field);
                    return -1;
                }
                if (col == col_t)
                {
                    plan->t[r] = v;
                    got_t = 1;
                }
                if (col == col_g)
                {
                    plan->gamma[r] = v;
                    got_g = 1;
                }
                for (unsigned j = 0; j < n; ++j)
                {
                    if (col == col_q[j])
                    {
                        plan->q[3 * r + j] = v;
                    }
                }
            }
            c = e + 1;
        }
        if (!got_t || !got_g)
        {
            snprintf(err, errlen, "line %zu: too few columns", lineno);
            return -1;
        }
        if (r > 0 && !(plan->t[r] > plan->t[r - 1]))
        {
            snprintf(err, errlen, "line %zu: t is not increasing", lineno);
            return -1;
        }
        plan->rows++;
    }
    if (plan->rows == 0)
    {
        snprintf(err, errlen, "no data rows");
        return -1;
    }
    return 0;
}

/* ---- the observer: metrics while the simulation runs ---------------------------------------- */

typedef struct
{
    const scara_task_t *task;
    unsigned n;
    int planar;
    double tf;
    double target[3];               /* r(gamma_f) */
    double q_end[SCARA_MAX_JOINTS]; /* IK of r(gamma_f) */
    /* path distance */
    double gamma_near, dist_max, dist_t_max, dist_sq_int, dist_prev, t_prev, dist_at_tf;
    double gamma_at_tf;
    int have_prev;
    /* peaks over [0, tf] */
    double pk_u[SCARA_MAX_JOINTS], pk_i[SCARA_MAX_JOINTS], pk_di[SCARA_MAX_JOINTS], pk_qd[SCARA_MAX_JOINTS];
    double q_lo[SCARA_MAX_JOINTS], q_hi[SCARA_MAX_JOINTS];
    /* after the table (settle, or the closed-loop hold) */
    double hold_tip_max, hold_q_max[SCARA_MAX_JOINTS], hold_pk_u[SCARA_MAX_JOINTS];
    double hold_pk_i[SCARA_MAX_JOINTS];
    /* plan */
    const plan_t *plan;
    size_t plan_idx, plan_matched;
    double plan_max, plan_t_max, plan_sq, plan_final, plan_q_max[SCARA_MAX_JOINTS];
    /* csv */
    cli_buf_t *csv;
    unsigned long csv_every, count;
    const double *loop_e; /* closed loop: the drives' errors at this point (NULL open loop) */
} obs_t;

static void tip_of(const obs_t *o, const double q[], double r[3])
{
    scara_real_t rr[3];
    scara_kin_fk(&o->task->problem.robot, q, rr);
    r[0] = rr[0];
    r[1] = rr[1];
    r[2] = o->planar ? 0.0 : rr[2];
}

static void observe_plan(obs_t *o, const scara_sim_point_t *p, const double tip[3])
{
    const plan_t *pl = o->plan;
    while (o->plan_idx < pl->rows && pl->t[o->plan_idx] < p->t - MATCH_EPS)
    {
        o->plan_idx++; /* a row the simulation did not reach (t < 0) */
    }
    if (!(o->plan_idx < pl->rows && fabs(pl->t[o->plan_idx] - p->t) <= MATCH_EPS))
    {
        return;
    }
    scara_real_t r[SCARA_PATH_ORDERS][3];
    scara_path_eval(&o->task->problem.path, pl->gamma[o->plan_idx], r);
    double e2 = 0;
    for (unsigned k = 0; k < (o->planar ? 2u : 3u); ++k)
    {
        e2 += (tip[k] - r[0][k]) * (tip[k] - r[0][k]);
    }
    const double e = sqrt(e2);
    if (e > o->plan_max)
    {
        o->plan_max = e;
        o->plan_t_max = p->t;
    }
    o->plan_sq += e2;
    o->plan_final = e;
    if (pl->has_q)
    {
        for (unsigned j = 0; j < o->n; ++j)
        {
            o->plan_q_max[j] = fmax(o->plan_q_max[j], fabs(p->q[j] - pl->q[3 * o->plan_idx + j]));
        }
    }
    o->plan_matched++;
    o->plan_idx++;
}

static int observe(const scara_sim_point_t *p, void *user)
{
    obs_t *o = user;
    const unsigned n = o->n;
    double tip[3];
    tip_of(o, p->q, tip);
    double dist = scara_sim_path_nearest(&o->task->problem.path, o->planar, tip, &o->gamma_near);
    if (p->phase == SCARA_SIM_PHASE_MOTION)
    {
        if (dist > o->dist_max)
        {
            o->dist_max = dist;
            o->dist_t_max = p->t;
        }
        if (o->have_prev)
        {
            o->dist_sq_int += 0.5 * (dist * dist + o->dist_prev * o->dist_prev) * (p->t - o->t_prev);
        }
        o->have_prev = 1;
        o->dist_prev = dist;
        o->t_prev = p->t;
        if (fabs(p->t - o->tf) <= MATCH_EPS)
        {
            o->dist_at_tf = dist;
            o->gamma_at_tf = o->gamma_near;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            o->pk_u[j] =
                fmax(o->pk_u[j], fmax(fabs(p->u_left[j]), p->t < o->tf - MATCH_EPS ? fabs(p->u[j]) : 0));
            o->pk_i[j] = fmax(o->pk_i[j], fabs(p->i[j]));
            o->pk_di[j] =
                fmax(o->pk_di[j], fmax(fabs(p->di_left[j]), p->t < o->tf - MATCH_EPS ? fabs(p->di[j]) : 0));
            o->pk_qd[j] = fmax(o->pk_qd[j], fabs(p->qd[j]));
            o->q_lo[j] = fmin(o->q_lo[j], p->q[j]);
            o->q_hi[j] = fmax(o->q_hi[j], p->q[j]);
        }
    }
    else
    {
        double d2 = 0;
        for (unsigned k = 0; k < 3u; ++k)
        {
            d2 += (tip[k] - o->target[k]) * (tip[k] - o->target[k]);
        }
        o->hold_tip_max = fmax(o->hold_tip_max, sqrt(d2));
        for (unsigned j = 0; j < n; ++j)
        {
            o->hold_q_max[j] = fmax(o->hold_q_max[j], fabs(p->q[j] - o->q_end[j]));
            o->hold_pk_u[j] = fmax(o->hold_pk_u[j], fmax(fabs(p->u_left[j]), fabs(p->u[j])));
            o->hold_pk_i[j] = fmax(o->hold_pk_i[j], fabs(p->i[j]));
        }
    }
    if (o->plan != NULL)
    {
        observe_plan(o, p, tip);
    }
    if (o->csv != NULL && (o->count % o->csv_every == 0 || fabs(p->t - o->tf) <= MATCH_EPS))
    {
        cli_buf_printf(o->csv, "%.9f", p->t);
        const double *cols[] = {p->q, p->qd, p->i, p->u};
        for (size_t c = 0; c < 4; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                cli_buf_printf(o->csv, ",%.15g", cols[c][j]);
            }
        }
        cli_buf_printf(o->csv, ",%.12g,%.12g,%.12g,%.6e,%d", tip[0], tip[1], tip[2], dist, p->phase);
        for (unsigned j = 0; o->loop_e != NULL && j < n; ++j)
        {
            cli_buf_printf(o->csv, ",%.6e", o->loop_e[j]);
        }
        cli_buf_printf(o->csv, "\n");
    }
    o->count++;
    return 0;
}

/* ---- JSON pieces ---------------------------------------------------------------------------- */

static cJSON *energy_json(const scara_sim_point_t *p0, const scara_sim_point_t *p)
{
    cJSON *e = cJSON_CreateObject();
    add_num(e, "t_s", p->t);
    add_num(e, "electrical_in_J", p->e_in - p0->e_in);
    add_num(e, "copper_loss_J", p->e_copper - p0->e_copper);
    add_num(e, "friction_dissipation_J", p->e_friction - p0->e_friction);
    add_num(e, "contact_dissipation_J", p->e_contact - p0->e_contact);
    add_num(e, "kinetic_change_J", p->e_kin - p0->e_kin);
    add_num(e, "potential_change_J", p->e_pot - p0->e_pot);
    add_num(e, "inductive_change_J", p->e_ind - p0->e_ind);
    double res = scara_sim_energy_residual(p0, p);
    double scale = fabs(p->e_in - p0->e_in) + fabs(p->e_copper - p0->e_copper) +
                   fabs(p->e_friction - p0->e_friction) + fabs(p->e_contact - p0->e_contact) +
                   fabs(p->e_kin - p0->e_kin) + fabs(p->e_pot - p0->e_pot) + fabs(p->e_ind - p0->e_ind);
    add_num(e, "residual_J", res);
    add_num(e, "relative_residual", scale > 0 ? res / scale : 0.0);
    return e;
}

/* The planner's tolerance on a limit (scara_plan_settings_default: one number, stated once). */
static double limit_tolerance(void)
{
    scara_plan_settings_t s;
    scara_plan_settings_default(&s);
    return s.tolerance;
}

/* Peak, limit, ratio and, where it is over, by how much; "within" up to the planner's
 * tolerance, the same judgement the planner makes. Returns whether all are within. */
static int add_peak(cJSON *peaks, const char *name, const double *value, const scara_real_t *limit,
                    unsigned n)
{
    cJSON *o = cJSON_CreateObject();
    double lim[SCARA_MAX_JOINTS], ratio[SCARA_MAX_JOINTS], over[SCARA_MAX_JOINTS];
    const double tol = limit_tolerance();
    int ok = 1;
    for (unsigned j = 0; j < n; ++j)
    {
        lim[j] = limit[j];
        ratio[j] = isfinite(lim[j]) ? value[j] / lim[j] : (double)NAN;
        over[j] = ratio[j] > 1.0 ? ratio[j] - 1.0 : 0.0;
        ok = ok && !(ratio[j] > 1.0 + tol);
    }
    add_vec(o, "peak", value, n);
    add_vec(o, "limit", lim, n);
    add_vec(o, "ratio", ratio, n);
    add_vec(o, "over_by", over, n);
    cJSON_AddBoolToObject(o, "within", ok);
    add_num(o, "tolerance", tol);
    cJSON_AddItemToObject(peaks, name, o);
    return ok;
}

/* ---- the command line ----------------------------------------------------------------------- */

typedef struct
{
    const char *task_file, *table_file, *outdir, *plan_file, *perturb_spec, *settle_voltage;
    scara_sim_opts_t opts;
    double tol_mm;
    unsigned long csv_every;
    unsigned long encoder_cpr;
    int open_loop, check;
} args_t;

/* Returns CLI_CONTINUE to go on, else the exit code (--help, usage errors). */
static int parse_args(int argc, char **argv, args_t *a)
{
    static const char *const holds[] = {"zoh", "linear", NULL};
    static const char *const settles[] = {"auto", "zero", "last", NULL};
    static const char *const operands[] = {"TASK.json", "TABLE.vtab"};
    static const int codes[] = {CLI_OK,           CLI_USAGE,         CLI_INVALID_INPUT,
                                CLI_REFUSED_PATH, CLI_NOT_CONVERGED, CLI_IO,
                                CLI_CHECK_FAILED, CLI_INTERNAL,      -1};
    int hold = 0, settle = 0;
    long max_steps = 100000, csv_every = 1, cpr = SCARA_COSIM_DEFAULT_CPR;
    double settle_time = 0.5, rtol = 1e-9, tol_mm = 0.1;
    memset(a, 0, sizeof *a);
    a->perturb_spec = "";
    const cli_opt_t opts[] = {
        {"out", 'o', CLI_ARG_STRING, "OUTDIR", "the folder for sim.json and sim.csv (created)", &a->outdir, 0,
         0, 0, NULL, 1, NULL},
        {"plan", 0, CLI_ARG_STRING, "TRAJECTORY.csv",
         "the planner's trajectory.csv: adds the time-aligned error", &a->plan_file, 0, 0, 0, NULL, 0, NULL},
        {"perturb", 0, CLI_ARG_STRING, "SPEC",
         "model errors, e.g. inertia=+10%,friction=-20%,R=+5%,Kt=-5% (keys inertia\n"
         "friction contact R L Kt Kb Km; Km = Kt and Kb together), or combined "
         "=\n" SCARA_SIM_PERTURB_COMBINED,
         &a->perturb_spec, 0, 0, 0, NULL, 0, NULL},
        {"hold", 0, CLI_ARG_CHOICE, "MODE",
         "open loop: zoh as the drive (default), or linear between midpoints", &hold, 0, 0, 0, holds, 0,
         NULL},
        {"settle", 0, CLI_ARG_REAL, "SECONDS",
         "simulated after the table (default 0.5; closed loop: the hold)", &settle_time, 0, 1e4, 0, NULL, 0,
         NULL},
        {"settle-voltage", 0, CLI_ARG_CHOICE, "WHICH",
         "open loop: auto (default: 0 V, but the last sample on scara_rrp's\ngravity joint 3), zero, or last "
         "on every "
         "joint",
         &settle, 0, 0, 0, settles, 0, NULL},
        {"open-loop", 0, CLI_ARG_FLAG, NULL,
         "play a version-2 table's feed-forward open loop (for comparison)", &a->open_loop, 0, 0, 0, NULL, 0,
         NULL},
        {"encoder-cpr", 0, CLI_ARG_INT, "N",
         "closed loop: encoder counts per motor revolution (default 16384)", &cpr, 1, 2147483647.0, 0, NULL,
         0, NULL},
        {"rtol", 0, CLI_ARG_REAL, "X",
         "CVODE relative tolerance (default 1e-9; the absolute ones scale with it)", &rtol, 0, 1e-2, 1, NULL,
         0, NULL},
        {"max-steps", 0, CLI_ARG_INT, "N", "CVODE steps allowed per segment (default 100000)", &max_steps, 1,
         1e9, 0, NULL, 0, NULL},
        {"tol-mm", 0, CLI_ARG_REAL, "X", "verdict tolerance, mm (default 0.1)", &tol_mm, 0, 1e6, 1, NULL, 0,
         NULL},
        {"csv-every", 0, CLI_ARG_INT, "K", "write every K-th output point to sim.csv (default 1)", &csv_every,
         1, 1e9, 0, NULL, 0, NULL},
        {"check", 0, CLI_ARG_FLAG, NULL, "exit 7 when the verdict is FAIL (the outputs are written anyway)",
         &a->check, 0, 0, 0, NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        "scara-sim",
        "TASK.json TABLE.vtab -o OUTDIR [options]",
        "Simulates the arm of TASK.json playing TABLE.vtab (SUNDIALS CVODE, BDF) and writes\n"
        "OUTDIR/sim.json and OUTDIR/sim.csv as one set; prints a one-line verdict. A version-1\n"
        "table plays open loop as the drive plays it; a version-2 table plays in closed loop\n"
        "through the drive cores themselves, tick by tick, against the plant (lib/sim/README.md).\n",
        opts,
        (unsigned)(sizeof opts / sizeof opts[0]),
        operands,
        2,
        2,
        codes};
    char **ops = NULL;
    int n_ops = 0;
    int rc = cli_parse(&spec, argc, argv, &ops, &n_ops);
    if (rc != CLI_CONTINUE)
    {
        return rc;
    }
    a->task_file = ops[0];
    a->table_file = ops[1];
    a->settle_voltage = settles[settle];
    scara_sim_opts_default(&a->opts);
    a->opts.hold = hold == 0 ? SCARA_SIM_HOLD_ZOH : SCARA_SIM_HOLD_LINEAR;
    a->opts.settle_time = settle_time;
    const double k = rtol / a->opts.rtol;
    a->opts.rtol = rtol;
    a->opts.atol_q *= k;
    a->opts.atol_qd *= k;
    a->opts.atol_i *= k;
    a->opts.atol_energy *= k;
    a->opts.max_steps = max_steps;
    a->tol_mm = tol_mm;
    a->csv_every = (unsigned long)csv_every;
    a->encoder_cpr = (unsigned long)cpr;
    return CLI_CONTINUE;
}

/* ---- one run -------------------------------------------------------------------------------- */

typedef struct
{
    args_t a;
    scara_task_t *task;
    unsigned n;
    int planar, closed;
    scara_sim_perturb_t perturb;
    scara_jgeom_t g0, g1; /* path start and end in joint space */
    unsigned char *tbytes;
    size_t tlen;
    scara_vtab_header_t hdr;
    double *volts[SCARA_MAX_JOINTS]; /* open loop: the samples in volts */
    double period, tf;
    plan_t plan;
    scara_robot_t plant;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    scara_real_t i0[SCARA_MAX_JOINTS];
    int held; /* open loop: joints holding their last sample */
    cli_buf_t csv;
    obs_t obs;
    scara_sim_result_t res;      /* start, end_motion, end_settle, stats, failure */
    scara_cosim_report_t drives; /* closed loop: the drives' summary */
} run_t;

static int load_task_and_path(run_t *r)
{
    static scara_task_t task;
    int loaded = cli_load_task(r->a.task_file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    r->task = &task;
    r->n = task.problem.robot.n_joints;
    r->planar = task.problem.robot.model != SCARA_MODEL_RRP;
    scara_jpath_t jp;
    scara_real_t where = 0;
    scara_status_t st = scara_jpath_init(&jp, &task.problem.robot, &task.problem.path, &where);
    if (st == SCARA_OK)
    {
        st = scara_jpath_eval(&jp, 0, &r->g0);
    }
    if (st == SCARA_OK)
    {
        where = task.problem.path.gamma_f;
        st = scara_jpath_eval(&jp, task.problem.path.gamma_f, &r->g1);
    }
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: path refused at gamma = %.6f: %s\n", r->a.task_file, where,
                scara_status_str(st));
        return CLI_REFUSED_PATH;
    }
    return CLI_OK;
}

static int load_table(run_t *r)
{
    int rc = read_file(r->a.table_file, TABLE_FILE_MAX, &r->tbytes, &r->tlen);
    if (rc == -1)
    {
        fprintf(stderr, "%s: cannot read: %s\n", r->a.table_file, strerror(errno));
        return CLI_IO;
    }
    scara_status_t st = rc == -2 ? SCARA_E_FORMAT : scara_vtab_check(r->tbytes, r->tlen, &r->hdr);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: not a valid voltage table: %s\n", r->a.table_file, scara_status_str(st));
        return CLI_INVALID_INPUT;
    }
    if (r->hdr.n_joints != r->n)
    {
        fprintf(stderr, "%s: %u joints, but task %s has %u\n", r->a.table_file, (unsigned)r->hdr.n_joints,
                r->task->name, r->n);
        return CLI_INVALID_INPUT;
    }
    r->closed = r->hdr.version == SCARA_VTAB_VERSION_2 && !r->a.open_loop;
    r->period = (double)r->hdr.period_ns * 1e-9;
    r->tf = (double)r->hdr.n_samples * r->period;
    if (r->closed)
    {
        return CLI_OK; /* scara_cosim_run checks what the drives can play */
    }
    for (unsigned j = 0; j < r->n; ++j)
    {
        r->volts[j] = malloc(r->hdr.n_samples * sizeof(double));
        if (r->volts[j] == NULL)
        {
            fprintf(stderr, "scara-sim: out of memory\n");
            return CLI_IO;
        }
        for (uint32_t k = 0; k < r->hdr.n_samples; ++k)
        {
            r->volts[j][k] =
                (double)scara_vtab_sample(r->tbytes, &r->hdr, j, k) * (double)r->hdr.lsb_uv[j] * 1e-6;
        }
    }
    return CLI_OK;
}

static int load_plan(run_t *r)
{
    if (r->a.plan_file == NULL)
    {
        return CLI_OK;
    }
    unsigned char *pbytes = NULL;
    size_t plen = 0;
    int rc = read_file(r->a.plan_file, PLAN_FILE_MAX, &pbytes, &plen);
    if (rc == -1)
    {
        fprintf(stderr, "%s: cannot read: %s\n", r->a.plan_file, strerror(errno));
        return CLI_IO;
    }
    char perr[256] = "larger than 512 MB";
    int bad = rc == -2 || plan_parse((char *)pbytes, plen, r->n, &r->plan, perr, sizeof perr) != 0;
    free(pbytes);
    if (bad)
    {
        fprintf(stderr, "%s: %s\n", r->a.plan_file, perr);
        return CLI_INVALID_INPUT;
    }
    r->a.opts.extra_times = r->plan.t;
    r->a.opts.n_extra = r->plan.rows;
    return CLI_OK;
}

/* The simulated plant: the task's, perturbed; the arm starts at rest on the path. */
static void setup_plant(run_t *r)
{
    const int rrp = !r->planar;
    for (unsigned j = 0; j < r->n; ++j)
    {
        /* open loop, settle: auto = 0 V (the drive) on every joint but scara_rrp's joint 3,
         * which carries gravity and keeps its last sample (a reporting aid) */
        const int last = strcmp(r->a.settle_voltage, "last") == 0 ||
                         (strcmp(r->a.settle_voltage, "auto") == 0 && rrp && j == 2);
        r->a.opts.settle[j] = last ? SCARA_SIM_SETTLE_HOLD_LAST : SCARA_SIM_SETTLE_ZERO;
        r->held += last;
    }
    /* the settle phase's output points are bounded whatever the period */
    r->a.opts.out_dt = fmax(r->period, r->a.opts.settle_time / SETTLE_ROWS_MAX);
    r->plant = r->task->problem.robot;
    memcpy(r->motors, r->task->problem.motors, sizeof r->motors);
    scara_sim_perturb_apply(&r->perturb, &r->plant, r->motors);
    scara_sim_rest_current(&r->plant, r->motors, r->g0.q[0], r->i0);
}

static void setup_observer(run_t *r)
{
    static const char *const cols[] = {"q", "qd", "I", "U"};
    obs_t *o = &r->obs;
    cli_buf_printf(&r->csv, "t");
    for (size_t c = 0; c < 4; ++c)
    {
        for (unsigned j = 0; j < r->n; ++j)
        {
            cli_buf_printf(&r->csv, ",%s%u", cols[c], j + 1);
        }
    }
    cli_buf_printf(&r->csv, ",x,y,z,dist,phase");
    for (unsigned j = 0; r->closed && j < r->n; ++j)
    {
        cli_buf_printf(&r->csv, ",e%u", j + 1); /* the drive's position error at that tick */
    }
    cli_buf_printf(&r->csv, "\n");
    memset(o, 0, sizeof *o);
    o->task = r->task;
    o->n = r->n;
    o->planar = r->planar;
    o->tf = r->tf;
    o->plan = r->a.plan_file != NULL ? &r->plan : NULL;
    o->csv = &r->csv;
    o->csv_every = r->a.csv_every;
    o->dist_at_tf = (double)NAN;
    o->target[0] = r->g1.r[0][0];
    o->target[1] = r->g1.r[0][1];
    o->target[2] = r->planar ? 0.0 : r->g1.r[0][2];
    for (unsigned j = 0; j < r->n; ++j)
    {
        o->q_lo[j] = INFINITY;
        o->q_hi[j] = -INFINITY;
        o->q_end[j] = r->g1.q[0][j];
    }
}

static int report_integrator_failure(const scara_sim_result_t *res)
{
    fprintf(stderr, "scara-sim: integrator failure at t = %.9g s: %s returned %s (%d)%s%s\n", res->fail_time,
            res->failed_call, res->cvode_flag_name, res->cvode_flag, res->message[0] != '\0' ? "; " : "",
            res->message);
    return CLI_NOT_CONVERGED;
}

static int run_open_loop(run_t *r)
{
    scara_sim_drive_t drive = {{r->volts[0], r->volts[1], r->volts[2]}, r->n, r->hdr.n_samples, r->period};
    scara_status_t st =
        scara_sim_run(&r->plant, r->motors, r->g0.q[0], r->i0, &drive, &r->a.opts, observe, &r->obs, &r->res);
    if (st == SCARA_E_NOT_CONVERGED || st == SCARA_E_INTERNAL)
    {
        return report_integrator_failure(&r->res);
    }
    if (st != SCARA_OK)
    {
        fprintf(stderr, "scara-sim: simulation refused its input: %s\n", scara_status_str(st));
        return CLI_INVALID_INPUT;
    }
    return CLI_OK;
}

static int run_closed_loop(run_t *r)
{
    r->obs.loop_e = r->drives.e; /* the drives' errors at each point, for the CSV */
    scara_status_t st =
        scara_cosim_run(r->tbytes, r->tlen, &r->plant, r->motors, r->task->problem.motors, r->g0.q[0], r->i0,
                        (uint32_t)r->a.encoder_cpr, &r->a.opts, observe, &r->obs, &r->res, &r->drives);
    if (st == SCARA_E_NOT_CONVERGED)
    {
        return report_integrator_failure(&r->res);
    }
    if (st == SCARA_E_INTERNAL)
    {
        fprintf(stderr, "scara-sim: %s\n", r->drives.message);
        return CLI_NOT_CONVERGED;
    }
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", r->a.table_file, r->drives.message);
        return CLI_INVALID_INPUT;
    }
    return CLI_OK;
}

/* ---- results -------------------------------------------------------------------------------- */

typedef struct
{
    double tip_tf[3], tip_end[3], err_tf, err_end, final_err, plan_rms, tol;
    int pass, limits_ok;
    char verdict[384];
} summary_t;

static double tip_distance(const obs_t *o, const double q[], double tip[3])
{
    tip_of(o, q, tip);
    double d2 = 0;
    for (unsigned k = 0; k < 3; ++k)
    {
        d2 += (tip[k] - o->target[k]) * (tip[k] - o->target[k]);
    }
    return sqrt(d2);
}

static void summarise(const run_t *r, summary_t *s)
{
    const obs_t *o = &r->obs;
    memset(s, 0, sizeof *s);
    s->err_tf = tip_distance(o, r->res.end_motion.q, s->tip_tf);
    s->err_end = tip_distance(o, r->res.end_settle.q, s->tip_end);
    s->tol = r->a.tol_mm * 1e-3;
    s->final_err = fmax(s->err_tf, s->err_end);
    s->plan_rms = o->plan_matched > 0 ? sqrt(o->plan_sq / (double)o->plan_matched) : (double)NAN;
    s->pass = o->dist_max <= s->tol && s->final_err <= s->tol;
    char extra[192] = "";
    size_t used = 0;
    if (r->a.plan_file != NULL)
    {
        s->pass = s->pass && o->plan_max <= s->tol;
        used += (size_t)snprintf(extra + used, sizeof extra - used, ", time-aligned error %.4f mm",
                                 o->plan_max * 1e3);
    }
    if (r->closed)
    {
        s->pass = s->pass && o->hold_tip_max <= s->tol && r->drives.drives_ok;
        (void)snprintf(extra + used, sizeof extra - used, ", hold error %.4f mm%s", o->hold_tip_max * 1e3,
                       r->drives.drives_ok ? "" : ", a drive faulted");
    }
    snprintf(s->verdict, sizeof s->verdict,
             "sim%s: max distance to path %.4f mm, final error %.4f mm%s: %s (tolerance %g mm)",
             r->closed ? " (closed loop)" : "", o->dist_max * 1e3, s->final_err * 1e3, extra,
             s->pass ? "PASS" : "FAIL", r->a.tol_mm);
}

static void json_loop(cJSON *root, const run_t *r)
{
    cJSON *jl = cJSON_AddObjectToObject(root, "loop");
    cJSON_AddStringToObject(jl, "mode", r->closed ? "closed" : "open");
    if (!r->closed)
    {
        return;
    }
    add_num(jl, "encoder_counts_per_rev", (double)r->a.encoder_cpr);
    cJSON_AddStringToObject(jl, "encoder", "floor(q / (2 pi / (counts_per_rev gear)))");
    cJSON_AddStringToObject(jl, "delay", "one tick: feedback from the tick-k reading is applied at tick k+1");
    cJSON *ja = cJSON_AddArrayToObject(jl, "joints");
    for (unsigned j = 0; j < r->n; ++j)
    {
        const scara_vtab_loop_t *l = &r->hdr.loop[j];
        cJSON *o = cJSON_CreateObject();
        add_num(o, "joint", j + 1);
        add_num(o, "kp", (double)l->kp);
        add_num(o, "ki", (double)l->ki);
        add_num(o, "kd", (double)l->kd);
        add_num(o, "tau_d_s", (double)l->tau_d);
        add_num(o, "u_sat_V", l->u_sat_uv * 1e-6);
        add_num(o, "u_hold_V", l->u_hold * (double)r->hdr.lsb_uv[j] * 1e-6);
        add_num(o, "e_max", (double)l->e_max);
        cJSON_AddStringToObject(o, "safe_state", l->safe_state == SCARA_VTAB_SAFE_HOLD ? "hold" : "coast");
        const scara_cosim_joint_t *d = &r->drives.joint[j];
        add_num(o, "saturated_s", d->saturated_s);
        add_num(o, "error_peak", d->error_peak);
        cJSON_AddStringToObject(o, "drive_state", d->state);
        add_num(o, "fault", d->fault);
        cJSON_AddBoolToObject(o, "done_crc_matches", d->done_crc_ok);
        cJSON_AddItemToArray(ja, o);
    }
    cJSON_AddBoolToObject(jl, "drives_ok", r->drives.drives_ok);
}

static char *render_json(const run_t *r, const summary_t *s)
{
    const obs_t *o = &r->obs;
    const unsigned n = r->n;
    cJSON *root = cJSON_CreateObject();
    cJSON_AddStringToObject(root, "format", "scara-sim/1");
    cJSON_AddStringToObject(root, "task", r->task->name);
    cJSON_AddStringToObject(root, "task_file", r->a.task_file);
    cJSON_AddStringToObject(root, "table_file", r->a.table_file);
    cJSON *jt = cJSON_AddObjectToObject(root, "table");
    add_num(jt, "version", r->hdr.version);
    add_num(jt, "n_joints", n);
    add_num(jt, "n_samples", r->hdr.n_samples);
    add_num(jt, "period_s", r->period);
    add_num(jt, "duration_s", r->tf);
    cJSON *jo = cJSON_AddObjectToObject(root, "options");
    cJSON_AddStringToObject(jo, "hold", r->a.opts.hold == SCARA_SIM_HOLD_ZOH ? "zoh" : "linear");
    add_num(jo, "settle_time_s", r->a.opts.settle_time);
    cJSON *js = cJSON_AddArrayToObject(jo, "settle_voltage");
    for (unsigned j = 0; j < n; ++j)
    {
        cJSON_AddItemToArray(js, cJSON_CreateString(r->closed ? "drive hold"
                                                    : r->a.opts.settle[j] == SCARA_SIM_SETTLE_ZERO ? "zero"
                                                                                                   : "last"));
    }
    cJSON_AddStringToObject(jo, "perturb", r->a.perturb_spec);
    add_num(jo, "rtol", r->a.opts.rtol);
    cJSON *ja = cJSON_AddObjectToObject(jo, "atol");
    add_num(ja, "q", r->a.opts.atol_q);
    add_num(ja, "qd", r->a.opts.atol_qd);
    add_num(ja, "I", r->a.opts.atol_i);
    add_num(ja, "energy", r->a.opts.atol_energy);
    add_num(jo, "tolerance_m", s->tol);
    add_vec(jo, "initial_q", r->g0.q[0], n);
    add_vec(jo, "initial_I", r->i0, n);
    json_loop(root, r);

    cJSON *jd = cJSON_AddObjectToObject(root, "path_distance");
    add_num(jd, "max_m", o->dist_max);
    add_num(jd, "t_at_max_s", o->dist_t_max);
    add_num(jd, "rms_m", o->t_prev > 0 ? sqrt(o->dist_sq_int / o->t_prev) : 0.0);
    add_num(jd, "at_tf_m", o->dist_at_tf);
    add_num(jd, "gamma_nearest_at_tf", o->gamma_at_tf);
    add_num(jd, "gamma_f", r->task->problem.path.gamma_f);

    cJSON *jf = cJSON_AddObjectToObject(root, "final");
    add_vec(jf, "target", o->target, 3);
    add_vec(jf, "tip_at_tf", s->tip_tf, 3);
    add_num(jf, "error_at_tf_m", s->err_tf);
    add_vec(jf, "tip_after_settle", s->tip_end, 3);
    add_num(jf, "error_after_settle_m", s->err_end);
    add_num(jf, "settle_time_s", r->res.end_settle.t - r->res.end_motion.t);
    cJSON_AddStringToObject(jf, "settle_voltage",
                            r->closed      ? "the drives hold the last reference under the loop"
                            : r->held == 0 ? "0 V on every joint (as the drive after the table)"
                            : r->held == (int)n
                                ? "last sample held on every joint (not the drive's behaviour)"
                                : "0 V, but the last sample held on joint 3 (not the drive's "
                                  "behaviour: with 0 V the gravity axis falls)");
    add_vec(jf, "qd_at_tf", r->res.end_motion.qd, n);
    add_vec(jf, "qd_after_settle", r->res.end_settle.qd, n);

    cJSON *jh = cJSON_AddObjectToObject(root, "hold");
    cJSON_AddStringToObject(jh, "over", "(t_f, t_f + settle]: after the table");
    add_num(jh, "duration_s", r->res.end_settle.t - r->res.end_motion.t);
    add_num(jh, "tip_error_max_m", o->hold_tip_max);
    add_vec(jh, "joint_error_max", o->hold_q_max, n);
    add_vec(jh, "U_peak", o->hold_pk_u, n);
    add_vec(jh, "I_peak", o->hold_pk_i, n);

    if (r->a.plan_file != NULL)
    {
        cJSON *jp2 = cJSON_AddObjectToObject(root, "plan");
        cJSON_AddStringToObject(jp2, "file", r->a.plan_file);
        add_num(jp2, "rows", (double)r->plan.rows);
        add_num(jp2, "rows_compared", (double)o->plan_matched);
        add_num(jp2, "tip_error_max_m", o->plan_max);
        add_num(jp2, "t_at_max_s", o->plan_t_max);
        add_num(jp2, "tip_error_rms_m", s->plan_rms);
        add_num(jp2, "tip_error_last_row_m", o->plan_final);
        if (r->plan.has_q)
        {
            add_vec(jp2, "joint_error_max", o->plan_q_max, n);
        }
    }

    cJSON *jk = cJSON_AddObjectToObject(root, "peaks");
    cJSON_AddStringToObject(jk, "over",
                            "[0, t_f]; U and dI include both one-sided limits at every sample boundary");
    const scara_limits_t *lim = &r->task->problem.limits;
    int ok = add_peak(jk, "U", o->pk_u, lim->u_max, n);
    ok = add_peak(jk, "I", o->pk_i, lim->i_max, n) && ok;
    ok = add_peak(jk, "dI", o->pk_di, lim->di_max, n) && ok;
    ok = add_peak(jk, "qd", o->pk_qd, lim->qd_max, n) && ok;
    double irms[SCARA_MAX_JOINTS];
    for (unsigned j = 0; j < n; ++j)
    {
        irms[j] = sqrt(r->res.end_motion.i2_int[j] / r->tf);
    }
    ok = add_peak(jk, "I_rms", irms, lim->i_rms_max, n) && ok;
    add_vec(jk, "q_min", o->q_lo, n);
    add_vec(jk, "q_max", o->q_hi, n);
    cJSON_AddBoolToObject(jk, "all_within", ok);

    cJSON *je = cJSON_AddObjectToObject(root, "energy");
    cJSON_AddStringToObject(je, "balance",
                            "electrical_in = copper_loss + friction + contact + change of (kinetic + "
                            "potential + inductive); exact for Kt = Kb");
    cJSON_AddItemToObject(je, "at_tf", energy_json(&r->res.start, &r->res.end_motion));
    cJSON_AddItemToObject(je, "at_end", energy_json(&r->res.start, &r->res.end_settle));

    const scara_sim_stats_t *st = &r->res.stats;
    cJSON *jc = cJSON_AddObjectToObject(root, "cvode");
    cJSON_AddStringToObject(jc, "method", "BDF, Newton, dense direct solver, finite-difference Jacobian");
    add_num(jc, "steps", (double)st->steps);
    add_num(jc, "rhs_evals", (double)st->rhs_evals);
    add_num(jc, "jac_evals", (double)st->jac_evals);
    add_num(jc, "err_test_fails", (double)st->err_test_fails);
    add_num(jc, "nonlin_iters", (double)st->nonlin_iters);
    add_num(jc, "nonlin_conv_fails", (double)st->nonlin_conv_fails);
    add_num(jc, "restarts", (double)st->restarts);
    add_num(jc, "segments", (double)st->segments);
    add_num(jc, "wall_time_s", st->wall_time);
    add_num(jc, "sim_time_s", st->sim_time);
    add_num(jc, "wall_per_sim_s", st->sim_time > 0 ? st->wall_time / st->sim_time : 0.0);

    cJSON *jv = cJSON_AddObjectToObject(root, "verdict");
    cJSON_AddBoolToObject(jv, "pass", s->pass);
    add_num(jv, "tolerance_m", s->tol);
    cJSON_AddStringToObject(jv, "line", s->verdict);

    char *json = cJSON_Print(root);
    cJSON_Delete(root);
    return json;
}

/* ---- outputs: sim.json and sim.csv as one set (cli.h: both new, or the old pair left) ---- */

static int write_outputs(const char *outdir, const char *json, size_t jlen, const char *csv, size_t clen)
{
    char path[2][4096];
    snprintf(path[0], sizeof path[0], "%s/sim.json", outdir);
    snprintf(path[1], sizeof path[1], "%s/sim.csv", outdir);
    const cli_file_t files[2] = {{path[0], json, jlen}, {path[1], csv, clen}};
    return cli_write_set("scara-sim", files, 2);
}

/* ---- main ----------------------------------------------------------------------------------- */

static void free_run(run_t *r)
{
    cli_buf_free(&r->csv);
    free(r->tbytes);
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        free(r->volts[j]);
    }
    free(r->plan.t);
    free(r->plan.gamma);
    free(r->plan.q);
}

int main(int argc, char **argv)
{
    static run_t r;
    memset(&r, 0, sizeof r);
    int code = parse_args(argc, argv, &r.a);
    if (code != CLI_CONTINUE)
    {
        return code;
    }
    char err[512];
    const char *spec =
        strcmp(r.a.perturb_spec, "combined") == 0 ? SCARA_SIM_PERTURB_COMBINED : r.a.perturb_spec;
    if (scara_sim_perturb_parse(spec, &r.perturb, err, sizeof err) != SCARA_OK)
    {
        fprintf(stderr, "scara-sim: --perturb: %s\n", err);
        return CLI_USAGE;
    }
    code = load_task_and_path(&r);
    code = code == CLI_OK ? load_table(&r) : code;
    code = code == CLI_OK ? load_plan(&r) : code;
    if (code == CLI_OK)
    {
        setup_plant(&r);
        setup_observer(&r);
        code = r.closed ? run_closed_loop(&r) : run_open_loop(&r);
    }
    summary_t s;
    char *json = NULL;
    if (code == CLI_OK)
    {
        summarise(&r, &s);
        json = render_json(&r, &s);
        if (json == NULL || r.csv.failed)
        {
            fprintf(stderr, "scara-sim: out of memory\n");
            code = CLI_INTERNAL;
        }
    }
    if (code == CLI_OK)
    {
        size_t jlen = strlen(json);
        json[jlen] = '\n'; /* cJSON's terminator becomes the final newline */
        code = write_outputs(r.a.outdir, json, jlen + 1, r.csv.len > 0 ? r.csv.p : "", r.csv.len);
    }
    if (code == CLI_OK)
    {
        printf("%s\n", s.verdict);
        if (r.a.check && !s.pass)
        {
            code = CLI_CHECK_FAILED;
        }
    }
    cJSON_free(json);
    free_run(&r);
    return code;
}
