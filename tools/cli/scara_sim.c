/* scara-sim: replay a voltage table on the simulated arm (lib/sim, SUNDIALS CVODE).
 *
 *   scara-sim TASK.json TABLE.vtab -o OUTDIR [--hold zoh|linear] [--perturb SPEC]
 *             [--plan TRAJECTORY.csv] [--settle SECONDS] [--settle-voltage auto|zero|last]
 *             [--rtol X] [--max-steps N] [--tol-mm X] [--csv-every K]
 *
 * The arm starts at rest at the path start (IK of r(0)), with the currents that hold it there,
 * and plays the table as the drive does (zero-order hold, 0 V after the last sample); then a
 * settle phase (0.5 s) follows, at 0 V, except for scara_rrp's joint 3, which carries gravity:
 * there the last sample is held ("auto"), which is a reporting aid, not what the drive does.
 * Writes OUTDIR/sim.json (metrics) and OUTDIR/sim.csv (time series), atomically, and prints one
 * verdict line:
 *   sim: max distance to path X mm, final error Y mm: PASS (tolerance 0.1 mm)
 * X is the largest distance of the tip from the path curve during the table, Y the larger of the
 * tip's distance from r(gamma_f) at the table's end and after settling. With --plan, the
 * time-aligned tip error against the plan is added to the line and to the verdict.
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <cjson/cJSON.h>

#include "atomic_file.h"
#include "cli_exit.h"
#include "cli_task.h"
#include "scara_kin.h"
#include "scara_sim.h"
#include "scara_task.h"
#include "scara_vtab.h"

#define TABLE_FILE_MAX (SCARA_VTAB_HEADER_SIZE + 2u * SCARA_VTAB_MAX_JOINTS * SCARA_VTAB_MAX_SAMPLES + SCARA_VTAB_CRC_SIZE)
#define PLAN_FILE_MAX (512u * 1024u * 1024u)
#define MATCH_EPS 1e-9 /* s: a plan row and an output point at the same time */

static void usage(FILE *f)
{
    fprintf(f,
            "usage: scara-sim TASK.json TABLE.vtab -o OUTDIR [--hold zoh|linear] [--perturb SPEC]\n"
            "                 [--plan TRAJECTORY.csv] [--settle SECONDS] [--settle-voltage auto|zero|last]\n"
            "                 [--rtol X] [--max-steps N] [--tol-mm X] [--csv-every K]\n"
            "Simulates the arm of TASK.json playing TABLE.vtab (SUNDIALS CVODE, BDF) and writes\n"
            "OUTDIR/sim.json and OUTDIR/sim.csv; prints a one-line verdict.\n"
            "  --hold         zoh (default, as the drive) or linear (between interval midpoints)\n"
            "  --perturb      model errors, e.g. inertia=+10%%,friction=-20%%,R=+5%%,Kt=-5%%\n"
            "                 (keys inertia friction contact R L Kt Kb Km; Km = Kt and Kb together)\n"
            "  --plan         the planner's trajectory.csv: adds the time-aligned tracking error\n"
            "  --settle       seconds simulated after the table (default 0.5)\n"
            "  --settle-voltage  auto (default: zero, but last on scara_rrp's gravity joint 3), zero,\n"
            "                 last (every joint)\n"
            "  --rtol         CVODE relative tolerance (default 1e-9; absolute ones scale with it)\n"
            "  --max-steps    CVODE steps allowed per segment (default 100000)\n"
            "  --tol-mm       verdict tolerance, mm (default 0.1)\n"
            "  --csv-every    write every K-th output point to sim.csv (default 1)\n"
            "exit codes: 0 ok (whatever the verdict), 1 usage, 2 invalid task, table or plan file,\n"
            "3 path refused, 5 integrator failure (CVODE's flag is printed), 6 file not readable or\n"
            "writable\n");
}

/* ---- small helpers -------------------------------------------------------------------------- */

typedef struct
{
    char *p;
    size_t len, cap;
    int failed;
} buf_t;

static void buf_printf(buf_t *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static void buf_printf(buf_t *b, const char *fmt, ...)
{
    while (!b->failed)
    {
        va_list ap;
        va_start(ap, fmt);
        int k = vsnprintf(b->p == NULL ? NULL : b->p + b->len, b->cap - b->len, fmt, ap);
        va_end(ap);
        if (k < 0)
        {
            b->failed = 1;
            return;
        }
        if (b->len + (size_t)k < b->cap)
        {
            b->len += (size_t)k;
            return;
        }
        size_t cap = b->cap == 0 ? 1u << 20 : 2 * b->cap;
        while (cap <= b->len + (size_t)k)
        {
            cap *= 2;
        }
        char *np = realloc(b->p, cap);
        if (np == NULL)
        {
            b->failed = 1;
            return;
        }
        b->p = np;
        b->cap = cap;
    }
}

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
    int col_t = -1, col_g = -1, col_q[SCARA_MAX_JOINTS] = {-1, -1, -1}, col_q0[SCARA_MAX_JOINTS] = {-1, -1, -1};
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
            char want[8];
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
    /* path distance */
    double gamma_near, dist_max, dist_t_max, dist_sq_int, dist_prev, t_prev, dist_at_tf;
    double gamma_at_tf;
    int have_prev;
    /* peaks over [0, tf] */
    double pk_u[SCARA_MAX_JOINTS], pk_i[SCARA_MAX_JOINTS], pk_di[SCARA_MAX_JOINTS], pk_qd[SCARA_MAX_JOINTS];
    double q_lo[SCARA_MAX_JOINTS], q_hi[SCARA_MAX_JOINTS];
    /* plan */
    const plan_t *plan;
    size_t plan_idx, plan_matched;
    double plan_max, plan_t_max, plan_sq, plan_final, plan_q_max[SCARA_MAX_JOINTS];
    /* csv */
    buf_t *csv;
    unsigned long csv_every, count;
} obs_t;

static void tip_of(const obs_t *o, const double q[], double r[3])
{
    scara_real_t rr[3];
    scara_kin_fk(&o->task->problem.robot, q, rr);
    r[0] = rr[0];
    r[1] = rr[1];
    r[2] = o->planar ? 0.0 : rr[2];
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
            o->pk_u[j] = fmax(o->pk_u[j], fmax(fabs(p->u_left[j]), p->t < o->tf - MATCH_EPS ? fabs(p->u[j]) : 0));
            o->pk_i[j] = fmax(o->pk_i[j], fabs(p->i[j]));
            o->pk_di[j] = fmax(o->pk_di[j], fmax(fabs(p->di_left[j]), p->t < o->tf - MATCH_EPS ? fabs(p->di[j]) : 0));
            o->pk_qd[j] = fmax(o->pk_qd[j], fabs(p->qd[j]));
            o->q_lo[j] = fmin(o->q_lo[j], p->q[j]);
            o->q_hi[j] = fmax(o->q_hi[j], p->q[j]);
        }
    }
    if (o->plan != NULL)
    {
        const plan_t *pl = o->plan;
        while (o->plan_idx < pl->rows && pl->t[o->plan_idx] < p->t - MATCH_EPS)
        {
            o->plan_idx++; /* a row the simulation did not reach (t < 0) */
        }
        if (o->plan_idx < pl->rows && fabs(pl->t[o->plan_idx] - p->t) <= MATCH_EPS)
        {
            scara_real_t r[SCARA_PATH_ORDERS][3];
            scara_path_eval(&o->task->problem.path, pl->gamma[o->plan_idx], r);
            double e2 = 0;
            for (unsigned k = 0; k < (o->planar ? 2u : 3u); ++k)
            {
                e2 += (tip[k] - r[0][k]) * (tip[k] - r[0][k]);
            }
            double e = sqrt(e2);
            if (e > o->plan_max)
            {
                o->plan_max = e;
                o->plan_t_max = p->t;
            }
            o->plan_sq += e2;
            o->plan_final = e;
            if (pl->has_q)
            {
                for (unsigned j = 0; j < n; ++j)
                {
                    o->plan_q_max[j] = fmax(o->plan_q_max[j], fabs(p->q[j] - pl->q[3 * o->plan_idx + j]));
                }
            }
            o->plan_matched++;
            o->plan_idx++;
        }
    }
    if (o->csv != NULL && (o->count % o->csv_every == 0 || fabs(p->t - o->tf) <= MATCH_EPS))
    {
        buf_printf(o->csv, "%.9f", p->t);
        const double *cols[] = {p->q, p->qd, p->i, p->u};
        for (size_t c = 0; c < 4; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                buf_printf(o->csv, ",%.15g", cols[c][j]);
            }
        }
        buf_printf(o->csv, ",%.12g,%.12g,%.12g,%.6e,%d\n", tip[0], tip[1], tip[2], dist, p->phase);
    }
    o->count++;
    return 0;
}

/* ---- main ----------------------------------------------------------------------------------- */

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

static void add_peak(cJSON *peaks, const char *name, const double *value, const scara_real_t *limit,
                     unsigned n)
{
    cJSON *o = cJSON_CreateObject();
    double lim[SCARA_MAX_JOINTS], ratio[SCARA_MAX_JOINTS];
    int ok = 1;
    for (unsigned j = 0; j < n; ++j)
    {
        lim[j] = limit[j];
        ratio[j] = isfinite(lim[j]) ? value[j] / lim[j] : (double)NAN;
        ok = ok && !(ratio[j] > 1.0);
    }
    add_vec(o, "peak", value, n);
    add_vec(o, "limit", lim, n);
    add_vec(o, "ratio", ratio, n);
    cJSON_AddBoolToObject(o, "within", ok);
    cJSON_AddItemToObject(peaks, name, o);
}

int main(int argc, char **argv)
{
    const char *task_file = NULL, *table_file = NULL, *outdir = NULL, *plan_file = NULL;
    const char *perturb_spec = "", *settle_voltage = "auto";
    scara_sim_opts_t opts;
    scara_sim_opts_default(&opts);
    double tol_mm = 0.1;
    unsigned long csv_every = 1;
    /* everything allocated, freed at "out" */
    unsigned char *tbytes = NULL;
    double *volts[SCARA_MAX_JOINTS] = {NULL, NULL, NULL};
    plan_t plan;
    memset(&plan, 0, sizeof plan);
    buf_t csv = {NULL, 0, 0, 0};
    cJSON *root = NULL;
    char *json = NULL;
    int exit_code = CLI_OK;
    for (int a = 1; a < argc; ++a)
    {
        const char *arg = argv[a];
        const int has_value = a + 1 < argc;
        char *end = NULL;
        if (strcmp(arg, "-h") == 0 || strcmp(arg, "--help") == 0)
        {
            usage(stdout);
            return CLI_OK;
        }
        if (arg[0] == '-' && !has_value)
        {
            fprintf(stderr, "scara-sim: %s needs a value\n", arg);
            return CLI_USAGE;
        }
        if (strcmp(arg, "-o") == 0)
        {
            outdir = argv[++a];
        }
        else if (strcmp(arg, "--plan") == 0)
        {
            plan_file = argv[++a];
        }
        else if (strcmp(arg, "--perturb") == 0)
        {
            perturb_spec = argv[++a];
        }
        else if (strcmp(arg, "--hold") == 0)
        {
            const char *v = argv[++a];
            if (strcmp(v, "zoh") == 0)
            {
                opts.hold = SCARA_SIM_HOLD_ZOH;
            }
            else if (strcmp(v, "linear") == 0)
            {
                opts.hold = SCARA_SIM_HOLD_LINEAR;
            }
            else
            {
                fprintf(stderr, "scara-sim: --hold: zoh or linear, not \"%s\"\n", v);
                return CLI_USAGE;
            }
        }
        else if (strcmp(arg, "--settle-voltage") == 0)
        {
            settle_voltage = argv[++a];
            if (strcmp(settle_voltage, "auto") != 0 && strcmp(settle_voltage, "zero") != 0 &&
                strcmp(settle_voltage, "last") != 0)
            {
                fprintf(stderr, "scara-sim: --settle-voltage: auto, zero or last\n");
                return CLI_USAGE;
            }
        }
        else if (strcmp(arg, "--settle") == 0 || strcmp(arg, "--rtol") == 0 || strcmp(arg, "--tol-mm") == 0)
        {
            double v = strtod(argv[++a], &end);
            int zero_ok = strcmp(arg, "--settle") == 0;
            if (*end != '\0' || !isfinite(v) || v < 0 || (!zero_ok && v == 0))
            {
                fprintf(stderr, "scara-sim: %s: bad number \"%s\"\n", arg, argv[a]);
                return CLI_USAGE;
            }
            if (strcmp(arg, "--settle") == 0)
            {
                opts.settle_time = v;
            }
            else if (strcmp(arg, "--rtol") == 0)
            {
                const double k = v / opts.rtol;
                opts.rtol = v;
                opts.atol_q *= k;
                opts.atol_qd *= k;
                opts.atol_i *= k;
                opts.atol_energy *= k;
            }
            else
            {
                tol_mm = v;
            }
        }
        else if (strcmp(arg, "--max-steps") == 0 || strcmp(arg, "--csv-every") == 0)
        {
            long v = strtol(argv[++a], &end, 10);
            if (*end != '\0' || v < 1)
            {
                fprintf(stderr, "scara-sim: %s: a positive integer\n", arg);
                return CLI_USAGE;
            }
            if (strcmp(arg, "--max-steps") == 0)
            {
                opts.max_steps = v;
            }
            else
            {
                csv_every = (unsigned long)v;
            }
        }
        else if (arg[0] != '-' && task_file == NULL)
        {
            task_file = arg;
        }
        else if (arg[0] != '-' && table_file == NULL)
        {
            table_file = arg;
        }
        else
        {
            usage(stderr);
            return CLI_USAGE;
        }
    }
    if (task_file == NULL || table_file == NULL || outdir == NULL)
    {
        usage(stderr);
        return CLI_USAGE;
    }
    scara_sim_perturb_t perturb;
    char err[512];
    if (scara_sim_perturb_parse(perturb_spec, &perturb, err, sizeof err) != SCARA_OK)
    {
        fprintf(stderr, "scara-sim: --perturb: %s\n", err);
        return CLI_USAGE;
    }

    /* task and path */
    static scara_task_t task;
    int loaded = cli_load_task(task_file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    scara_status_t st = SCARA_OK;
    const unsigned n = task.problem.robot.n_joints;
    scara_jpath_t jp;
    scara_real_t where = 0;
    st = scara_jpath_init(&jp, &task.problem.robot, &task.problem.path, &where);
    scara_jgeom_t g0, g1;
    if (st == SCARA_OK)
    {
        st = scara_jpath_eval(&jp, 0, &g0);
    }
    if (st == SCARA_OK)
    {
        st = scara_jpath_eval(&jp, task.problem.path.gamma_f, &g1);
        where = task.problem.path.gamma_f;
    }
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: path refused at gamma = %.6f: %s\n", task_file, where, scara_status_str(st));
        return CLI_REFUSED_PATH;
    }

    /* table */
    size_t tlen = 0;
    int rc = read_file(table_file, TABLE_FILE_MAX, &tbytes, &tlen);
    if (rc == -1)
    {
        fprintf(stderr, "%s: cannot read: %s\n", table_file, strerror(errno));
        return CLI_IO;
    }
    scara_vtab_header_t hdr;
    st = rc == -2 ? SCARA_E_FORMAT : scara_vtab_check(tbytes, tlen, &hdr);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: not a valid voltage table: %s\n", table_file, scara_status_str(st));
        return CLI_INVALID_TASK;
    }
    if (hdr.n_joints != n)
    {
        fprintf(stderr, "%s: %u joints, but task %s has %u\n", table_file, (unsigned)hdr.n_joints,
                task.name, n);
        return CLI_INVALID_TASK;
    }
    scara_sim_drive_t drive = {{NULL, NULL, NULL}, n, hdr.n_samples, (double)hdr.period_ns * 1e-9};
    for (unsigned j = 0; j < n; ++j)
    {
        volts[j] = malloc(hdr.n_samples * sizeof(double));
        if (volts[j] == NULL)
        {
            fprintf(stderr, "scara-sim: out of memory\n");
            return CLI_IO;
        }
        for (uint32_t k = 0; k < hdr.n_samples; ++k)
        {
            volts[j][k] = (double)scara_vtab_sample(tbytes, &hdr, j, k) * (double)hdr.lsb_uv[j] * 1e-6;
        }
        drive.volts[j] = volts[j];
    }
    const double tf = (double)hdr.n_samples * drive.period;

    /* plan */
    if (plan_file != NULL)
    {
        unsigned char *pbytes = NULL;
        size_t plen = 0;
        rc = read_file(plan_file, PLAN_FILE_MAX, &pbytes, &plen);
        if (rc == -1)
        {
            fprintf(stderr, "%s: cannot read: %s\n", plan_file, strerror(errno));
            return CLI_IO;
        }
        char perr[256] = "larger than 512 MB";
        if (rc == -2 || plan_parse((char *)pbytes, plen, n, &plan, perr, sizeof perr) != 0)
        {
            fprintf(stderr, "%s: %s\n", plan_file, perr);
            return CLI_INVALID_TASK;
        }
        free(pbytes);
        opts.extra_times = plan.t;
        opts.n_extra = plan.rows;
    }

    /* the simulated plant: the task's, perturbed; the arm starts at rest on the path */
    const int rrp = task.problem.robot.model == SCARA_MODEL_RRP;
    /* settle: auto = 0 V (the drive) on every joint but scara_rrp's joint 3, which carries
     * gravity and keeps its last sample (a reporting aid) */
    int held = 0;
    for (unsigned j = 0; j < n; ++j)
    {
        const int last = strcmp(settle_voltage, "last") == 0 ||
                         (strcmp(settle_voltage, "auto") == 0 && rrp && j == 2);
        opts.settle[j] = last ? SCARA_SIM_SETTLE_HOLD_LAST : SCARA_SIM_SETTLE_ZERO;
        held += last;
    }
    scara_robot_t plant = task.problem.robot;
    scara_motor_t motors[SCARA_MAX_JOINTS];
    memcpy(motors, task.problem.motors, sizeof motors);
    scara_sim_perturb_apply(&perturb, &plant, motors);
    scara_real_t i0[SCARA_MAX_JOINTS] = {0};
    scara_sim_rest_current(&plant, motors, g0.q[0], i0);

    if (mkdir(outdir, 0777) != 0 && errno != EEXIST)
    {
        fprintf(stderr, "%s: cannot create directory: %s\n", outdir, strerror(errno));
        return CLI_IO;
    }

    buf_printf(&csv, "t");
    static const char *const cols[] = {"q", "qd", "I", "U"};
    for (size_t c = 0; c < 4; ++c)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            buf_printf(&csv, ",%s%u", cols[c], j + 1);
        }
    }
    buf_printf(&csv, ",x,y,z,dist,phase\n");
    obs_t obs;
    memset(&obs, 0, sizeof obs);
    obs.task = &task;
    obs.n = n;
    obs.planar = !rrp;
    obs.tf = tf;
    obs.plan = plan_file != NULL ? &plan : NULL;
    obs.csv = &csv;
    obs.csv_every = csv_every;
    obs.dist_at_tf = (double)NAN;
    for (unsigned j = 0; j < n; ++j)
    {
        obs.q_lo[j] = INFINITY;
        obs.q_hi[j] = -INFINITY;
    }
    static scara_sim_result_t res;
    st = scara_sim_run(&plant, motors, g0.q[0], i0, &drive, &opts, observe, &obs, &res);
    if (st != SCARA_OK)
    {
        if (st == SCARA_E_NOT_CONVERGED || st == SCARA_E_INTERNAL)
        {
            fprintf(stderr, "scara-sim: integrator failure at t = %.9g s: %s returned %s (%d)%s%s\n",
                    res.fail_time, res.failed_call, res.cvode_flag_name, res.cvode_flag,
                    res.message[0] != '\0' ? "; " : "", res.message);
            exit_code = CLI_NOT_CONVERGED;
            goto out;
        }
        fprintf(stderr, "scara-sim: simulation refused its input: %s\n", scara_status_str(st));
        exit_code = CLI_INVALID_TASK;
        goto out;
    }

    /* final position errors */
    double target[3] = {g1.r[0][0], g1.r[0][1], obs.planar ? 0.0 : g1.r[0][2]};
    double tip_tf[3], tip_end[3], err_tf = 0, err_end = 0;
    tip_of(&obs, res.end_motion.q, tip_tf);
    tip_of(&obs, res.end_settle.q, tip_end);
    for (unsigned k = 0; k < 3; ++k)
    {
        err_tf += (tip_tf[k] - target[k]) * (tip_tf[k] - target[k]);
        err_end += (tip_end[k] - target[k]) * (tip_end[k] - target[k]);
    }
    err_tf = sqrt(err_tf);
    err_end = sqrt(err_end);
    const double tol = tol_mm * 1e-3;
    const double final_err = fmax(err_tf, err_end);
    const double plan_rms = obs.plan_matched > 0 ? sqrt(obs.plan_sq / (double)obs.plan_matched) : (double)NAN;
    int pass = obs.dist_max <= tol && final_err <= tol;
    char verdict[256];
    if (plan_file != NULL)
    {
        pass = pass && obs.plan_max <= tol;
        snprintf(verdict, sizeof verdict,
                 "sim: max distance to path %.4f mm, final error %.4f mm, time-aligned error %.4f mm: %s "
                 "(tolerance %g mm)",
                 obs.dist_max * 1e3, final_err * 1e3, obs.plan_max * 1e3, pass ? "PASS" : "FAIL", tol_mm);
    }
    else
    {
        snprintf(verdict, sizeof verdict, "sim: max distance to path %.4f mm, final error %.4f mm: %s (tolerance %g mm)",
                 obs.dist_max * 1e3, final_err * 1e3, pass ? "PASS" : "FAIL", tol_mm);
    }

    /* sim.json */
    root = cJSON_CreateObject();
    cJSON_AddStringToObject(root, "format", "scara-sim/1");
    cJSON_AddStringToObject(root, "task", task.name);
    cJSON_AddStringToObject(root, "task_file", task_file);
    cJSON_AddStringToObject(root, "table_file", table_file);
    cJSON *jt = cJSON_AddObjectToObject(root, "table");
    add_num(jt, "n_joints", n);
    add_num(jt, "n_samples", hdr.n_samples);
    add_num(jt, "period_s", drive.period);
    add_num(jt, "duration_s", tf);
    cJSON *jo = cJSON_AddObjectToObject(root, "options");
    cJSON_AddStringToObject(jo, "hold", opts.hold == SCARA_SIM_HOLD_ZOH ? "zoh" : "linear");
    add_num(jo, "settle_time_s", opts.settle_time);
    cJSON *js = cJSON_AddArrayToObject(jo, "settle_voltage");
    for (unsigned j = 0; j < n; ++j)
    {
        cJSON_AddItemToArray(js, cJSON_CreateString(opts.settle[j] == SCARA_SIM_SETTLE_ZERO ? "zero" : "last"));
    }
    cJSON_AddStringToObject(jo, "perturb", perturb_spec);
    add_num(jo, "rtol", opts.rtol);
    cJSON *ja = cJSON_AddObjectToObject(jo, "atol");
    add_num(ja, "q", opts.atol_q);
    add_num(ja, "qd", opts.atol_qd);
    add_num(ja, "I", opts.atol_i);
    add_num(ja, "energy", opts.atol_energy);
    add_num(jo, "tolerance_m", tol);
    add_vec(jo, "initial_q", g0.q[0], n);
    add_vec(jo, "initial_I", i0, n);

    cJSON *jd = cJSON_AddObjectToObject(root, "path_distance");
    add_num(jd, "max_m", obs.dist_max);
    add_num(jd, "t_at_max_s", obs.dist_t_max);
    add_num(jd, "rms_m", obs.t_prev > 0 ? sqrt(obs.dist_sq_int / obs.t_prev) : 0.0);
    add_num(jd, "at_tf_m", obs.dist_at_tf);
    add_num(jd, "gamma_nearest_at_tf", obs.gamma_at_tf);
    add_num(jd, "gamma_f", task.problem.path.gamma_f);

    cJSON *jf = cJSON_AddObjectToObject(root, "final");
    add_vec(jf, "target", target, 3);
    add_vec(jf, "tip_at_tf", tip_tf, 3);
    add_num(jf, "error_at_tf_m", err_tf);
    add_vec(jf, "tip_after_settle", tip_end, 3);
    add_num(jf, "error_after_settle_m", err_end);
    add_num(jf, "settle_time_s", res.end_settle.t - res.end_motion.t);
    cJSON_AddStringToObject(jf, "settle_voltage",
                            held == 0 ? "0 V on every joint (as the drive after the table)"
                            : held == (int)n ? "last sample held on every joint (not the drive's behaviour)"
                                             : "0 V, but the last sample held on joint 3 (not the drive's "
                                               "behaviour: with 0 V the gravity axis falls)");
    add_vec(jf, "qd_at_tf", res.end_motion.qd, n);
    add_vec(jf, "qd_after_settle", res.end_settle.qd, n);

    if (plan_file != NULL)
    {
        cJSON *jp2 = cJSON_AddObjectToObject(root, "plan");
        cJSON_AddStringToObject(jp2, "file", plan_file);
        add_num(jp2, "rows", (double)plan.rows);
        add_num(jp2, "rows_compared", (double)obs.plan_matched);
        add_num(jp2, "tip_error_max_m", obs.plan_max);
        add_num(jp2, "t_at_max_s", obs.plan_t_max);
        add_num(jp2, "tip_error_rms_m", plan_rms);
        add_num(jp2, "tip_error_last_row_m", obs.plan_final);
        if (plan.has_q)
        {
            add_vec(jp2, "joint_error_max", obs.plan_q_max, n);
        }
    }

    cJSON *jk = cJSON_AddObjectToObject(root, "peaks");
    cJSON_AddStringToObject(jk, "over", "[0, t_f]; U and dI include both one-sided limits at every sample boundary");
    add_peak(jk, "U", obs.pk_u, task.problem.limits.u_max, n);
    add_peak(jk, "I", obs.pk_i, task.problem.limits.i_max, n);
    add_peak(jk, "dI", obs.pk_di, task.problem.limits.di_max, n);
    add_peak(jk, "qd", obs.pk_qd, task.problem.limits.qd_max, n);
    double irms[SCARA_MAX_JOINTS];
    for (unsigned j = 0; j < n; ++j)
    {
        irms[j] = sqrt(res.end_motion.i2_int[j] / tf);
    }
    add_peak(jk, "I_rms", irms, task.problem.limits.i_rms_max, n);
    add_vec(jk, "q_min", obs.q_lo, n);
    add_vec(jk, "q_max", obs.q_hi, n);

    cJSON *je = cJSON_AddObjectToObject(root, "energy");
    cJSON_AddStringToObject(je, "balance",
                            "electrical_in = copper_loss + friction + contact + change of (kinetic + "
                            "potential + inductive); exact for Kt = Kb");
    cJSON_AddItemToObject(je, "at_tf", energy_json(&res.start, &res.end_motion));
    cJSON_AddItemToObject(je, "at_end", energy_json(&res.start, &res.end_settle));

    cJSON *jc = cJSON_AddObjectToObject(root, "cvode");
    cJSON_AddStringToObject(jc, "method", "BDF, Newton, dense direct solver, finite-difference Jacobian");
    add_num(jc, "steps", (double)res.stats.steps);
    add_num(jc, "rhs_evals", (double)res.stats.rhs_evals);
    add_num(jc, "jac_evals", (double)res.stats.jac_evals);
    add_num(jc, "err_test_fails", (double)res.stats.err_test_fails);
    add_num(jc, "nonlin_iters", (double)res.stats.nonlin_iters);
    add_num(jc, "nonlin_conv_fails", (double)res.stats.nonlin_conv_fails);
    add_num(jc, "restarts", (double)res.stats.restarts);
    add_num(jc, "segments", (double)res.stats.segments);
    add_num(jc, "wall_time_s", res.stats.wall_time);
    add_num(jc, "sim_time_s", res.stats.sim_time);
    add_num(jc, "wall_per_sim_s", res.stats.sim_time > 0 ? res.stats.wall_time / res.stats.sim_time : 0.0);

    cJSON *jv = cJSON_AddObjectToObject(root, "verdict");
    cJSON_AddBoolToObject(jv, "pass", pass);
    add_num(jv, "tolerance_m", tol);
    cJSON_AddStringToObject(jv, "line", verdict);

    json = cJSON_Print(root);
    if (json == NULL || csv.failed)
    {
        fprintf(stderr, "scara-sim: out of memory\n");
        exit_code = CLI_IO;
        goto out;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/sim.json", outdir);
    size_t jlen = strlen(json);
    json[jlen] = '\n'; /* cJSON's terminator becomes the final newline */
    if (atomic_write_file(path, json, jlen + 1, err, sizeof err) != 0)
    {
        fprintf(stderr, "%s\n", err);
        exit_code = CLI_IO;
        goto out;
    }
    snprintf(path, sizeof path, "%s/sim.csv", outdir);
    if (atomic_write_file(path, csv.p, csv.len, err, sizeof err) != 0)
    {
        fprintf(stderr, "%s\n", err);
        exit_code = CLI_IO;
        goto out;
    }
    printf("%s\n", verdict);

out:
    cJSON_free(json);
    cJSON_Delete(root);
    free(csv.p);
    free(tbytes);
    for (unsigned j = 0; j < n; ++j)
    {
        free(volts[j]);
    }
    free(plan.t);
    free(plan.gamma);
    free(plan.q);
    return exit_code;
}
