/* scara-plan: plan the fastest motion along a task's path and write the voltage table.
 *
 * usage: scara-plan TASK.json -o OUTDIR [--method auto|thesis] [--grid M] [--control-points K]
 *                   [--quiet]
 * Writes OUTDIR/plan.json, table.vtab, table.csv, trajectory.csv (each replaced atomically;
 * nothing is written unless planning succeeded). Progress goes to stderr.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "atomic_file.h"
#include "cli_exit.h"
#include "cli_task.h"
#include "scara_plan.h"
#include "scara_task.h"
#include "scara_vtab.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: scara-plan TASK.json -o OUTDIR [--method auto|thesis] [--grid M]\n"
            "                  [--control-points K] [--quiet]\n"
            "Plans the minimum-time motion along the task's path under its limits and writes\n"
            "OUTDIR/plan.json, table.vtab (voltage table, lib/vtab/README.md), table.csv and\n"
            "trajectory.csv. --method and --grid override the task's planner section;\n"
            "--control-points sets the B-spline size of the auto method (default 60).\n"
            "exit codes: 0 planned, 1 usage, 2 invalid task file, 3 path refused (unreachable or\n"
            "near-singular), 4 infeasible limits, 5 not converged, 6 I/O error\n");
}

typedef struct
{
    int quiet;
    unsigned last;
} progress_ctx_t;

static void progress(void *ctx, const scara_plan_progress_t *p)
{
    progress_ctx_t *c = ctx;
    if (c->quiet || p->iteration < c->last + 10)
    {
        return;
    }
    c->last = p->iteration;
    fprintf(stderr, "scara-plan: iteration %4u  round %u  tf %.5f s  worst violation %+.2e\n", p->iteration,
            p->round + 1, p->tf, p->worst_violation);
}

static int exit_code(scara_status_t st)
{
    if (st == SCARA_E_UNREACHABLE || st == SCARA_E_SINGULAR || st == SCARA_E_PATH)
    {
        return CLI_REFUSED_PATH;
    }
    return st == SCARA_E_INFEASIBLE ? CLI_INFEASIBLE : CLI_NOT_CONVERGED;
}

/* One output file, built in memory first. */
typedef struct
{
    const char *name;
    char *data;
    size_t len;
} output_t;

static FILE *open_buffer(output_t *o)
{
    o->data = NULL;
    o->len = 0;
    return open_memstream(&o->data, &o->len);
}

/* mkdir -p */
static int make_dirs(const char *path)
{
    char buf[4096];
    if (snprintf(buf, sizeof buf, "%s", path) >= (int)sizeof buf)
    {
        errno = ENAMETOOLONG;
        return -1;
    }
    for (char *p = buf + 1; *p != '\0'; ++p)
    {
        if (*p == '/')
        {
            *p = '\0';
            if (mkdir(buf, 0777) != 0 && errno != EEXIST)
            {
                return -1;
            }
            *p = '/';
        }
    }
    return mkdir(buf, 0777) != 0 && errno != EEXIST ? -1 : 0;
}

/* A JSON string: task names may hold quotes and backslashes (control characters are refused
 * by the task reader). */
static void json_string(FILE *f, const char *str)
{
    fputc('"', f);
    for (const char *c = str; *c != '\0'; ++c)
    {
        if (*c == '"' || *c == '\\')
        {
            fputc('\\', f);
        }
        fputc(*c, f);
    }
    fputc('"', f);
}

static void json_array(FILE *f, const double *v, unsigned n)
{
    fputc('[', f);
    for (unsigned j = 0; j < n; ++j)
    {
        if (isfinite(v[j]))
        {
            fprintf(f, "%s%.9g", j ? ", " : "", v[j]);
        }
        else
        {
            fprintf(f, "%snull", j ? ", " : "");
        }
    }
    fputc(']', f);
}

int main(int argc, char **argv)
{
    const char *task_file = NULL, *out_dir = NULL, *method = NULL;
    long grid = 0;
    long control_points = -1;
    progress_ctx_t pctx = {0, 0};
    for (int i = 1; i < argc; ++i)
    {
        const char *a = argv[i];
        if (strcmp(a, "-h") == 0 || strcmp(a, "--help") == 0)
        {
            usage(stdout);
            return CLI_OK;
        }
        else if (strcmp(a, "-o") == 0 && i + 1 < argc)
        {
            out_dir = argv[++i];
        }
        else if (strcmp(a, "--method") == 0 && i + 1 < argc)
        {
            method = argv[++i];
        }
        else if (strcmp(a, "--grid") == 0 && i + 1 < argc)
        {
            grid = strtol(argv[++i], NULL, 10);
        }
        else if (strcmp(a, "--control-points") == 0 && i + 1 < argc)
        {
            control_points = strtol(argv[++i], NULL, 10);
        }
        else if (strcmp(a, "--quiet") == 0)
        {
            pctx.quiet = 1;
        }
        else if (a[0] != '-' && task_file == NULL)
        {
            task_file = a;
        }
        else
        {
            fprintf(stderr, "scara-plan: unexpected argument '%s'\n", a);
            usage(stderr);
            return CLI_USAGE;
        }
    }
    if (task_file == NULL || out_dir == NULL)
    {
        usage(stderr);
        return CLI_USAGE;
    }
    static scara_task_t task;
    int loaded = cli_load_task(task_file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    scara_status_t st = SCARA_OK;
    scara_plan_problem_t *pr = &task.problem;
    scara_plan_settings_t *opts = &pr->settings;
    if (control_points >= 0)
    {
        opts->control_points = control_points > SCARA_PLAN_MAX_COEF ? 0u : (unsigned)control_points;
    }
    if (method != NULL)
    {
        if (strcmp(method, "auto") == 0)
        {
            opts->method = SCARA_METHOD_AUTO;
        }
        else if (strcmp(method, "thesis") == 0)
        {
            opts->method = SCARA_METHOD_THESIS;
        }
        else
        {
            fprintf(stderr, "scara-plan: --method must be auto or thesis\n");
            return CLI_USAGE;
        }
    }
    if (grid != 0)
    {
        if (grid < 10 || grid > 200000)
        {
            fprintf(stderr, "scara-plan: --grid must be in 10..200000\n");
            return CLI_USAGE;
        }
        opts->grid = (unsigned)grid;
    }
    if (opts->control_points < 10 || opts->control_points > SCARA_PLAN_MAX_COEF)
    {
        fprintf(stderr, "scara-plan: --control-points must be in 10..%u\n", SCARA_PLAN_MAX_COEF);
        return CLI_USAGE;
    }
    opts->progress = progress;
    opts->progress_ctx = &pctx;
    const char *method_name = opts->method == SCARA_METHOD_THESIS ? "thesis" : "auto";
    if (!pctx.quiet)
    {
        fprintf(stderr, "scara-plan: %s: method %s, grid %u, check grid x%u\n", task.name, method_name,
                opts->grid, opts->dense_factor);
    }
    static scara_plan_result_t res;
    st = scara_plan_solve(pr, &res);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", task_file, res.message);
        return exit_code(st);
    }

    /* ---- outputs, all in memory first ---- */
    const unsigned n = pr->robot.n_joints;
    const double dt = opts->table_dt, tf = res.profile.tf;
    const uint32_t n_samples = (uint32_t)ceil(tf / dt - 1e-9);
    scara_jpath_t jp;
    (void)scara_jpath_init(&jp, &pr->robot, &pr->path, NULL);
    double *volts = malloc(sizeof(double) * n_samples * n);
    int16_t *codes = malloc(sizeof(int16_t) * n_samples * n);
    if (volts == NULL || codes == NULL || n_samples > SCARA_VTAB_MAX_SAMPLES)
    {
        fprintf(stderr, "%s: table of %u samples too large\n", task_file, n_samples);
        return CLI_IO;
    }
    if (scara_plan_table(pr, &jp, &res.profile, dt, n_samples, volts) != SCARA_OK)
    {
        fprintf(stderr, "%s: could not sample the voltage table\n", task_file);
        return CLI_IO;
    }
    scara_vtab_header_t hdr;
    memset(&hdr, 0, sizeof hdr);
    hdr.n_joints = (uint8_t)n;
    hdr.n_samples = n_samples;
    hdr.period_ns = (uint32_t)llround(dt * 1e9);
    double qerr[SCARA_MAX_JOINTS] = {0};
    const int16_t *cols[SCARA_MAX_JOINTS];
    for (unsigned j = 0; j < n; ++j)
    {
        double peak = 0.0;
        for (uint32_t k = 0; k < n_samples; ++k)
        {
            peak = fmax(peak, fabs(volts[(size_t)j * n_samples + k]));
        }
        /* 1 mV per LSB unless the voltage needs more than int16 holds at that step */
        hdr.lsb_uv[j] = peak * 1e6 / 32000.0 > 1000.0 ? (uint32_t)ceil(peak * 1e6 / 32000.0) : 1000u;
        st = scara_vtab_quantize(&volts[(size_t)j * n_samples], n_samples, hdr.lsb_uv[j],
                                 &codes[(size_t)j * n_samples], &qerr[j]);
        if (st != SCARA_OK)
        {
            fprintf(stderr, "%s: joint %u voltages cannot be encoded: %s\n", task_file, j + 1, scara_status_str(st));
            return CLI_IO;
        }
        cols[j] = &codes[(size_t)j * n_samples];
    }
    size_t vtab_cap = SCARA_VTAB_HEADER_SIZE + 2u * n * n_samples + SCARA_VTAB_CRC_SIZE, vtab_len = 0;
    uint8_t *vtab = malloc(vtab_cap);
    if (vtab == NULL || scara_vtab_write(&hdr, cols, vtab, vtab_cap, &vtab_len) != SCARA_OK)
    {
        fprintf(stderr, "%s: could not encode the voltage table\n", task_file);
        return CLI_IO;
    }

    output_t out[4] = {{"plan.json", NULL, 0}, {"table.vtab", NULL, 0}, {"table.csv", NULL, 0},
                       {"trajectory.csv", NULL, 0}};
    out[1].data = (char *)vtab;
    out[1].len = vtab_len;

    FILE *f = open_buffer(&out[2]);
    fprintf(f, "t");
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, ",U%u", j + 1);
    }
    fputc('\n', f);
    for (uint32_t k = 0; k < n_samples; ++k)
    {
        fprintf(f, "%.6f", k * dt);
        for (unsigned j = 0; j < n; ++j)
        {
            fprintf(f, ",%.6f", codes[(size_t)j * n_samples + k] * (hdr.lsb_uv[j] * 1e-6));
        }
        fputc('\n', f);
    }
    fclose(f);

    f = open_buffer(&out[3]);
    fprintf(f, "t,gamma,gamma_d,gamma_dd,gamma_ddd");
    static const char *const cols_name[5] = {"q", "qd", "qdd", "U", "I"};
    for (unsigned c = 0; c < 5; ++c)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            fprintf(f, ",%s%u", cols_name[c], j + 1);
        }
    }
    fputc('\n', f);
    for (uint32_t k = 0; k <= n_samples; ++k)
    {
        scara_plan_point_t p;
        scara_plan_point(pr, &jp, &res.profile, k * dt, &p);
        fprintf(f, "%.6f,%.17g,%.17g,%.17g,%.17g", k * dt, p.x[0], p.x[1], p.x[2], p.x[3]);
        const scara_real_t *vals[5] = {p.sample.q, p.sample.qd, p.sample.qdd, p.sample.u, p.sample.i};
        for (unsigned c = 0; c < 5; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                fprintf(f, ",%.12g", vals[c][j]);
            }
        }
        fputc('\n', f);
    }
    fclose(f);

    f = open_buffer(&out[0]);
    fprintf(f, "{\n  \"format\": \"scara-plan/1\",\n  \"task\": ");
    json_string(f, task.name);
    fprintf(f, ",\n  \"method\": \"%s\",\n", method_name);
    fprintf(f, "  \"status\": \"ok\",\n  \"tf\": %.9g,\n  \"tf_start\": %.9g,\n  \"iterations\": %u,\n", tf,
            res.tf_start, res.iterations);
    fprintf(f, "  \"rounds\": %u,\n  \"wall_s\": %.4f,\n  \"grid\": %u,\n  \"dense_grid\": %u,\n", res.rounds,
            res.wall_s, res.grid, res.dense_grid);
    fprintf(f, "  \"max_violation_grid\": %.6g,\n  \"max_violation_dense\": %.6g,\n", res.max_violation_grid,
            res.max_violation_dense);
    fprintf(f, "  \"max_violation_hold\": %.6g,\n  \"dI_hold_peak\": ",
            isfinite(res.max_violation_hold) ? res.max_violation_hold : -1.0);
    json_array(f, res.peak_di_hold, n);
    fprintf(f, ",\n");
    /* a joint that needs voltage to stay put at the end (gravity on scara_rrp's axis 3) drops
     * when the drive falls to 0 V after the table: say so */
    scara_plan_point_t end;
    scara_plan_point(pr, &jp, &res.profile, tf, &end);
    fprintf(f, "  \"warnings\": [");
    unsigned n_warn = 0;
    for (unsigned j = 0; j < n; ++j)
    {
        if (fabs(end.sample.u[j]) > 1e-3)
        {
            char w[200];
            snprintf(w, sizeof w, "joint %u needs %.3f V (%.3f A) to hold at the end; the drive plays 0 V after the "
                     "table, so without a brake or a hold it moves", j + 1, end.sample.u[j], end.sample.i[j]);
            fprintf(f, "%s\n    ", n_warn++ ? "," : "");
            json_string(f, w);
            if (!pctx.quiet)
            {
                fprintf(stderr, "scara-plan: warning: %s\n", w);
            }
        }
    }
    fprintf(f, "%s],\n", n_warn ? "\n  " : "");
    fprintf(f, "  \"active\": [");
    for (unsigned s = 0; s < res.n_spans; ++s)
    {
        fprintf(f, "%s\n    {\"limit\": \"%s\", \"joint\": %u, \"t0\": %.6g, \"t1\": %.6g}", s ? "," : "",
                scara_limit_name(res.spans[s].limit), res.spans[s].joint + 1, res.spans[s].t0, res.spans[s].t1);
    }
    fprintf(f, "%s],\n  \"peaks\": {", res.n_spans ? "\n  " : "");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        fprintf(f, "%s\n    \"%s\": ", k ? "," : "", scara_limit_name((scara_limit_kind_t)k));
        json_array(f, res.peak[k], n);
    }
    fprintf(f, "\n  },\n  \"limits\": {");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        fprintf(f, "%s\n    \"%s\": ", k ? "," : "", scara_limit_name((scara_limit_kind_t)k));
        json_array(f, res.limit[k], n);
    }
    fprintf(f, "\n  },\n  \"table\": {\"period_s\": %.9g, \"samples\": %u, \"lsb_uV\": [", dt, n_samples);
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, "%s%u", j ? ", " : "", hdr.lsb_uv[j]);
    }
    fprintf(f, "], \"quantisation_error_V\": ");
    json_array(f, qerr, n);
    fprintf(f, ", \"crc32c\": [");
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, "%s%u", j ? ", " : "", hdr.joint_crc[j]);
    }
    fprintf(f, "]},\n  \"profile\": {\"form\": \"%s\", \"gamma_f\": %.17g, \"degree\": %u, \"knots\": ",
            res.profile.phase ? "phase" : "time", res.profile.gamma_f, res.profile.degree);
    json_array(f, res.profile.knots, res.profile.n_coef + res.profile.degree + 1);
    fprintf(f, ", \"coef\": ");
    json_array(f, res.profile.coef, res.profile.n_coef);
    fprintf(f, "}\n}\n");
    fclose(f);

    if (make_dirs(out_dir) != 0)
    {
        fprintf(stderr, "%s: cannot create: %s\n", out_dir, strerror(errno));
        return CLI_IO;
    }
    int code = CLI_OK;
    for (unsigned i = 0; i < 4; ++i)
    {
        char path[4096], msg[512];
        snprintf(path, sizeof path, "%s/%s", out_dir, out[i].name);
        if (code == CLI_OK && atomic_write_file(path, out[i].data, out[i].len, msg, sizeof msg) != 0)
        {
            fprintf(stderr, "scara-plan: %s\n", msg);
            /* nothing half-written stays: remove what this run already wrote */
            for (unsigned k = 0; k < i; ++k)
            {
                snprintf(path, sizeof path, "%s/%s", out_dir, out[k].name);
                unlink(path);
            }
            code = CLI_IO;
        }
        free(out[i].data);
    }
    free(volts);
    free(codes);
    if (code == CLI_OK)
    {
        printf("%s: %s: tf = %.4f s (start %.4f s), %u iterations, %.3f s; check grid %u: worst %+.3f %%; "
               "table %u x %u samples at %.4g s\n",
               task.name, method_name, tf, res.tf_start, res.iterations, res.wall_s, res.dense_grid,
               100.0 * res.max_violation_dense, n, n_samples, dt);
    }
    return code;
}
