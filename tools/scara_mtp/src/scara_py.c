/* scara_py.c: see scara_py.h. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE /* renameat2 */
#endif
#include "scara_py.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int grow(scara_py_collect_t *c)
{
    size_t cap = c->cap == 0 ? 4096u : 2u * c->cap;
    scara_sim_point_t *p = realloc(c->points, cap * sizeof *p);
    if (p != NULL)
    {
        c->points = p;
    }
    double *tip = realloc(c->tip, 3u * cap * sizeof *tip);
    if (tip != NULL)
    {
        c->tip = tip;
    }
    double *dist = realloc(c->dist, cap * sizeof *dist);
    if (dist != NULL)
    {
        c->dist = dist;
    }
    double *e = c->e;
    if (c->loop_e != NULL)
    {
        e = realloc(c->e, SCARA_MAX_JOINTS * cap * sizeof *e);
        if (e != NULL)
        {
            c->e = e;
        }
    }
    if (p == NULL || tip == NULL || dist == NULL || (c->loop_e != NULL && e == NULL))
    {
        return -1;
    }
    c->cap = cap;
    return 0;
}

int scara_py_sim_observe(const scara_sim_point_t *point, void *user)
{
    scara_py_collect_t *c = user;
    if (c->n == c->cap && grow(c) != 0)
    {
        c->out_of_memory = 1;
        return 1;
    }
    scara_real_t r[3];
    scara_kin_fk(c->robot, point->q, r);
    double *tip = c->tip + 3u * c->n;
    tip[0] = r[0];
    tip[1] = r[1];
    tip[2] = c->planar ? 0.0 : r[2];
    c->dist[c->n] = scara_sim_path_nearest(c->path, c->planar, tip, &c->gamma_near);
    c->points[c->n] = *point;
    if (c->loop_e != NULL)
    {
        memcpy(c->e + SCARA_MAX_JOINTS * c->n, c->loop_e, SCARA_MAX_JOINTS * sizeof *c->e);
    }
    c->n++;
    return 0;
}

void scara_py_collect_free(scara_py_collect_t *c)
{
    if (c == NULL)
    {
        return;
    }
    free(c->points);
    free(c->tip);
    free(c->dist);
    free(c->e);
    c->points = NULL;
    c->tip = NULL;
    c->dist = NULL;
    c->e = NULL;
    c->n = c->cap = 0;
}

void scara_py_vtab_volts(const uint8_t *buf, const scara_vtab_header_t *header, double *volts)
{
    for (unsigned j = 0; j < header->n_joints; ++j)
    {
        for (uint32_t k = 0; k < header->n_samples; ++k)
        {
            /* the same expression as scara-sim's, so both simulate the same doubles */
            volts[(size_t)j * header->n_samples + k] =
                (double)scara_vtab_sample(buf, header, j, k) * (double)header->lsb_uv[j] * 1e-6;
        }
    }
}

int scara_py_exchange(const char *a, const char *b)
{
    return renameat2(AT_FDCWD, a, AT_FDCWD, b, RENAME_EXCHANGE) == 0 ? 0 : errno;
}

const char *scara_py_perturb_combined(void)
{
    return SCARA_SIM_PERTURB_COMBINED;
}
