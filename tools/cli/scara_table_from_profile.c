/* scara-table-from-profile: a voltage table for a fixed, slow motion along a task's path.
 *
 * Test fixture for the simulator until (and besides) the planner: the motion is
 * gamma(t) = gamma_f P7(t / T), P7(s) = 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7, whose first three
 * derivatives vanish at both ends (so for scara2r U starts and ends at 0 V). T is a whole
 * number of table periods, by default --slow (3) times the velocity-only minimum time
 * (integral of max_i |q_i'| / qd_max_i dgamma, as scara-info prints it), lengthened if needed
 * so that the peak joint speed is at most 80 % of its limit. The voltages come
 * from the inverse model (scara_eval_sample); sample k is, with --sampling
 *   mean   the mean of U over [k T_s, (k+1) T_s] by Simpson's rule (3 points; default),
 *   start  U(k T_s), a point sample at the start of the interval,
 *   mid    U((k + 1/2) T_s), a point sample at its midpoint.
 * --scale S multiplies every voltage, --shift K delays the table by K samples (K > 0: K copies
 * of sample 0 first) or advances it (K < 0: the first |K| samples dropped): deliberately wrong
 * tables for the simulator's tests. --plan writes the nominal motion in the planner's
 * trajectory.csv layout (columns t, gamma, gamma_d, gamma_dd, gamma_ddd, then q, qd, qdd, U,
 * I per joint), one row per table sample boundary.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "cli_task.h"
#include "scara_eval.h"
#include "scara_plan.h"
#include "scara_task.h"
#include "scara_vtab.h"

#define SCAN             10000 /* gamma samples for the velocity-only bound */
#define CHECK_PER_SAMPLE 10    /* limit check points per table period */
#define QD_MARGIN        0.8   /* default duration: peak |qd| at most this fraction of qd_max */

static void p7(double s, double d[4])
{
    double s2 = s * s, s3 = s2 * s, s4 = s3 * s;
    d[0] = s4 * (35 - 84 * s + 70 * s2 - 20 * s3);
    d[1] = s3 * (140 - 420 * s + 420 * s2 - 140 * s3);
    d[2] = s2 * (420 - 1680 * s + 2100 * s2 - 840 * s3);
    d[3] = s * (840 - 5040 * s + 8400 * s2 - 4200 * s3);
}

typedef struct
{
    const scara_jpath_t *jp;
    const scara_motor_t *motors;
    double gamma_f, duration;
} profile_t;

static scara_status_t eval_at(const profile_t *pr, double t, scara_sample_t *out, double x[4])
{
    double s = t / pr->duration, d[4];
    s = fmin(fmax(s, 0.0), 1.0);
    p7(s, d);
    x[0] = pr->gamma_f * d[0];
    x[1] = pr->gamma_f * d[1] / pr->duration;
    x[2] = pr->gamma_f * d[2] / (pr->duration * pr->duration);
    x[3] = pr->gamma_f * d[3] / (pr->duration * pr->duration * pr->duration);
    return scara_eval_sample(pr->jp, pr->motors, x, out, NULL);
}

/* Worst ratio |quantity| / limit of the profile on a grid of CHECK_PER_SAMPLE points per table
 * period (qd alone in *qd_ratio); -1 if the model cannot be evaluated. */
static double check_limits(const profile_t *pr, const scara_limits_t *lim, unsigned n, double dt,
                           unsigned long n_samp, const char **worst_what, unsigned *worst_joint,
                           double *qd_ratio)
{
    double worst = 0, i2[SCARA_MAX_JOINTS] = {0};
    *worst_what = "none";
    *worst_joint = 0;
    *qd_ratio = 0;
    for (unsigned long k = 0; k <= n_samp * CHECK_PER_SAMPLE; ++k)
    {
        scara_sample_t smp;
        double x[4];
        if (eval_at(pr, (double)k * dt / CHECK_PER_SAMPLE, &smp, x) != SCARA_OK)
        {
            return -1;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            const struct
            {
                const char *what;
                double ratio;
            } r[] = {{"U", fabs(smp.u[j]) / lim->u_max[j]},
                     {"I", fabs(smp.i[j]) / lim->i_max[j]},
                     {"dI", fabs(smp.di[j]) / lim->di_max[j]},
                     {"qd", fabs(smp.qd[j]) / lim->qd_max[j]},
                     {"qdd", fabs(smp.qdd[j]) / lim->qdd_max[j]},
                     {"qddd", fabs(smp.qddd[j]) / lim->qddd_max[j]},
                     {"q", smp.q[j] > lim->q_max[j] || smp.q[j] < lim->q_min[j] ? 2.0 : 0.0}};
            for (size_t m = 0; m < sizeof r / sizeof r[0]; ++m)
            {
                if (r[m].ratio > worst)
                {
                    worst = r[m].ratio;
                    *worst_what = r[m].what;
                    *worst_joint = j;
                }
            }
            *qd_ratio = fmax(*qd_ratio, r[3].ratio);
            i2[j] += smp.i[j] * smp.i[j] * (k == 0 || k == n_samp * CHECK_PER_SAMPLE ? 0.5 : 1.0);
        }
    }
    for (unsigned j = 0; j < n; ++j)
    {
        double rms = sqrt(i2[j] / (double)(n_samp * CHECK_PER_SAMPLE));
        if (rms / lim->i_rms_max[j] > worst)
        {
            worst = rms / lim->i_rms_max[j];
            *worst_what = "I_rms";
            *worst_joint = j;
        }
    }
    return worst;
}

static const char *const samplings[] = {"mean", "start", "mid", NULL};
static const char *const operands[] = {"TASK.json"};
static const int exit_codes[] = {CLI_OK, CLI_USAGE,        CLI_INVALID_INPUT, CLI_REFUSED_PATH,
                                 CLI_IO, CLI_CHECK_FAILED, CLI_INTERNAL,      -1};

#define PROG "scara-table-from-profile"

/* The nominal motion in the planner's trajectory.csv layout, one row per sample boundary. */
static void render_plan(cli_buf_t *b, const profile_t *pr, unsigned n, double dt, unsigned long n_samp)
{
    cli_buf_printf(b, "t,gamma,gamma_d,gamma_dd,gamma_ddd");
    static const char *const cols[] = {"q", "qd", "qdd", "U", "I"};
    for (size_t c = 0; c < 5; ++c)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            cli_buf_printf(b, ",%s%u", cols[c], j + 1);
        }
    }
    cli_buf_printf(b, "\n");
    for (unsigned long k = 0; k <= n_samp && !b->failed; ++k)
    {
        double t = (double)k * dt, x[4];
        scara_sample_t s;
        (void)eval_at(pr, t, &s, x);
        cli_buf_printf(b, "%.9f,%.17g,%.17g,%.17g,%.17g", t, x[0], x[1], x[2], x[3]);
        const double *fields[] = {s.q, s.qd, s.qdd, s.u, s.i};
        for (size_t c = 0; c < 5; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                cli_buf_printf(b, ",%.17g", fields[c][j]);
            }
        }
        cli_buf_printf(b, "\n");
    }
}

typedef struct
{
    const char *out_file, *plan_file;
    double slow, duration, scale;
    long shift, lsb_opt;
    int sampling, quiet, slow_given, duration_given;
} args_t;

static int run(void *ctx, char **ops, int n_ops)
{
    (void)n_ops; /* one: the spec says so */
    const args_t *arg = ctx;
    if (arg->slow_given && arg->duration_given)
    {
        cli_error(PROG, "give --slow or --duration, not both");
        return CLI_USAGE;
    }
    const char *task_file = ops[0];

    static scara_task_t task;
    int loaded = cli_load_task(task_file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    const unsigned n = task.problem.robot.n_joints;
    const scara_limits_t *lim = &task.problem.limits;
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    scara_status_t st = scara_plan_path_analyse(&task.problem, SCAN, &jp, &info);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", task_file, info.message);
        return cli_exit_from_status(st);
    }
    const double gf = task.problem.path.gamma_f, dt = task.problem.settings.table_dt;
    const double t_vel = info.t_velocity; /* velocity-only minimum time */
    double want = arg->duration_given ? arg->duration : arg->slow * t_vel;
    if (!(want > 0))
    {
        cli_error(PROG, "the task has no joint-speed limit: give --duration");
        return CLI_USAGE;
    }
    unsigned long n_samp = (unsigned long)ceil(want / dt - 1e-9);
    if (n_samp < 2 || n_samp + (unsigned long)labs(arg->shift) > SCARA_VTAB_MAX_SAMPLES)
    {
        cli_error(PROG, "%lu samples (with --shift %ld): a table holds 2..%u", n_samp, arg->shift,
                  SCARA_VTAB_MAX_SAMPLES);
        return CLI_USAGE;
    }
    profile_t pr = {&jp, task.problem.motors, gf, (double)n_samp * dt};

    /* the limit check on a finer grid; with the default duration, lengthen T until the peak
     * joint speed is at most QD_MARGIN of its limit (P7's peak speed is 35/16 of its mean) */
    const char *worst_what = "none";
    unsigned worst_joint = 0;
    double qd_ratio = 0;
    double worst = check_limits(&pr, lim, n, dt, n_samp, &worst_what, &worst_joint, &qd_ratio);
    if (!arg->duration_given && worst >= 0 && qd_ratio > QD_MARGIN)
    {
        n_samp = (unsigned long)ceil(pr.duration * qd_ratio / QD_MARGIN / dt - 1e-9);
        pr.duration = (double)n_samp * dt;
        worst = check_limits(&pr, lim, n, dt, n_samp, &worst_what, &worst_joint, &qd_ratio);
    }
    if (worst < 0)
    {
        cli_error(PROG, "the model cannot be evaluated along the profile");
        return CLI_REFUSED_PATH;
    }
    if (n_samp + (unsigned long)labs(arg->shift) > SCARA_VTAB_MAX_SAMPLES)
    {
        cli_error(PROG, "%lu samples (with --shift %ld): a table holds 2..%u", n_samp, arg->shift,
                  SCARA_VTAB_MAX_SAMPLES);
        return CLI_USAGE;
    }
    if (arg->shift < 0 && (unsigned long)(-arg->shift) >= n_samp)
    {
        cli_error(PROG, "--shift %ld drops every one of the %lu samples", arg->shift, n_samp);
        return CLI_USAGE;
    }
    const unsigned long n_out =
        arg->shift >= 0 ? n_samp + (unsigned long)arg->shift : n_samp - (unsigned long)(-arg->shift);

    /* from here on every exit goes through done: nothing leaks on an error path */
    int code = CLI_OK;
    double *volts[SCARA_MAX_JOINTS] = {NULL, NULL, NULL};
    int16_t *samples[SCARA_MAX_JOINTS] = {NULL, NULL, NULL};
    double *shifted = calloc(n_out, sizeof(double));
    uint8_t *bytes = NULL;
    cli_buf_t plan = CLI_BUF_INIT;
    if (shifted == NULL)
    {
        code = CLI_INTERNAL;
        goto done;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        volts[j] = calloc(n_samp, sizeof(double));
        samples[j] = calloc(n_out, sizeof(int16_t));
        if (volts[j] == NULL || samples[j] == NULL)
        {
            code = CLI_INTERNAL;
            goto done;
        }
    }
    for (unsigned long k = 0; k < n_samp; ++k)
    {
        double t0 = (double)k * dt, x[4];
        scara_sample_t a, b, c;
        if (eval_at(&pr, t0, &a, x) != SCARA_OK || eval_at(&pr, t0 + 0.5 * dt, &b, x) != SCARA_OK ||
            eval_at(&pr, t0 + dt, &c, x) != SCARA_OK)
        {
            cli_error(PROG, "the model cannot be evaluated at t = %.6f s", t0);
            code = CLI_REFUSED_PATH;
            goto done;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            volts[j][k] = arg->sampling == 0   ? (a.u[j] + 4 * b.u[j] + c.u[j]) / 6
                          : arg->sampling == 1 ? a.u[j]
                                               : b.u[j];
        }
    }

    /* wrong on purpose: scale and shift */
    scara_vtab_header_t hdr;
    memset(&hdr, 0, sizeof hdr);
    hdr.n_joints = (uint8_t)n;
    hdr.n_samples = (uint32_t)n_out;
    hdr.period_ns = (uint32_t)llround(dt * 1e9);
    for (unsigned j = 0; j < n; ++j)
    {
        double vmax = 0;
        for (unsigned long k = 0; k < n_out; ++k)
        {
            long src = (long)k - arg->shift;
            src = src < 0 ? 0 : src;
            shifted[k] = arg->scale * volts[j][src];
            vmax = fmax(vmax, fabs(shifted[k]));
        }
        uint32_t lsb = arg->lsb_opt > 0 ? (uint32_t)arg->lsb_opt : 1000u;
        if (arg->lsb_opt == 0 && vmax * 1e6 / lsb > 32767.0)
        {
            lsb = (uint32_t)ceil(vmax * 1e6 / 32767.0);
        }
        hdr.lsb_uv[j] = lsb;
        double qerr = 0;
        if (scara_vtab_quantize(shifted, (uint32_t)n_out, lsb, samples[j], &qerr) != SCARA_OK)
        {
            cli_error(PROG, "joint %u: %.6g V does not fit the table at %u uV per step (--lsb-uv)", j + 1,
                      vmax, lsb);
            code = CLI_USAGE;
            goto done;
        }
    }
    size_t cap = scara_vtab_file_size(&hdr), len = 0;
    bytes = malloc(cap);
    if (bytes == NULL)
    {
        code = CLI_INTERNAL;
        goto done;
    }
    st = scara_vtab_write(&hdr, (const int16_t *const *)samples, bytes, cap, &len);
    if (st != SCARA_OK)
    {
        cli_error(PROG, "the table could not be encoded: %s", scara_status_str(st));
        code = CLI_INTERNAL;
        goto done;
    }
    cli_file_t set[2] = {{arg->out_file, bytes, len}, {arg->plan_file, NULL, 0}};
    if (arg->plan_file != NULL)
    {
        render_plan(&plan, &pr, n, dt, n_samp);
        if (plan.failed)
        {
            code = CLI_INTERNAL;
            goto done;
        }
        set[1].data = plan.p;
        set[1].len = plan.len;
    }
    code = cli_write_set(PROG, set, arg->plan_file != NULL ? 2u : 1u);
    if (code != CLI_OK)
    {
        goto done;
    }
    if (!arg->quiet)
    {
        printf("profile: P7, T = %.6f s (%lu samples of %.6g s; velocity-only bound %.6f s), sampling %s\n",
               pr.duration, n_samp, dt, t_vel, samplings[arg->sampling]);
        printf("table: %s, %lu samples, scale %.6g, shift %ld\n", arg->out_file, n_out, arg->scale,
               arg->shift);
        printf("limits: worst ratio %.4f (%s, joint %u)%s\n", worst, worst_what, worst_joint + 1,
               worst > 1 ? ": EXCEEDED" : "");
    }
    code = CLI_OK;
    if (worst > 1)
    {
        cli_error(PROG,
                  "the profile exceeds a limit: %s of joint %u reaches %.4f x its limit (written anyway)",
                  worst_what, worst_joint + 1, worst);
        code = CLI_CHECK_FAILED;
    }
done:
    if (code == CLI_INTERNAL)
    {
        cli_error(PROG, "out of memory");
    }
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        free(volts[j]);
        free(samples[j]);
    }
    free(shifted);
    free(bytes);
    cli_buf_free(&plan);
    return code;
}

int main(int argc, char **argv)
{
    args_t arg = {NULL, NULL, 3.0, 0, 1.0, 0, 0, 0, 0, 0, 0};
    const cli_opt_t opts[] = {
        {"output", 'o', CLI_ARG_STRING, "OUT.vtab", "the table to write", &arg.out_file, 0, 0, 0, NULL, 1,
         NULL},
        {"slow", 0, CLI_ARG_REAL, "F", "T = F x the velocity-only minimum time (default 3)", &arg.slow, 0,
         1e6, 1, NULL, 0, &arg.slow_given},
        {"duration", 0, CLI_ARG_REAL, "T", "the motion's duration in seconds instead", &arg.duration, 0, 1e6,
         1, NULL, 0, &arg.duration_given},
        {"sampling", 0, CLI_ARG_CHOICE, "HOW",
         "sample k: interval mean (Simpson), U at its start, U at its middle", &arg.sampling, 0, 0, 0,
         samplings, 0, NULL},
        {"plan", 0, CLI_ARG_STRING, "PLAN.csv", "also write the nominal motion (trajectory.csv layout)",
         &arg.plan_file, 0, 0, 0, NULL, 0, NULL},
        {"scale", 0, CLI_ARG_REAL, "S", "multiply every voltage by S (a wrong table on purpose)", &arg.scale,
         0, 1e3, 1, NULL, 0, NULL},
        {"shift", 0, CLI_ARG_INT, "K", "delay (K > 0) or advance (K < 0) the table by |K| samples",
         &arg.shift, -1000000, 1000000, 0, NULL, 0, NULL},
        {"lsb-uv", 0, CLI_ARG_INT, "L", "microvolts per table step (default 1000, or coarser to fit)",
         &arg.lsb_opt, 1, 1000000, 0, NULL, 0, NULL},
        {"quiet", 'q', CLI_ARG_FLAG, NULL, "print nothing but errors", &arg.quiet, 0, 0, 0, NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        PROG,
        "TASK.json -o OUT.vtab [options]",
        "A test fixture: a table for gamma(t) = gamma_f P7(t/T) (a septic rest-to-rest profile) along\n"
        "the task's path, at the task's table period. T = F x the velocity-only minimum time, or T\n"
        "given; rounded up to a whole number of periods, and lengthened with the default so that the\n"
        "peak joint speed is at most 80 % of its limit. Prints T and the worst limit ratio. The table\n"
        "and --plan are written as one set (tools/cli/cli.h); exit 7 when the profile exceeds a limit\n"
        "(both are still written).\n",
        opts,
        sizeof opts / sizeof opts[0],
        operands,
        1,
        1,
        exit_codes};
    return cli_main(&spec, argc, argv, run, &arg);
}
