/* scara_proj.c: see scara_proj.h. The formulas of scara_dyn_kernel.inc and scara_eval.c,
 * differentiated along the path once so that an evaluation only combines coefficients. */
#include "scara_proj.h"

/* from_geom inlined into its callers, where full is a constant (and in
 * scara_proj_sample_values its point a local whose unread fields are never stored) */
#if defined(__GNUC__)
#define PROJ_INLINE static inline __attribute__((always_inline))
#else
#define PROJ_INLINE static inline
#endif

void scara_proj_model(const scara_robot_t *robot, const scara_motor_t motors[], scara_proj_model_t *model)
{
    model->n_joints = robot->n_joints;
    model->contact = robot->contact;
    model->p = robot->mu * robot->fn;
    model->eps_t2 = robot->eps_t * robot->eps_t;
    model->inv_eps_v = SCARA_R(1.0) / robot->eps_v;
    for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
    {
        const int on = j < robot->n_joints;
        model->fv[j] = on ? robot->fv[j] : SCARA_R(0.0);
        model->fs[j] = on ? robot->fs[j] : SCARA_R(0.0);
        model->k[j] = on ? SCARA_R(1.0) / (motors[j].gear * motors[j].kt) : SCARA_R(0.0);
        model->r[j] = on ? motors[j].r : SCARA_R(0.0);
        model->l[j] = on ? motors[j].l : SCARA_R(0.0);
        model->kbn[j] = on ? motors[j].kb * motors[j].gear : SCARA_R(0.0);
    }
}

/* The symmetric 2 x 2 planar mass matrix (m11, m12, m22) times v. */
static void mv(const scara_real_t m[3], scara_real_t v0, scara_real_t v1, scara_real_t out[2])
{
    out[0] = m[0] * v0 + m[1] * v1;
    out[1] = m[1] * v0 + m[2] * v1;
}

static scara_real_t dot2(const scara_real_t a[2], const scara_real_t b[2])
{
    return a[0] * b[0] + a[1] * b[1];
}

/* Contact coefficients: the Jacobian's columns and their gamma-derivatives from the elbow
 * vector A = l1 (c1, s1) and the forearm B = l2 (c12, s12): col1 = rot(A + B), col2 = rot(B)
 * with rot(x, y) = (-y, x); then u = J q' and e = J^T u. */
PROJ_INLINE void contact_coefficients(const scara_robot_t *robot, const scara_jgeom_t *geom, int full,
                                      scara_proj_point_t *pt)
{
    const scara_real_t q1 = geom->q[0][0], q12 = geom->q[0][0] + geom->q[0][1];
    const scara_real_t t1[3] = {geom->q[1][0], geom->q[2][0], geom->q[3][0]};
    const scara_real_t t12[3] = {geom->q[1][0] + geom->q[1][1], geom->q[2][0] + geom->q[2][1],
                                 geom->q[3][0] + geom->q[3][1]};
    const scara_real_t a[2] = {robot->l1 * SCARA_COS(q1), robot->l1 * SCARA_SIN(q1)};
    const scara_real_t b[2] = {robot->l2 * SCARA_COS(q12), robot->l2 * SCARA_SIN(q12)};
    const scara_real_t ra[2] = {-a[1], a[0]}, rb[2] = {-b[1], b[0]};
    scara_real_t col[2][3][2]; /* col[j][k]: k-th derivative of column j */
    for (int i = 0; i < 2; ++i)
    {
        col[0][0][i] = ra[i] + rb[i];
        col[1][0][i] = rb[i];
        col[0][1][i] = -t1[0] * a[i] - t12[0] * b[i];
        col[1][1][i] = -t12[0] * b[i];
        col[0][2][i] = full ? -t1[1] * a[i] - t1[0] * t1[0] * ra[i] - t12[1] * b[i] - t12[0] * t12[0] * rb[i]
                            : SCARA_R(0.0);
        col[1][2][i] = full ? -t12[1] * b[i] - t12[0] * t12[0] * rb[i] : SCARA_R(0.0);
    }
    scara_real_t u[3][2];
    for (int i = 0; i < 2; ++i)
    {
        const scara_real_t p1 = geom->q[1][0], p2 = geom->q[1][1];
        u[0][i] = col[0][0][i] * p1 + col[1][0][i] * p2;
        u[1][i] = col[0][1][i] * p1 + col[0][0][i] * geom->q[2][0] + col[1][1][i] * p2 +
                  col[1][0][i] * geom->q[2][1];
        if (full)
        {
            u[2][i] = col[0][2][i] * p1 + SCARA_R(2.0) * col[0][1][i] * geom->q[2][0] +
                      col[0][0][i] * geom->q[3][0] + col[1][2][i] * p2 +
                      SCARA_R(2.0) * col[1][1][i] * geom->q[2][1] + col[1][0][i] * geom->q[3][1];
        }
    }
    for (int j = 0; j < 2; ++j)
    {
        pt->e[0][j] = dot2(col[j][0], u[0]);
        pt->e[1][j] = dot2(col[j][1], u[0]) + dot2(col[j][0], u[1]);
        pt->e[2][j] =
            full ? dot2(col[j][2], u[0]) + SCARA_R(2.0) * dot2(col[j][1], u[1]) + dot2(col[j][0], u[2])
                 : (scara_real_t)NAN;
    }
    pt->s[0] = dot2(u[0], u[0]);
    pt->s[1] = SCARA_R(2.0) * dot2(u[0], u[1]);
    pt->s[2] = full ? SCARA_R(2.0) * (dot2(u[1], u[1]) + dot2(u[0], u[2])) : (scara_real_t)NAN;
}

/* full = 0: the coefficients an evaluation without partials reads (the second gamma-derivatives
 * of a, b, e, s are NaN), each computed exactly as with full = 1. */
PROJ_INLINE void from_geom(const scara_robot_t *robot, const scara_jgeom_t *geom, scara_real_t gamma,
                           int full, scara_proj_point_t *pt)
{
    const unsigned n = robot->n_joints;
    pt->gamma = gamma;
    for (unsigned a = 0; a < 3; ++a)
    {
        pt->r[0][a] = geom->r[0][a];
        pt->r[1][a] = geom->r[1][a];
    }
    for (unsigned k = 0; k < 5; ++k)
    {
        for (unsigned j = 0; j < SCARA_MAX_JOINTS; ++j)
        {
            pt->q[k][j] = j < n ? geom->q[k][j] : SCARA_R(0.0);
        }
    }
    /* the planar arm: k = l1MX2 c2 - l1MY2 s2, h = l1MX2 s2 + l1MY2 c2, dk/dq2 = -h, dh/dq2 = k */
    const scara_real_t *d1[5] = {&geom->q[0][0], &geom->q[1][0], &geom->q[2][0], &geom->q[3][0],
                                 &geom->q[4][0]};
    const scara_real_t *d2[5] = {&geom->q[0][1], &geom->q[1][1], &geom->q[2][1], &geom->q[3][1],
                                 &geom->q[4][1]};
    const scara_real_t s2 = SCARA_SIN(*d2[0]), c2 = SCARA_COS(*d2[0]);
    const scara_real_t k0 = robot->l1mx2 * c2 - robot->l1my2 * s2, h0 = robot->l1mx2 * s2 + robot->l1my2 * c2;
    const scara_real_t w = *d2[1];
    const scara_real_t k1 = -h0 * w, h1 = k0 * w;
    const scara_real_t k2 = full ? -k0 * w * w - h0 * *d2[2] : SCARA_R(0.0);
    const scara_real_t h2 = full ? -h0 * w * w + k0 * *d2[2] : SCARA_R(0.0);
    const scara_real_t m0[3] = {robot->zz1r + robot->zz2 + robot->ia[0] + SCARA_R(2.0) * k0, robot->zz2 + k0,
                                robot->zz2 + robot->ia[1]};
    const scara_real_t m1[3] = {SCARA_R(2.0) * k1, k1, SCARA_R(0.0)};
    const scara_real_t m2[3] = {SCARA_R(2.0) * k2, k2, SCARA_R(0.0)};
    scara_real_t t0[2], t1[2], t2[2];
    /* a = M q', a' = M' q' + M q'', a'' = M'' q' + 2 M' q'' + M q''' */
    mv(m0, *d1[1], *d2[1], t0);
    pt->a[0][0] = t0[0];
    pt->a[0][1] = t0[1];
    mv(m1, *d1[1], *d2[1], t0);
    mv(m0, *d1[2], *d2[2], t1);
    pt->a[1][0] = t0[0] + t1[0];
    pt->a[1][1] = t0[1] + t1[1];
    if (full)
    {
        mv(m2, *d1[1], *d2[1], t0);
        mv(m1, *d1[2], *d2[2], t1);
        mv(m0, *d1[3], *d2[3], t2);
        pt->a[2][0] = t0[0] + SCARA_R(2.0) * t1[0] + t2[0];
        pt->a[2][1] = t0[1] + SCARA_R(2.0) * t1[1] + t2[1];
    }
    /* c(q, q') = [-h w, h v] with w = 2 q1' q2' + q2'^2, v = q1'^2, and their derivatives */
    const scara_real_t p1 = *d1[1], p2 = *d2[1];
    const scara_real_t wv[3] = {p2 * (p2 + SCARA_R(2.0) * p1),
                                SCARA_R(2.0) * (*d1[2] * p2 + p1 * *d2[2] + p2 * *d2[2]),
                                full ? SCARA_R(2.0) * (*d1[3] * p2 + SCARA_R(2.0) * *d1[2] * *d2[2] +
                                                       p1 * *d2[3] + *d2[2] * *d2[2] + p2 * *d2[3])
                                     : SCARA_R(0.0)};
    const scara_real_t vv[3] = {p1 * p1, SCARA_R(2.0) * p1 * *d1[2],
                                full ? SCARA_R(2.0) * (*d1[2] * *d1[2] + p1 * *d1[3]) : SCARA_R(0.0)};
    const scara_real_t c0[2] = {-h0 * wv[0], h0 * vv[0]};
    const scara_real_t c1[2] = {-(h1 * wv[0] + h0 * wv[1]), h1 * vv[0] + h0 * vv[1]};

    /* b = M q'' + c, b' = M' q'' + M q''' + c', b'' = M'' q'' + 2 M' q''' + M q'''' + c'' */
    mv(m0, *d1[2], *d2[2], t0);
    pt->b[0][0] = t0[0] + c0[0];
    pt->b[0][1] = t0[1] + c0[1];
    mv(m1, *d1[2], *d2[2], t0);
    mv(m0, *d1[3], *d2[3], t1);
    pt->b[1][0] = t0[0] + t1[0] + c1[0];
    pt->b[1][1] = t0[1] + t1[1] + c1[1];
    if (full)
    {
        const scara_real_t c2v[2] = {-(h2 * wv[0] + SCARA_R(2.0) * h1 * wv[1] + h0 * wv[2]),
                                     h2 * vv[0] + SCARA_R(2.0) * h1 * vv[1] + h0 * vv[2]};
        mv(m2, *d1[2], *d2[2], t0);
        mv(m1, *d1[3], *d2[3], t1);
        mv(m0, *d1[4], *d2[4], t2);
        pt->b[2][0] = t0[0] + SCARA_R(2.0) * t1[0] + t2[0] + c2v[0];
        pt->b[2][1] = t0[1] + SCARA_R(2.0) * t1[1] + t2[1] + c2v[1];
    }
    else
    {
        pt->a[2][0] = pt->a[2][1] = pt->b[2][0] = pt->b[2][1] = (scara_real_t)NAN;
    }
    pt->g[0] = pt->g[1] = pt->g[2] = SCARA_R(0.0);
    for (unsigned k = 0; k < 3; ++k)
    {
        pt->a[k][2] = pt->b[k][2] = SCARA_R(0.0);
    }
    if (robot->model == SCARA_MODEL_RRP)
    {
        /* joint 3: M33 = m3 + Ia3, no Coriolis, G3 = -m3 g */
        const scara_real_t m33 = robot->m3 + robot->ia[2];
        for (unsigned k = 0; k < 3; ++k)
        {
            pt->a[k][2] = m33 * geom->q[k + 1][2];
            pt->b[k][2] = m33 * geom->q[k + 2][2];
        }
        pt->g[2] = -robot->m3 * robot->g;
    }
    if (robot->contact == SCARA_CONTACT_NONE)
    {
        for (unsigned k = 0; k < 3; ++k)
        {
            pt->e[k][0] = pt->e[k][1] = pt->s[k] = SCARA_R(0.0);
        }
    }
    else
    {
        contact_coefficients(robot, geom, full, pt);
    }
}

void scara_proj_from_geom(const scara_robot_t *robot, const scara_jgeom_t *geom, scara_real_t gamma,
                          scara_proj_point_t *pt)
{
    from_geom(robot, geom, gamma, 1, pt);
}

static scara_status_t points(const scara_jpath_t *jpath, const scara_real_t gamma[], unsigned n, int full,
                             scara_proj_point_t pts[], unsigned *fail_index)
{
    if (jpath == NULL || (n > 0 && (gamma == NULL || pts == NULL)))
    {
        return SCARA_E_ARG;
    }
    for (unsigned m = 0; m < n; ++m)
    {
        scara_jgeom_t geom;
        scara_status_t st =
            full ? scara_jpath_eval(jpath, gamma[m], &geom) : scara_jpath_eval_values(jpath, gamma[m], &geom);
        if (st != SCARA_OK)
        {
            if (fail_index != NULL)
            {
                *fail_index = m;
            }
            return st;
        }
        from_geom(jpath->robot, &geom, gamma[m], full, &pts[m]);
    }
    return SCARA_OK;
}

scara_status_t scara_proj_points(const scara_jpath_t *jpath, const scara_real_t gamma[], unsigned n,
                                 scara_proj_point_t pts[], unsigned *fail_index)
{
    return points(jpath, gamma, n, 1, pts, fail_index);
}

scara_status_t scara_proj_points_values(const scara_jpath_t *jpath, const scara_real_t gamma[], unsigned n,
                                        scara_proj_point_t pts[], unsigned *fail_index)
{
    return points(jpath, gamma, n, 0, pts, fail_index);
}

/* The same with partials d/d(gamma, gd, gdd) (d/dgddd is 0). */
static void contact_grad(const scara_proj_model_t *md, const scara_proj_point_t *pt, scara_real_t gd,
                         scara_real_t gdd, scara_real_t tc[2], scara_real_t tcd[2], scara_real_t dtc[2][3],
                         scara_real_t dtcd[2][3])
{
    const scara_real_t p = md->p;
    const scara_real_t gd2 = gd * gd;
    if (md->contact == SCARA_CONTACT_COULOMB)
    {
        const scara_real_t s = SCARA_SQRT(pt->s[0] * gd2 + md->eps_t2), inv_s = SCARA_R(1.0) / s;
        const scara_real_t inv_s3 = inv_s * inv_s * inv_s;
        const scara_real_t phi = gd * inv_s;
        const scara_real_t psi = (md->eps_t2 * gdd - SCARA_R(0.5) * pt->s[1] * gd2 * gd2) * inv_s3;
        const scara_real_t ds_dgd = pt->s[0] * gd * inv_s, ds_dg = SCARA_R(0.5) * pt->s[1] * gd2 * inv_s;
        const scara_real_t dphi_dgd = md->eps_t2 * inv_s3,
                           dphi_dg = -SCARA_R(0.5) * pt->s[1] * gd2 * gd * inv_s3;
        const scara_real_t dpsi_dgdd = md->eps_t2 * inv_s3;
        const scara_real_t dpsi_dgd =
            -SCARA_R(2.0) * pt->s[1] * gd2 * gd * inv_s3 - SCARA_R(3.0) * psi * ds_dgd * inv_s;
        const scara_real_t dpsi_dg =
            -SCARA_R(0.5) * pt->s[2] * gd2 * gd2 * inv_s3 - SCARA_R(3.0) * psi * ds_dg * inv_s;
        for (int j = 0; j < 2; ++j)
        {
            const scara_real_t e0 = pt->e[0][j], e1 = pt->e[1][j], e2 = pt->e[2][j];
            tc[j] = p * e0 * phi;
            tcd[j] = p * (e1 * gd * phi + e0 * psi);
            dtc[j][0] = p * (e1 * phi + e0 * dphi_dg);
            dtc[j][1] = p * e0 * dphi_dgd;
            dtc[j][2] = SCARA_R(0.0);
            dtcd[j][0] = p * (e2 * gd * phi + e1 * gd * dphi_dg + e1 * psi + e0 * dpsi_dg);
            dtcd[j][1] = p * (e1 * (phi + gd * dphi_dgd) + e0 * dpsi_dgd);
            dtcd[j][2] = p * e0 * dpsi_dgdd;
        }
    }
    else if (md->contact == SCARA_CONTACT_VISCOUS)
    {
        for (int j = 0; j < 2; ++j)
        {
            const scara_real_t e0 = pt->e[0][j], e1 = pt->e[1][j], e2 = pt->e[2][j];
            tc[j] = p * e0 * gd;
            tcd[j] = p * (e1 * gd2 + e0 * gdd);
            dtc[j][0] = p * e1 * gd;
            dtc[j][1] = p * e0;
            dtc[j][2] = SCARA_R(0.0);
            dtcd[j][0] = p * (e2 * gd2 + e1 * gdd);
            dtcd[j][1] = SCARA_R(2.0) * p * e1 * gd;
            dtcd[j][2] = p * e0;
        }
    }
    else
    {
        for (int j = 0; j < 2; ++j)
        {
            tc[j] = tcd[j] = SCARA_R(0.0);
            dtc[j][0] = dtc[j][1] = dtc[j][2] = dtcd[j][0] = dtcd[j][1] = dtcd[j][2] = SCARA_R(0.0);
        }
    }
}

/* What evaluations at one speed gd share, whatever the accelerations: the contact's 1 / S
 * and phi (coulomb), the friction's tanh and gain per joint. */
typedef struct
{
    scara_real_t gd2, gd3, inv_s, phi;
    scara_real_t qd[SCARA_MAX_JOINTS], t[SCARA_MAX_JOINTS], gain[SCARA_MAX_JOINTS];
} speed_terms_t;

static inline void at_speed(const scara_proj_model_t *md, const scara_proj_point_t *pt, scara_real_t gd,
                            unsigned nj, speed_terms_t *sp)
{
    sp->gd2 = gd * gd;
    sp->gd3 = sp->gd2 * gd;
    sp->inv_s = sp->phi = SCARA_R(0.0); /* read by the coulomb contact alone */
    if (md->contact == SCARA_CONTACT_COULOMB)
    {
        sp->inv_s = SCARA_R(1.0) / SCARA_SQRT(pt->s[0] * sp->gd2 + md->eps_t2);
        sp->phi = gd * sp->inv_s;
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        sp->qd[j] = pt->q[1][j] * gd;
        sp->t[j] = scara_tanh(sp->qd[j] * md->inv_eps_v);
        sp->gain[j] = md->fv[j] + md->fs[j] * md->inv_eps_v * (SCARA_R(1.0) - sp->t[j] * sp->t[j]);
    }
}

/* The values at (gd, gdd, gddd) from the speed's terms: the expressions of contact_values and
 * of the per-joint loop, term for term. */
static inline void at_accel(const scara_proj_model_t *md, const scara_proj_point_t *pt,
                            const speed_terms_t *sp, unsigned nj, scara_real_t gd, scara_real_t gdd,
                            scara_real_t gddd, scara_sample_t *out)
{
    const scara_real_t gd2 = sp->gd2, gd3 = sp->gd3;
    scara_real_t tc[2], tcd[2];
    if (md->contact == SCARA_CONTACT_COULOMB)
    {
        const scara_real_t inv_s = sp->inv_s, phi = sp->phi;
        const scara_real_t psi =
            (md->eps_t2 * gdd - SCARA_R(0.5) * pt->s[1] * gd2 * gd2) * inv_s * inv_s * inv_s;
        for (int j = 0; j < 2; ++j)
        {
            tc[j] = md->p * pt->e[0][j] * phi;
            tcd[j] = md->p * (pt->e[1][j] * gd * phi + pt->e[0][j] * psi);
        }
    }
    else if (md->contact == SCARA_CONTACT_VISCOUS)
    {
        for (int j = 0; j < 2; ++j)
        {
            tc[j] = md->p * pt->e[0][j] * gd;
            tcd[j] = md->p * (pt->e[1][j] * gd * gd + pt->e[0][j] * gdd);
        }
    }
    else
    {
        tc[0] = tc[1] = tcd[0] = tcd[1] = SCARA_R(0.0);
    }
    for (unsigned a = 0; a < 3; ++a)
    {
        out->r[a] = pt->r[0][a];
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        const scara_real_t p1 = pt->q[1][j], p2 = pt->q[2][j], p3 = pt->q[3][j];
        const scara_real_t qd = sp->qd[j], qdd = p1 * gdd + p2 * gd2;
        const scara_real_t t = sp->t[j];
        const scara_real_t gain = sp->gain[j];
        const scara_real_t c = j < 2 ? tc[j] : SCARA_R(0.0), cd = j < 2 ? tcd[j] : SCARA_R(0.0);
        const scara_real_t tau =
            pt->a[0][j] * gdd + pt->b[0][j] * gd2 + pt->g[j] + md->fv[j] * qd + md->fs[j] * t + c;
        const scara_real_t tau_dot = pt->a[0][j] * gddd +
                                     (pt->a[1][j] + SCARA_R(2.0) * pt->b[0][j]) * gd * gdd +
                                     pt->b[1][j] * gd3 + gain * qdd + cd;
        out->q[j] = pt->q[0][j];
        out->qd[j] = qd;
        out->qdd[j] = qdd;
        out->qddd[j] = p1 * gddd + SCARA_R(3.0) * p2 * gd * gdd + p3 * gd3;
        out->tau[j] = tau;
        out->tau_dot[j] = tau_dot;
        out->i[j] = md->k[j] * tau;
        out->di[j] = md->k[j] * tau_dot;
        out->u[j] = md->r[j] * out->i[j] + md->l[j] * out->di[j] + md->kbn[j] * qd;
    }
}

static inline void eval_values(const scara_proj_model_t *md, const scara_proj_point_t *pt, unsigned nj,
                               scara_real_t gd, scara_real_t gdd, scara_real_t gddd, scara_sample_t *out)
{
    speed_terms_t sp;
    at_speed(md, pt, gd, nj, &sp);
    at_accel(md, pt, &sp, nj, gd, gdd, gddd, out);
}

static inline void eval_pair(const scara_proj_model_t *model, const scara_proj_point_t *pt, unsigned nj,
                             scara_real_t gd, scara_real_t gdd0, scara_real_t gdd1, scara_real_t gddd,
                             scara_sample_t *out0, scara_sample_t *out1)
{
    speed_terms_t sp;
    at_speed(model, pt, gd, nj, &sp);
    at_accel(model, pt, &sp, nj, gd, gdd0, gddd, out0);
    at_accel(model, pt, &sp, nj, gd, gdd1, gddd, out1);
}

void scara_proj_eval_pair(const scara_proj_model_t *model, const scara_proj_point_t *pt, scara_real_t gd,
                          scara_real_t gdd0, scara_real_t gdd1, scara_real_t gddd, scara_sample_t *out0,
                          scara_sample_t *out1)
{
    /* the planar arm's two joints as a constant (its loops unrolled), the same operations */
    if (model->n_joints == 2)
    {
        eval_pair(model, pt, 2, gd, gdd0, gdd1, gddd, out0, out1);
    }
    else
    {
        eval_pair(model, pt, model->n_joints, gd, gdd0, gdd1, gddd, out0, out1);
    }
}

static void set4(scara_real_t d[SCARA_N_PARTIALS], scara_real_t a, scara_real_t b, scara_real_t c,
                 scara_real_t e)
{
    d[0] = a;
    d[1] = b;
    d[2] = c;
    d[3] = e;
}

static inline void eval_grad(const scara_proj_model_t *md, const scara_proj_point_t *pt, unsigned nj,
                             scara_real_t gd, scara_real_t gdd, scara_real_t gddd, scara_sample_t *out,
                             scara_sample_grad_t *grad)
{
    const scara_real_t gd2 = gd * gd, gd3 = gd2 * gd;
    scara_real_t tc[2], tcd[2], dtc[2][3], dtcd[2][3];
    contact_grad(md, pt, gd, gdd, tc, tcd, dtc, dtcd);
    for (unsigned a = 0; a < 3; ++a)
    {
        out->r[a] = pt->r[0][a];
        set4(grad->r[a], pt->r[1][a], SCARA_R(0.0), SCARA_R(0.0), SCARA_R(0.0));
    }
    for (unsigned j = 0; j < nj; ++j)
    {
        const scara_real_t p1 = pt->q[1][j], p2 = pt->q[2][j], p3 = pt->q[3][j], p4 = pt->q[4][j];
        const scara_real_t a0 = pt->a[0][j], a1 = pt->a[1][j], a2 = pt->a[2][j];
        const scara_real_t b0 = pt->b[0][j], b1 = pt->b[1][j], b2 = pt->b[2][j];
        const scara_real_t qd = p1 * gd, qdd = p1 * gdd + p2 * gd2;
        const scara_real_t dqd[2] = {p2 * gd, p1};
        const scara_real_t dqdd[3] = {p2 * gdd + p3 * gd2, SCARA_R(2.0) * p2 * gd, p1};
        const scara_real_t t = scara_tanh(qd * md->inv_eps_v), sech2 = SCARA_R(1.0) - t * t;
        const scara_real_t gain = md->fv[j] + md->fs[j] * md->inv_eps_v * sech2;
        const scara_real_t dgain = -SCARA_R(2.0) * md->fs[j] * md->inv_eps_v * md->inv_eps_v * t * sech2;
        const int planar = j < 2;
        const scara_real_t c = planar ? tc[j] : SCARA_R(0.0), cd = planar ? tcd[j] : SCARA_R(0.0);
        const scara_real_t ab = a1 + SCARA_R(2.0) * b0;
        out->q[j] = pt->q[0][j];
        out->qd[j] = qd;
        out->qdd[j] = qdd;
        out->qddd[j] = p1 * gddd + SCARA_R(3.0) * p2 * gd * gdd + p3 * gd3;
        out->tau[j] = a0 * gdd + b0 * gd2 + pt->g[j] + md->fv[j] * qd + md->fs[j] * t + c;
        out->tau_dot[j] = a0 * gddd + ab * gd * gdd + b1 * gd3 + gain * qdd + cd;
        set4(grad->q[j], p1, SCARA_R(0.0), SCARA_R(0.0), SCARA_R(0.0));
        set4(grad->qd[j], dqd[0], dqd[1], SCARA_R(0.0), SCARA_R(0.0));
        set4(grad->qdd[j], dqdd[0], dqdd[1], dqdd[2], SCARA_R(0.0));
        set4(grad->qddd[j], p2 * gddd + SCARA_R(3.0) * p3 * gd * gdd + p4 * gd3,
             SCARA_R(3.0) * p2 * gdd + SCARA_R(3.0) * p3 * gd2, SCARA_R(3.0) * p2 * gd, p1);
        /* rigid part, friction (d tau_f / d qd = gain), contact */
        set4(grad->tau[j], a1 * gdd + b1 * gd2 + gain * dqd[0] + (planar ? dtc[j][0] : SCARA_R(0.0)),
             SCARA_R(2.0) * b0 * gd + gain * dqd[1] + (planar ? dtc[j][1] : SCARA_R(0.0)), a0, SCARA_R(0.0));
        set4(grad->tau_dot[j],
             a1 * gddd + (a2 + SCARA_R(2.0) * b1) * gd * gdd + b2 * gd3 + dgain * dqd[0] * qdd +
                 gain * dqdd[0] + (planar ? dtcd[j][0] : SCARA_R(0.0)),
             ab * gdd + SCARA_R(3.0) * b1 * gd2 + dgain * dqd[1] * qdd + gain * dqdd[1] +
                 (planar ? dtcd[j][1] : SCARA_R(0.0)),
             ab * gd + gain * dqdd[2] + (planar ? dtcd[j][2] : SCARA_R(0.0)), a0);
        const scara_real_t k = md->k[j];
        out->i[j] = k * out->tau[j];
        out->di[j] = k * out->tau_dot[j];
        out->u[j] = md->r[j] * out->i[j] + md->l[j] * out->di[j] + md->kbn[j] * qd;
        for (int d = 0; d < SCARA_N_PARTIALS; ++d)
        {
            grad->i[j][d] = k * grad->tau[j][d];
            grad->di[j][d] = k * grad->tau_dot[j][d];
            grad->u[j][d] = md->r[j] * grad->i[j][d] + md->l[j] * grad->di[j][d] +
                            md->kbn[j] * (d < 2 ? dqd[d] : SCARA_R(0.0));
        }
    }
}

void scara_proj_eval(const scara_proj_model_t *model, const scara_proj_point_t *pt, scara_real_t gd,
                     scara_real_t gdd, scara_real_t gddd, scara_sample_t *out, scara_sample_grad_t *grad)
{
    /* the planar arm's two joints as a constant (its loops unrolled), the same operations */
    const unsigned nj = model->n_joints;
    if (grad == NULL)
    {
        if (nj == 2)
        {
            eval_values(model, pt, 2, gd, gdd, gddd, out);
        }
        else
        {
            eval_values(model, pt, nj, gd, gdd, gddd, out);
        }
    }
    else if (nj == 2)
    {
        eval_grad(model, pt, 2, gd, gdd, gddd, out, grad);
    }
    else
    {
        eval_grad(model, pt, nj, gd, gdd, gddd, out, grad);
    }
}

scara_status_t scara_proj_sample_values(const scara_jpath_t *jpath, const scara_proj_model_t *model,
                                        scara_real_t gamma, scara_real_t gd, scara_real_t gdd,
                                        scara_real_t gddd, scara_sample_t *out)
{
    if (jpath == NULL || model == NULL || out == NULL)
    {
        return SCARA_E_ARG;
    }
    scara_jgeom_t geom;
    const scara_status_t st = scara_jpath_eval_values(jpath, gamma, &geom);
    if (st != SCARA_OK)
    {
        return st;
    }
    /* the coefficients in a local the evaluation reads in place (inlined: what it does not read
     * is not stored) */
    scara_proj_point_t pt;
    from_geom(jpath->robot, &geom, gamma, 0, &pt);
    /* (the planar arm's two joints as a constant, as in scara_proj_eval_pair) */
    if (model->n_joints == 2)
    {
        eval_values(model, &pt, 2, gd, gdd, gddd, out);
    }
    else
    {
        eval_values(model, &pt, model->n_joints, gd, gdd, gddd, out);
    }
    return SCARA_OK;
}
