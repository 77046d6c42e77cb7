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
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "atomic_file.h"
#include "cli_exit.h"
#include "cli_task.h"
#include "scara_eval.h"
#include "scara_plan.h"
#include "scara_task.h"
#include "scara_vtab.h"

#define SCAN 10000          /* gamma samples for the velocity-only bound */
#define CHECK_PER_SAMPLE 10 /* limit check points per table period */
#define QD_MARGIN 0.8       /* default duration: peak |qd| at most this fraction of qd_max */

static void usage(FILE *f)
{
    fprintf(f,
            "usage: scara-table-from-profile TASK.json -o OUT.vtab [--slow F | --duration T]\n"
            "         [--sampling mean|start|mid] [--plan PLAN.csv] [--scale S] [--shift K]\n"
            "         [--lsb-uv L]\n"
            "A table for gamma(t) = gamma_f P7(t/T) (a septic rest-to-rest profile) along the task's\n"
            "path, at the task's table period. T = F (default 3) x the velocity-only minimum time,\n"
            "or T given; rounded up to a whole number of periods. Prints T and the worst limit ratio.\n"
            "exit codes: 0 ok, 1 usage, 2 invalid task, 3 path refused, 4 a limit is exceeded by the\n"
            "profile (the table is still written), 6 i/o\n");
}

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

/* Growable text buffer for the plan CSV. */
typedef struct
{
    char *p;
    size_t len, cap;
} buf_t;

static int buf_printf(buf_t *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

static int buf_printf(buf_t *b, const char *fmt, ...)
{
    for (;;)
    {
        va_list ap;
        va_start(ap, fmt);
        int k = vsnprintf(b->p == NULL ? NULL : b->p + b->len, b->cap - b->len, fmt, ap);
        va_end(ap);
        if (k < 0)
        {
            return -1;
        }
        if (b->len + (size_t)k < b->cap)
        {
            b->len += (size_t)k;
            return 0;
        }
        size_t cap = b->cap == 0 ? 65536 : 2 * b->cap;
        while (cap <= b->len + (size_t)k)
        {
            cap *= 2;
        }
        char *np = realloc(b->p, cap);
        if (np == NULL)
        {
            return -1;
        }
        b->p = np;
        b->cap = cap;
    }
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

int main(int argc, char **argv)
{
    const char *task_file = NULL, *out_file = NULL, *plan_file = NULL, *sampling = "mean";
    double slow = 3.0, duration = 0, scale = 1.0;
    long shift = 0, lsb_opt = 0;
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
        else if (strcmp(arg, "-o") == 0 && has_value)
        {
            out_file = argv[++a];
        }
        else if (strcmp(arg, "--plan") == 0 && has_value)
        {
            plan_file = argv[++a];
        }
        else if (strcmp(arg, "--sampling") == 0 && has_value)
        {
            sampling = argv[++a];
            if (strcmp(sampling, "mean") != 0 && strcmp(sampling, "start") != 0 &&
                strcmp(sampling, "mid") != 0)
            {
                fprintf(stderr, "scara-table-from-profile: --sampling: mean, start or mid\n");
                return CLI_USAGE;
            }
        }
        else if ((strcmp(arg, "--slow") == 0 || strcmp(arg, "--duration") == 0 ||
                  strcmp(arg, "--scale") == 0) && has_value)
        {
            double v = strtod(argv[++a], &end);
            if (*end != '\0' || !isfinite(v) || v <= 0)
            {
                fprintf(stderr, "scara-table-from-profile: %s needs a positive number\n", arg);
                return CLI_USAGE;
            }
            *(strcmp(arg, "--slow") == 0 ? &slow : strcmp(arg, "--duration") == 0 ? &duration : &scale) = v;
        }
        else if ((strcmp(arg, "--shift") == 0 || strcmp(arg, "--lsb-uv") == 0) && has_value)
        {
            long v = strtol(argv[++a], &end, 10);
            if (*end != '\0' || (strcmp(arg, "--lsb-uv") == 0 && (v < 1 || v > 1000000)) ||
                v < -1000000 || v > 1000000)
            {
                fprintf(stderr, "scara-table-from-profile: %s: bad integer\n", arg);
                return CLI_USAGE;
            }
            *(strcmp(arg, "--shift") == 0 ? &shift : &lsb_opt) = v;
        }
        else if (arg[0] != '-' && task_file == NULL)
        {
            task_file = arg;
        }
        else
        {
            usage(stderr);
            return CLI_USAGE;
        }
    }
    if (task_file == NULL || out_file == NULL)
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
    const unsigned n = task.problem.robot.n_joints;
    const scara_limits_t *lim = &task.problem.limits;
    scara_jpath_t jp;
    scara_plan_path_info_t info;
    st = scara_plan_path_analyse(&task.problem, SCAN, &jp, &info);
    if (st != SCARA_OK)
    {
        fprintf(stderr, "%s: %s\n", task_file, info.message);
        return CLI_REFUSED_PATH;
    }
    const double gf = task.problem.path.gamma_f, dt = task.problem.settings.table_dt;
    const double t_vel = info.t_velocity; /* velocity-only minimum time */
    double want = duration > 0 ? duration : slow * t_vel;
    if (!(want > 0))
    {
        fprintf(stderr, "scara-table-from-profile: no velocity limit: give --duration\n");
        return CLI_USAGE;
    }
    unsigned long n_samp = (unsigned long)ceil(want / dt - 1e-9);
    if (n_samp < 2 || n_samp + (unsigned long)labs(shift) > SCARA_VTAB_MAX_SAMPLES)
    {
        fprintf(stderr, "scara-table-from-profile: %lu samples: out of range\n", n_samp);
        return CLI_USAGE;
    }
    profile_t pr = {&jp, task.problem.motors, gf, (double)n_samp * dt};

    /* the limit check on a finer grid; with the default duration, lengthen T until the peak
     * joint speed is at most QD_MARGIN of its limit (P7's peak speed is 35/16 of its mean) */
    const char *worst_what = "none";
    unsigned worst_joint = 0;
    double qd_ratio = 0;
    double worst = check_limits(&pr, lim, n, dt, n_samp, &worst_what, &worst_joint, &qd_ratio);
    if (duration == 0 && worst >= 0 && qd_ratio > QD_MARGIN)
    {
        n_samp = (unsigned long)ceil(pr.duration * qd_ratio / QD_MARGIN / dt - 1e-9);
        pr.duration = (double)n_samp * dt;
        worst = check_limits(&pr, lim, n, dt, n_samp, &worst_what, &worst_joint, &qd_ratio);
    }
    if (worst < 0)
    {
        fprintf(stderr, "scara-table-from-profile: model evaluation failed\n");
        return CLI_REFUSED_PATH;
    }
    if (n_samp + (unsigned long)labs(shift) > SCARA_VTAB_MAX_SAMPLES)
    {
        fprintf(stderr, "scara-table-from-profile: %lu samples: out of range\n", n_samp);
        return CLI_USAGE;
    }
    double *volts[SCARA_MAX_JOINTS] = {NULL, NULL, NULL};
    for (unsigned j = 0; j < n; ++j)
    {
        volts[j] = calloc(n_samp, sizeof(double));
        if (volts[j] == NULL)
        {
            fprintf(stderr, "scara-table-from-profile: out of memory\n");
            return CLI_IO;
        }
    }
    for (unsigned long k = 0; k < n_samp; ++k)
    {
        double t0 = (double)k * dt, x[4];
        scara_sample_t a, b, c;
        if (eval_at(&pr, t0, &a, x) != SCARA_OK || eval_at(&pr, t0 + 0.5 * dt, &b, x) != SCARA_OK ||
            eval_at(&pr, t0 + dt, &c, x) != SCARA_OK)
        {
            fprintf(stderr, "scara-table-from-profile: model evaluation failed\n");
            return CLI_REFUSED_PATH;
        }
        for (unsigned j = 0; j < n; ++j)
        {
            volts[j][k] = strcmp(sampling, "mean") == 0    ? (a.u[j] + 4 * b.u[j] + c.u[j]) / 6
                          : strcmp(sampling, "start") == 0 ? a.u[j]
                                                           : b.u[j];
        }
    }

    /* wrong on purpose: scale and shift */
    const unsigned long n_out = shift >= 0 ? n_samp + (unsigned long)shift : n_samp - (unsigned long)(-shift);
    if (shift < 0 && (unsigned long)(-shift) >= n_samp)
    {
        fprintf(stderr, "scara-table-from-profile: --shift %ld drops every sample\n", shift);
        return CLI_USAGE;
    }
    int16_t *samples[SCARA_MAX_JOINTS] = {NULL, NULL, NULL};
    scara_vtab_header_t hdr;
    memset(&hdr, 0, sizeof hdr);
    hdr.n_joints = (uint8_t)n;
    hdr.n_samples = (uint32_t)n_out;
    hdr.period_ns = (uint32_t)llround(dt * 1e9);
    double *shifted = calloc(n_out, sizeof(double));
    if (shifted == NULL)
    {
        fprintf(stderr, "scara-table-from-profile: out of memory\n");
        return CLI_IO;
    }
    for (unsigned j = 0; j < n; ++j)
    {
        double vmax = 0;
        for (unsigned long k = 0; k < n_out; ++k)
        {
            long src = (long)k - shift;
            src = src < 0 ? 0 : src;
            shifted[k] = scale * volts[j][src];
            vmax = fmax(vmax, fabs(shifted[k]));
        }
        uint32_t lsb = lsb_opt > 0 ? (uint32_t)lsb_opt : 1000u;
        if (lsb_opt == 0 && vmax * 1e6 / lsb > 32767.0)
        {
            lsb = (uint32_t)ceil(vmax * 1e6 / 32767.0);
        }
        hdr.lsb_uv[j] = lsb;
        samples[j] = calloc(n_out, sizeof(int16_t));
        double qerr = 0;
        if (samples[j] == NULL ||
            scara_vtab_quantize(shifted, (uint32_t)n_out, lsb, samples[j], &qerr) != SCARA_OK)
        {
            fprintf(stderr, "scara-table-from-profile: joint %u: voltages do not fit the table\n", j + 1);
            return CLI_USAGE;
        }
    }
    size_t cap = scara_vtab_file_size(&hdr), len = 0;
    uint8_t *bytes = malloc(cap);
    if (bytes == NULL || scara_vtab_write(&hdr, (const int16_t *const *)samples, bytes, cap, &len) != SCARA_OK)
    {
        fprintf(stderr, "scara-table-from-profile: table could not be encoded\n");
        return CLI_IO;
    }
    char err[512];
    if (atomic_write_file(out_file, bytes, len, err, sizeof err) != 0)
    {
        fprintf(stderr, "%s\n", err);
        return CLI_IO;
    }

    if (plan_file != NULL)
    {
        buf_t b = {NULL, 0, 0};
        int bad = buf_printf(&b, "t,gamma,gamma_d,gamma_dd,gamma_ddd");
        static const char *const cols[] = {"q", "qd", "qdd", "U", "I"};
        for (size_t c = 0; c < 5; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                bad |= buf_printf(&b, ",%s%u", cols[c], j + 1);
            }
        }
        bad |= buf_printf(&b, "\n");
        for (unsigned long k = 0; k <= n_samp && bad == 0; ++k)
        {
            double t = (double)k * dt, x[4];
            scara_sample_t s;
            (void)eval_at(&pr, t, &s, x);
            bad |= buf_printf(&b, "%.9f,%.17g,%.17g,%.17g,%.17g", t, x[0], x[1], x[2], x[3]);
            const double *fields[] = {s.q, s.qd, s.qdd, s.u, s.i};
            for (size_t c = 0; c < 5; ++c)
            {
                for (unsigned j = 0; j < n; ++j)
                {
                    bad |= buf_printf(&b, ",%.17g", fields[c][j]);
                }
            }
            bad |= buf_printf(&b, "\n");
        }
        if (bad != 0 || atomic_write_file(plan_file, b.p, b.len, err, sizeof err) != 0)
        {
            fprintf(stderr, "%s\n", bad != 0 ? "scara-table-from-profile: out of memory" : err);
            return CLI_IO;
        }
        free(b.p);
    }
    printf("profile: P7, T = %.6f s (%lu samples of %.6g s; velocity-only bound %.6f s), sampling %s\n",
           pr.duration, n_samp, dt, t_vel, sampling);
    printf("table: %s, %lu samples, scale %.6g, shift %ld\n", out_file, n_out, scale, shift);
    printf("limits: worst ratio %.4f (%s, joint %u)%s\n", worst, worst_what, worst_joint + 1,
           worst > 1 ? ": EXCEEDED" : "");
    for (unsigned j = 0; j < n; ++j)
    {
        free(volts[j]);
        free(samples[j]);
    }
    free(shifted);
    free(bytes);
    return worst > 1 ? CLI_INFEASIBLE : CLI_OK;
}
