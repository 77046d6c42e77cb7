/* scara-plan: plan the fastest motion along a task's path and write the voltage table.
 *
 * usage: scara-plan TASK.json -o OUTDIR [--method auto|thesis] [--grid M] [--control-points K]
 *                   [--table-version 1|2] [--loop-bandwidth HZ]
 *                   [--quiet] [--gap]
 * Writes OUTDIR/plan.json, table.vtab, table.csv, trajectory.csv as one set (cli.h: all four
 * replaced, or none; nothing is written unless planning succeeded). Progress goes to stderr.
 */
#include <stdio.h>

#include "cli.h"
#include "cli_task.h"
#include "scara_plan.h"
#include "scara_task.h"
#include "scara_vtab.h"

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

static const char *const methods[] = {"auto", "thesis", NULL};
static const char *const operands[] = {"TASK.json"};
static const int exit_codes[] = {CLI_OK,           CLI_USAGE,      CLI_INVALID_INPUT,
                                 CLI_REFUSED_PATH, CLI_INFEASIBLE, CLI_NOT_CONVERGED,
                                 CLI_IO,           CLI_INTERNAL,   -1};

typedef struct
{
    const char *out_dir;
    long grid, control_points, table_version;
    double loop_bw;
    int method, quiet, cp_given, bw_given, want_gap;
} args_t;

static int run(void *ctx, char **ops, int n_ops)
{
    (void)n_ops; /* one: the spec says so */
    const args_t *arg = ctx;
    const char *task_file = ops[0];
    progress_ctx_t pctx = {arg->quiet, 0};
    static scara_task_t task;
    int loaded = cli_load_task(task_file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    scara_plan_problem_t *pr = &task.problem;
    scara_plan_settings_t *opt = &pr->settings;
    if (arg->cp_given)
    {
        opt->control_points = (unsigned)arg->control_points;
        opt->control_points_fixed = 1;
    }
    if (arg->method >= 0)
    {
        opt->method = arg->method == 1 ? SCARA_METHOD_THESIS : SCARA_METHOD_AUTO;
    }
    if (arg->grid != 0)
    {
        opt->grid = (unsigned)arg->grid;
    }
    opt->table_version = (unsigned)arg->table_version;
    if (arg->bw_given)
    {
        opt->loop_bandwidth_hz = arg->loop_bw;
    }
    opt->progress = progress;
    opt->progress_ctx = &pctx;
    const char *method_name = opt->method == SCARA_METHOD_THESIS ? "thesis" : "auto";
    if (!arg->quiet)
    {
        fprintf(stderr, "scara-plan: %s: method %s, grid %u, check grid x%u\n", task.name, method_name,
                opt->grid, opt->dense_factor);
    }
    static scara_plan_result_t res;
    static scara_plan_files_t files;
    /* solve and render in one call: the held-table check's table is the one written */
    scara_status_t st = scara_plan_solve_render(task.name, pr, &res, &files);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", task_file, res.status != SCARA_OK ? res.message : files.message);
        scara_plan_files_free(&files);
        return cli_exit_from_status(st);
    }
    for (unsigned w = 0; w < files.n_warnings && !arg->quiet; ++w)
    {
        fprintf(stderr, "scara-plan: warning: %s\n", files.warnings[w]);
    }
    /* the four files as one set: a failure on any leaves the previous plan as it was */
    cli_file_t set[SCARA_PLAN_N_FILES];
    char paths[SCARA_PLAN_N_FILES][4096];
    int code = CLI_OK;
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES && code == CLI_OK; ++i)
    {
        if (snprintf(paths[i], sizeof paths[i], "%s/%s", arg->out_dir, files.file[i].name) >=
            (int)sizeof paths[i])
        {
            cli_error("scara-plan", "%s: path too long", arg->out_dir);
            code = CLI_IO;
        }
        set[i] = (cli_file_t){paths[i], files.file[i].data, files.file[i].len};
    }
    if (code == CLI_OK)
    {
        code = cli_write_set("scara-plan", set, SCARA_PLAN_N_FILES);
    }
    const uint32_t n_samples = files.n_samples;
    scara_plan_files_free(&files);
    if (code == CLI_OK && !arg->quiet)
    {
        printf("%s: %s: tf = %.4f s (start %.4f s), %u iterations, %.3f s; check grid %u: worst %+.3f %%; "
               "table %u x %u samples at %.4g s\n",
               task.name, method_name, res.profile.tf, res.tf_start, res.iterations, res.wall_s,
               res.dense_grid, 100.0 * res.max_violation_dense, pr->robot.n_joints, n_samples, opt->table_dt);
    }
    if (code == CLI_OK && arg->want_gap)
    {
        static scara_plan_gap_t gap;
        opt->progress = NULL;
        /* the levels from the count the solve rounds started from (the automatic one unless
         * --control-points; scara_plan_gap finds it): the move to a finer basis and the refine
         * after them insert knots, so res.profile.n_coef may be larger than that count, and each
         * level goes through them likewise */
        if (scara_plan_gap(pr, &gap) != SCARA_OK)
        {
            cli_error("scara-plan", "--gap: %s", gap.message);
            return cli_exit_from_status(gap.status);
        }
        printf("%s: gap %+.3f %% to t_f(K -> inf) = %.6f s (K = %u, %u, %u: t_f = %.6f, %.6f, %.6f s; %s)\n",
               task.name, 100.0 * gap.gap, gap.tf_inf, gap.k[0], gap.k[1], gap.k[2], gap.tf[0], gap.tf[1],
               gap.tf[2],
               gap.infimum
                   ? "joint speeds alone: the infimum, int max_j |q_j'| / qd_max_j dgamma, which no C3 "
                     "plan reaches"
               : gap.monotone ? "power law"
                              : "not a power law in K: the shortest level");
    }
    return code;
}

int main(int argc, char **argv)
{
    args_t arg = {NULL, 0, 0, 2, SCARA_PLAN_LOOP_BANDWIDTH_HZ, -1, 0, 0, 0, 0};
    const cli_opt_t opts[] = {
        {"output", 'o', CLI_ARG_STRING, "OUTDIR", "the folder for the four files (created if missing)",
         &arg.out_dir, 0, 0, 0, NULL, 1, NULL},
        {"method", 0, CLI_ARG_CHOICE, "METHOD", "overrides the task's planner.method", &arg.method, 0, 0, 0,
         methods, 0, NULL},
        {"grid", 0, CLI_ARG_INT, "M", "overrides the task's planner.grid", &arg.grid, 10, 200000, 0, NULL, 0,
         NULL},
        {"control-points", 0, CLI_ARG_INT, "K",
         "B-spline size of the auto method, exactly (default: 60, or 80 or 100 where the knots of 60 are "
         "predicted to lose more than 0.44 % of t_f)",
         &arg.control_points, 10, SCARA_PLAN_MAX_COEF, 0, NULL, 0, &arg.cp_given},
        {"table-version", 0, CLI_ARG_INT, "V",
         "2 (default): feed-forward and position reference for the drive's loop;\n"
         "1: the voltages alone, for drives without an encoder (lib/vtab/README.md)",
         &arg.table_version, 1, 2, 0, NULL, 0, NULL},
        {"loop-bandwidth", 0, CLI_ARG_REAL, "HZ",
         "version 2: the loop's crossover (default 30 Hz, lib/plan/README.md)", &arg.loop_bw, 0.5, 100.0, 0,
         NULL, 0, &arg.bw_given},
        {"quiet", 'q', CLI_ARG_FLAG, NULL, "print nothing but errors", &arg.quiet, 0, 0, 0, NULL, 0, NULL},
        {"gap", 0, CLI_ARG_FLAG, NULL,
         "also plan with 4/3 and 5/3 of the coefficients and print the plan's gap to its own K -> infinity "
         "extrapolation on stdout (auto method; three more plans)",
         &arg.want_gap, 0, 0, 0, NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        "scara-plan",
        "TASK.json -o OUTDIR [options]",
        "Plans the minimum-time motion along the task's path under its limits and writes\n"
        "OUTDIR/plan.json, table.vtab (voltage table, lib/vtab/README.md), table.csv and\n"
        "trajectory.csv: all four replaced together or, on any failure, none (tools/cli/cli.h).\n"
        "Progress goes to stderr, the summary line to stdout.\n",
        opts,
        sizeof opts / sizeof opts[0],
        operands,
        1,
        1,
        exit_codes};
    return cli_main(&spec, argc, argv, run, &arg);
}
