/* scara-plan: plan the fastest motion along a task's path and write the voltage table.
 *
 * usage: scara-plan TASK.json -o OUTDIR [--method auto|thesis] [--grid M] [--control-points K]
 *                   [--quiet] [--gap]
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
            "                  [--control-points K] [--quiet] [--gap]\n"
            "Plans the minimum-time motion along the task's path under its limits and writes\n"
            "OUTDIR/plan.json, table.vtab (voltage table, lib/vtab/README.md), table.csv and\n"
            "trajectory.csv. --method and --grid override the task's planner section;\n"
            "--control-points sets the B-spline size of the auto method (default 60).\n"
            "--gap also plans with 4/3 and 5/3 of the coefficients and prints the plan's gap to\n"
            "its own K -> infinity extrapolation (auto method; three plans).\n"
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

int main(int argc, char **argv)
{
    const char *task_file = NULL, *out_dir = NULL, *method = NULL;
    long grid = 0;
    long control_points = -1;
    progress_ctx_t pctx = {0, 0};
    int want_gap = 0;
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
        else if (strcmp(a, "--gap") == 0)
        {
            want_gap = 1;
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

    static scara_plan_files_t files;
    st = scara_plan_render(task.name, pr, &res, &files);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", task_file, files.message);
        return CLI_IO;
    }
    for (unsigned w = 0; w < files.n_warnings && !pctx.quiet; ++w)
    {
        fprintf(stderr, "scara-plan: warning: %s\n", files.warnings[w]);
    }
    const unsigned n = pr->robot.n_joints;
    const double dt = opts->table_dt, tf = res.profile.tf;
    if (make_dirs(out_dir) != 0)
    {
        fprintf(stderr, "%s: cannot create: %s\n", out_dir, strerror(errno));
        return CLI_IO;
    }
    int code = CLI_OK;
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        char path[4096], msg[512];
        snprintf(path, sizeof path, "%s/%s", out_dir, files.file[i].name);
        if (code == CLI_OK && atomic_write_file(path, files.file[i].data, files.file[i].len, msg, sizeof msg) != 0)
        {
            fprintf(stderr, "scara-plan: %s\n", msg);
            /* nothing half-written stays: remove what this run already wrote */
            for (unsigned k = 0; k < i; ++k)
            {
                snprintf(path, sizeof path, "%s/%s", out_dir, files.file[k].name);
                unlink(path);
            }
            code = CLI_IO;
        }
    }
    scara_plan_files_free(&files);
    if (code == CLI_OK)
    {
        printf("%s: %s: tf = %.4f s (start %.4f s), %u iterations, %.3f s; check grid %u: worst %+.3f %%; "
               "table %u x %u samples at %.4g s\n",
               task.name, method_name, tf, res.tf_start, res.iterations, res.wall_s, res.dense_grid,
               100.0 * res.max_violation_dense, n, files.n_samples, dt);
    }
    if (code == CLI_OK && want_gap)
    {
        static scara_plan_gap_t gap;
        opts->progress = NULL;
        if (scara_plan_gap(pr, &gap) != SCARA_OK)
        {
            fprintf(stderr, "scara-plan: --gap: %s\n", gap.message);
            code = exit_code(gap.status);
        }
        else
        {
            printf("%s: gap %+.3f %% to t_f(K -> inf) = %.6f s (K = %u, %u, %u: t_f = %.6f, %.6f, %.6f s; %s)\n",
                   task.name, 100.0 * gap.gap, gap.tf_inf, gap.k[0], gap.k[1], gap.k[2], gap.tf[0], gap.tf[1],
                   gap.tf[2], gap.monotone ? "power law" : "not a power law in K: the shortest level");
        }
    }
    return code;
}
