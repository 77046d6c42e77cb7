/* scara-bench-eval: constraint-sample evaluations per second of the C kernel on one core.
 *
 * usage: scara-bench-eval TASK.json [SAMPLES]
 * Prints one line per variant, "name samples_per_s N ns_per_sample N": the full kernel
 * (scara_eval_sample) with values only and with the four partials, the partials from joint
 * geometry computed once per gamma, and the path-projected model (scara_proj.h) with values only
 * and with the four partials; then the cost of tabulating the coefficients (geometry included).
 * The projected variants evaluate, as the planner does, a grid of GRID gammas (coefficients
 * tabulated once, untimed; 400 KB, the size of the planner's optimisation grid) at sample s's
 * state on grid point s mod GRID. Each variant runs over the same pseudo-random
 * samples (gamma over the path, gamma_d in [0, 1.5], gamma_dd in [-5, 5], gamma_ddd in
 * [-50, 50]), best of 5 repetitions.
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "scara_eval.h"
#include "scara_proj.h"
#include "scara_task.h"

#define GRID 1000 /* projected variants: points of the tabulated grid */

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) / 9007199254740992.0;
}

int main(int argc, char **argv)
{
    if (argc < 2)
    {
        fprintf(stderr, "usage: scara-bench-eval TASK.json [SAMPLES]\n");
        return 1;
    }
    long n = argc > 2 ? atol(argv[2]) : 200000;
    static scara_task_t task;
    scara_task_error_t err;
    if (scara_task_load_file(argv[1], &task, &err) != SCARA_OK)
    {
        char line[512];
        scara_task_error_format(&err, argv[1], line, sizeof line);
        fprintf(stderr, "%s\n", line);
        return 2;
    }
    scara_jpath_t jp;
    if (scara_jpath_init(&jp, &task.problem.robot, &task.problem.path, NULL) != SCARA_OK)
    {
        fprintf(stderr, "path refused\n");
        return 3;
    }
    double *x = malloc(sizeof(double) * 4 * (size_t)n);
    scara_jgeom_t *geo = malloc(sizeof(scara_jgeom_t) * (size_t)n);
    scara_proj_point_t *pts = malloc(sizeof(scara_proj_point_t) * GRID);
    if (x == NULL || geo == NULL || pts == NULL)
    {
        return 6;
    }
    unsigned long long seed = 42;
    for (long s = 0; s < n; ++s)
    {
        x[4 * s] = lcg(&seed) * task.problem.path.gamma_f;
        x[4 * s + 1] = 1.5 * lcg(&seed);
        x[4 * s + 2] = -5 + 10 * lcg(&seed);
        x[4 * s + 3] = -50 + 100 * lcg(&seed);
        scara_jpath_eval(&jp, x[4 * s], &geo[s]);
    }
    for (long s = 0; s < GRID; ++s)
    {
        scara_real_t gamma = task.problem.path.gamma_f * (double)s / (GRID - 1);
        scara_proj_points(&jp, &gamma, 1, &pts[s], NULL);
    }
    scara_proj_model_t md;
    scara_proj_model(&task.problem.robot, task.problem.motors, &md);
    double sink = 0;
    const char *names[6] = {
        "c_values",           "c_values_and_partials",           "c_partials_from_geometry",
        "c_projected_values", "c_projected_values_and_partials", "c_projected_tabulation"};
    for (int variant = 0; variant < 6; ++variant)
    {
        double best = 1e30;
        for (int rep = 0; rep < 5; ++rep)
        {
            double t0 = now();
            for (long s = 0; s < n; ++s)
            {
                scara_sample_t out;
                scara_sample_grad_t grad;
                if (variant == 3 || variant == 4)
                {
                    scara_proj_eval(&md, &pts[s % GRID], x[4 * s + 1], x[4 * s + 2], x[4 * s + 3], &out,
                                    variant == 4 ? &grad : NULL);
                }
                else if (variant == 5)
                {
                    scara_proj_point_t pt;
                    scara_proj_points(&jp, &x[4 * s], 1, &pt, NULL);
                    out.u[0] = pt.a[0][0];
                }
                else if (variant == 2)
                {
                    scara_eval_from_geom(&task.problem.robot, task.problem.motors, &geo[s], &x[4 * s], &out,
                                         &grad);
                }
                else
                {
                    scara_eval_sample(&jp, task.problem.motors, &x[4 * s], &out, variant == 1 ? &grad : NULL);
                }
                sink += out.u[0];
            }
            double dt = now() - t0;
            best = dt < best ? dt : best;
        }
        printf("%s samples_per_s %.0f ns_per_sample %.1f\n", names[variant], (double)n / best,
               1e9 * best / (double)n);
    }
    fprintf(stderr, "(checksum %g)\n", sink);
    free(x);
    free(geo);
    free(pts);
    return 0;
}
