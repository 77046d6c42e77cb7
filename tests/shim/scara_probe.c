/* scara_probe.c: a flat C API over the library for pytest (ctypes), host only.
 *
 * pytest compares the C library with the NumPy reference through these calls; they add no
 * physics of their own, only loops and flat arrays. Layouts (per sample, doubles):
 *   probe_eval:  r[3] q[3] qd[3] qdd[3] qddd[3] tau[3] tau_dot[3] i[3] di[3] u[3]   (30)
 *   probe_grad:  the same 30 quantities, each followed by its 4 partials            (120)
 *   probe_geom:  r[5][3] (r .. r'''') then q[5][3] (q .. q'''')                     (30)
 *   probe_joint: tau[3] tau_dot[3] mass[3][3] bias[3] tau_f[3] tau_f_dot[3] force[2]
 *                force_dot[2] tau_ext[3] tau_ext_dot[3]                              (34)
 * Joint slots beyond n_joints are 0.
 */
#include <stdlib.h>
#include <string.h>

#include "scara_dyn.h"
#include "scara_eval.h"
#include "scara_task.h"

#define PROBE_EVAL  30
#define PROBE_GEOM  30
#define PROBE_JOINT 34

typedef struct
{
    scara_task_t task;
    scara_jpath_t jpath;
    scara_status_t jpath_status;
    double fail_gamma;
} probe_t;

/* Exported for ctypes only; declared here to satisfy -Wmissing-prototypes. */
void *probe_open(const char *file, char *err, int errlen);
int probe_jpath_status(const void *h, double *fail_gamma);
int probe_n_joints(const void *h);
double probe_gamma_f(const void *h);
void probe_close(void *h);
int probe_eval(const void *h, int n, const double *x, double *out, int *status);
int probe_grad(const void *h, int n, const double *x, double *out);
int probe_geom(const void *h, int n, const double *gamma, double *out, int *status);
void probe_joint(const void *h, int n, const double *q, const double *qd, const double *qdd,
                 const double *qddd, double *out);

void *probe_open(const char *file, char *err, int errlen)
{
    probe_t *p = calloc(1, sizeof *p);
    scara_task_error_t e;
    if (p == NULL)
    {
        return NULL;
    }
    if (scara_task_load_file(file, &p->task, &e) != SCARA_OK)
    {
        scara_task_error_format(&e, file, err, (size_t)errlen);
        free(p);
        return NULL;
    }
    scara_real_t fg = 0;
    p->jpath_status = scara_jpath_init(&p->jpath, &p->task.problem.robot, &p->task.problem.path, &fg);
    p->fail_gamma = fg;
    return p;
}

int probe_jpath_status(const void *h, double *fail_gamma)
{
    const probe_t *p = h;
    *fail_gamma = p->fail_gamma;
    return p->jpath_status;
}

int probe_n_joints(const void *h)
{
    return (int)((const probe_t *)h)->task.problem.robot.n_joints;
}

double probe_gamma_f(const void *h)
{
    return ((const probe_t *)h)->task.problem.path.gamma_f;
}

void probe_close(void *h)
{
    free(h);
}

static void put3(double **o, const scara_real_t *v)
{
    for (int j = 0; j < 3; ++j)
    {
        *(*o)++ = v[j];
    }
}

int probe_eval(const void *h, int n, const double *x, double *out, int *status)
{
    const probe_t *p = h;
    int failures = 0;
    for (int s = 0; s < n; ++s)
    {
        scara_sample_t smp;
        memset(&smp, 0, sizeof smp);
        status[s] = scara_eval_sample(&p->jpath, p->task.problem.motors, &x[4 * s], &smp, NULL);
        failures += status[s] != SCARA_OK;
        double *o = &out[PROBE_EVAL * s];
        put3(&o, smp.r);
        put3(&o, smp.q);
        put3(&o, smp.qd);
        put3(&o, smp.qdd);
        put3(&o, smp.qddd);
        put3(&o, smp.tau);
        put3(&o, smp.tau_dot);
        put3(&o, smp.i);
        put3(&o, smp.di);
        put3(&o, smp.u);
    }
    return failures;
}

static void put3g(double **o, const scara_real_t v[][SCARA_N_PARTIALS])
{
    for (int j = 0; j < 3; ++j)
    {
        for (int k = 0; k < SCARA_N_PARTIALS; ++k)
        {
            *(*o)++ = v[j][k];
        }
    }
}

int probe_grad(const void *h, int n, const double *x, double *out)
{
    const probe_t *p = h;
    int failures = 0;
    for (int s = 0; s < n; ++s)
    {
        scara_sample_t smp;
        scara_sample_grad_t g;
        memset(&g, 0, sizeof g);
        failures += scara_eval_sample(&p->jpath, p->task.problem.motors, &x[4 * s], &smp, &g) != SCARA_OK;
        double *o = &out[PROBE_EVAL * SCARA_N_PARTIALS * s];
        put3g(&o, g.r);
        put3g(&o, g.q);
        put3g(&o, g.qd);
        put3g(&o, g.qdd);
        put3g(&o, g.qddd);
        put3g(&o, g.tau);
        put3g(&o, g.tau_dot);
        put3g(&o, g.i);
        put3g(&o, g.di);
        put3g(&o, g.u);
    }
    return failures;
}

int probe_geom(const void *h, int n, const double *gamma, double *out, int *status)
{
    const probe_t *p = h;
    int failures = 0;
    for (int s = 0; s < n; ++s)
    {
        scara_jgeom_t geo;
        memset(&geo, 0, sizeof geo);
        status[s] = scara_jpath_eval(&p->jpath, gamma[s], &geo);
        failures += status[s] != SCARA_OK;
        double *o = &out[PROBE_GEOM * s];
        for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
        {
            put3(&o, geo.r[k]);
        }
        for (int k = 0; k < SCARA_PATH_ORDERS; ++k)
        {
            put3(&o, geo.q[k]);
        }
    }
    return failures;
}

void probe_joint(const void *h, int n, const double *q, const double *qd, const double *qdd,
                 const double *qddd, double *out)
{
    const probe_t *p = h;
    const scara_robot_t *rb = &p->task.problem.robot;
    for (int s = 0; s < n; ++s)
    {
        scara_real_t tau[3] = {0}, taud[3] = {0}, m[3][3], bias[3] = {0}, tf[3] = {0}, tfd[3] = {0};
        scara_real_t f[2], fd[2], te[3] = {0}, ted[3] = {0};
        const double *qs = &q[3 * s], *qds = &qd[3 * s], *qdds = &qdd[3 * s], *qddds = &qddd[3 * s];
        scara_dyn_inverse(rb, qs, qds, qdds, qddds, tau, taud);
        scara_dyn_mass(rb, qs, m);
        scara_dyn_bias(rb, qs, qds, bias);
        scara_dyn_friction(rb, qds, qdds, tf, tfd);
        scara_dyn_contact(rb, qs, qds, qdds, f, fd, te, ted);
        double *o = &out[PROBE_JOINT * s];
        put3(&o, tau);
        put3(&o, taud);
        for (int i = 0; i < 3; ++i)
        {
            put3(&o, m[i]);
        }
        put3(&o, bias);
        put3(&o, tf);
        put3(&o, tfd);
        *o++ = f[0];
        *o++ = f[1];
        *o++ = fd[0];
        *o++ = fd[1];
        put3(&o, te);
        put3(&o, ted);
    }
}
