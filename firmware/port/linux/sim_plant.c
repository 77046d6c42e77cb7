/* sim_plant.c: see sim_plant.h. */
#include "sim_plant.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SUBSTEPS 20

int sim_plant_parse(const char *spec, uint32_t counts_per_rev, sim_plant_t *p, char *err, size_t errlen)
{
    static const char *const keys[] = {"J", "Fv", "Fs", "eps", "R", "L", "Kt", "Kb", "N", "G"};
    memset(p, 0, sizeof *p);
    double *field[] = {&p->j, &p->fv, &p->fs, &p->eps, &p->r, &p->l, &p->kt, &p->kb, &p->n, &p->g};
    p->eps = 0.02;
    for (const char *s = spec; s != NULL && *s != '\0';)
    {
        const char *eq = strchr(s, '=');
        size_t klen = eq != NULL ? (size_t)(eq - s) : 0u;
        int which = -1;
        for (int k = 0; eq != NULL && k < 10; k++)
        {
            if (strlen(keys[k]) == klen && strncmp(keys[k], s, klen) == 0)
            {
                which = k;
            }
        }
        char *end = NULL;
        errno = 0;
        const double v = which >= 0 ? strtod(eq + 1, &end) : 0.0;
        if (which < 0 || end == eq + 1 || errno != 0 || !isfinite(v) || (*end != ',' && *end != '\0'))
        {
            snprintf(err, errlen,
                     "--plant: expected key=number[,key=number...] with keys J Fv Fs eps R "
                     "L Kt Kb N G, at \"%s\"",
                     s);
            return -1;
        }
        *field[which] = v;
        s = *end == ',' ? end + 1 : end;
    }
    if (!(p->j > 0 && p->r > 0 && p->l > 0 && p->kt > 0 && p->n > 0 && p->eps > 0 && p->fv >= 0 &&
          p->fs >= 0 && p->kb >= 0 && counts_per_rev > 0))
    {
        snprintf(err, errlen, "--plant: J, R, L, Kt, N, eps must be > 0, Fv, Fs, Kb >= 0");
        return -1;
    }
    p->scale = 2.0 * 3.14159265358979323846 / ((double)counts_per_rev * p->n);
    return 0;
}

void sim_plant_start(sim_plant_t *p, double q)
{
    p->q = q;
    p->qd = 0.0;
    p->i = p->g / (p->n * p->kt);
    p->started = 1;
}

static void deriv(const sim_plant_t *p, const double x[3], double dx[3])
{
    const double tau = p->n * p->kt * x[2] - p->fv * x[1] - p->fs * tanh(x[1] / p->eps) - p->g;
    dx[0] = x[1];
    dx[1] = tau / p->j;
    dx[2] = (p->u - p->r * x[2] - p->kb * p->n * x[1]) / p->l;
}

void sim_plant_step(sim_plant_t *p, double dt)
{
    const double h = dt / SUBSTEPS;
    double x[3] = {p->q, p->qd, p->i};
    for (int s = 0; s < SUBSTEPS; s++)
    {
        double k1[3], k2[3], k3[3], k4[3], y[3];
        deriv(p, x, k1);
        for (int i = 0; i < 3; i++)
        {
            y[i] = x[i] + 0.5 * h * k1[i];
        }
        deriv(p, y, k2);
        for (int i = 0; i < 3; i++)
        {
            y[i] = x[i] + 0.5 * h * k2[i];
        }
        deriv(p, y, k3);
        for (int i = 0; i < 3; i++)
        {
            y[i] = x[i] + h * k3[i];
        }
        deriv(p, y, k4);
        for (int i = 0; i < 3; i++)
        {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    p->q = x[0];
    p->qd = x[1];
    p->i = x[2];
}

int32_t sim_plant_counts(const sim_plant_t *p)
{
    return (int32_t)floor(p->q / p->scale);
}
