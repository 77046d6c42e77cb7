/* scara_plan_files.c: a finished plan as the files scara-plan writes (lib/plan/README.md,
 * "Outputs"), rendered in memory so that every caller (the CLI, the Python binding) writes the
 * same bytes. */
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plan_internal.h"
#include "scara_dyn.h"
#include "scara_tune.h"
#include "scara_vtab.h"

/* ---- text in a growing buffer; the numbers by plan_fmt (printf's bytes, any locale) ---- */

typedef struct
{
    char *p;
    size_t len, cap;
    int failed; /* out of memory: the rest is dropped */
} sbuf_t;

static char *sb_room(sbuf_t *b, size_t n)
{
    if (b->failed)
    {
        return NULL;
    }
    if (b->len + n + 1 > b->cap)
    {
        size_t cap = b->cap ? b->cap : 4096;
        while (b->len + n + 1 > cap)
        {
            cap *= 2;
        }
        char *p = realloc(b->p, cap);
        if (p == NULL)
        {
            b->failed = 1;
            return NULL;
        }
        b->p = p;
        b->cap = cap;
    }
    return b->p + b->len;
}

static void sb_mem(sbuf_t *b, const char *s, size_t n)
{
    char *at = sb_room(b, n);
    if (at != NULL)
    {
        memcpy(at, s, n);
        b->len += n;
    }
}

static void sb_str(sbuf_t *b, const char *s)
{
    sb_mem(b, s, strlen(s));
}

static void sb_char(sbuf_t *b, char c)
{
    sb_mem(b, &c, 1);
}

static void sb_g(sbuf_t *b, double x, int prec)
{
    char *at = sb_room(b, PLAN_FMT_G_MAX);
    if (at != NULL)
    {
        b->len += plan_fmt_g(at, x, prec);
    }
}

static void sb_f(sbuf_t *b, double x, int decimals)
{
    char *at = sb_room(b, PLAN_FMT_F_MAX);
    if (at != NULL)
    {
        b->len += plan_fmt_f(at, x, decimals);
    }
}

static void sb_u(sbuf_t *b, unsigned long long v)
{
    char d[24];
    unsigned n = 0;
    do
    {
        d[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v > 0);
    char *at = sb_room(b, n);
    if (at != NULL)
    {
        for (unsigned i = 0; i < n; ++i)
        {
            at[i] = d[n - 1 - i];
        }
        b->len += n;
    }
}

static void sb_i(sbuf_t *b, long long v)
{
    if (v < 0)
    {
        sb_char(b, '-');
        sb_u(b, 0ull - (unsigned long long)v);
        return;
    }
    sb_u(b, (unsigned long long)v);
}

/* A JSON string: task names may hold quotes and backslashes (control characters are refused
 * by the task reader). */
static void json_string(sbuf_t *f, const char *str)
{
    sb_char(f, '"');
    for (const char *c = str; *c != '\0'; ++c)
    {
        if (*c == '"' || *c == '\\')
        {
            sb_char(f, '\\');
        }
        sb_char(f, *c);
    }
    sb_char(f, '"');
}

static void json_array(sbuf_t *f, const double *v, unsigned n)
{
    sb_char(f, '[');
    for (unsigned j = 0; j < n; ++j)
    {
        if (j)
        {
            sb_str(f, ", ");
        }
        if (isfinite(v[j]))
        {
            sb_g(f, v[j], 9);
        }
        else
        {
            sb_str(f, "null");
        }
    }
    sb_char(f, ']');
}

void scara_plan_files_free(scara_plan_files_t *files)
{
    if (files == NULL)
    {
        return;
    }
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        free(files->file[i].data);
        files->file[i].data = NULL;
        files->file[i].len = 0;
    }
}

static scara_status_t fail(scara_plan_files_t *files, scara_status_t st, const char *what)
{
    scara_plan_files_free(files);
    snprintf(files->message, sizeof files->message, "%s: %s", what, scara_status_str(st));
    return st;
}

/* The voltage LSB of a joint: 1 mV unless its peak needs a coarser step to fit int16. */
static uint32_t volt_lsb(const double *volts, uint32_t ns)
{
    double peak = 0.0;
    for (uint32_t k = 0; k < ns; ++k)
    {
        peak = fmax(peak, fabs(volts[k]));
    }
    return peak * 1e6 / 32000.0 > 1000.0 ? (uint32_t)ceil(peak * 1e6 / 32000.0) : 1000u;
}

static scara_status_t emit_table(scara_plan_files_t *files, const scara_vtab_header_t *hdr_in,
                                 const int16_t *const cols[], const int32_t *const qcols[],
                                 scara_vtab_header_t *hdr)
{
    *hdr = *hdr_in;
    const size_t cap =
        SCARA_VTAB_V2_HEADER_SIZE + 4u * hdr->n_joints * (size_t)hdr->n_samples + SCARA_VTAB_CRC_SIZE;
    size_t len = 0;
    uint8_t *buf = malloc(cap);
    if (buf == NULL)
    {
        return SCARA_E_INTERNAL;
    }
    scara_status_t st = qcols != NULL ? scara_vtab_write_v2(hdr, cols, qcols, buf, cap, &len)
                                      : scara_vtab_write(hdr, cols, buf, cap, &len);
    if (st != SCARA_OK)
    {
        free(buf);
        return st;
    }
    files->file[SCARA_PLAN_FILE_VTAB].data = (char *)buf;
    files->file[SCARA_PLAN_FILE_VTAB].len = len;
    return SCARA_OK;
}

/* Version 2, one joint's loop (README.md "Closed-loop tables"): the gains by the scara_tune
 * rule for the joint's mean inertia along the table, lowering the bandwidth in steps of 20 %
 * (to 1 Hz) where the rule refuses; u_sat = U_max; u_hold = the planned voltage at rest at the
 * end; hold as safe state where that voltage is not zero (a gravity load), coast elsewhere; a
 * following-error limit of 0.05 rad (0.02 m on a prismatic axis). */
static scara_status_t design_loop(const scara_plan_problem_t *pr, unsigned j, double j_mean, double u_end,
                                  uint32_t lsb_uv, int16_t max_abs, scara_plan_loop_t *out,
                                  scara_vtab_loop_t *vl)
{
    const scara_motor_t *m = &pr->motors[j];
    const int prismatic = pr->robot.model == SCARA_MODEL_RRP && j == 2u;
    const scara_tune_plant_t plant = {j_mean,  pr->robot.fv[j],       m->r, m->l, m->kt, m->kb,
                                      m->gear, pr->settings.table_dt, 1u};
    scara_tune_spec_t spec;
    scara_tune_spec_default(&spec);
    spec.phase_margin_deg = pr->settings.loop_phase_margin_deg;
    scara_tune_gains_t g;
    scara_status_t st = SCARA_E_INFEASIBLE;
    /* the rule needs the crossover below a fifth of the Nyquist frequency: a slow table (e.g.
     * 0.1 s) gets the fastest loop its rate allows; plan.json reports the crossover used */
    const double bw_rate = 0.099 / pr->settings.table_dt;
    const double bw_low = fmin(1.0, 0.1 * bw_rate);
    for (double bw = fmin(pr->settings.loop_bandwidth_hz, bw_rate); bw >= bw_low && st == SCARA_E_INFEASIBLE;
         bw *= 0.8)
    {
        spec.bandwidth_hz = bw;
        st = scara_tune_design(&plant, &spec, &g);
    }
    if (st != SCARA_OK)
    {
        return st;
    }
    const double u_max = pr->limits.u_max[j];
    const double hold_q = round(u_end * 1e6 / lsb_uv);
    const double hold_abs_uv = fabs(hold_q) * lsb_uv;
    double sat_uv = isfinite(u_max) ? u_max * 1e6 : fmax(24e6, 2.0 * max_abs * (double)lsb_uv);
    sat_uv = fmax(sat_uv, fmax((double)max_abs * lsb_uv, hold_abs_uv));
    if (!(sat_uv <= 4.29e9) || fabs(hold_q) > 32767.0)
    {
        return SCARA_E_RANGE;
    }
    vl->u_sat_uv = (uint32_t)ceil(sat_uv);
    vl->u_hold = (int16_t)hold_q;
    vl->safe_state = fabs(u_end) > 1e-3 ? SCARA_VTAB_SAFE_HOLD : SCARA_VTAB_SAFE_COAST;
    vl->kp = (float)g.kp;
    vl->ki = (float)g.ki;
    vl->kd = (float)g.kd;
    vl->tau_d = (float)g.tau_d;
    vl->e_max = prismatic ? 0.02f : 0.05f;
    out->j = j_mean;
    out->bandwidth_hz = spec.bandwidth_hz;
    out->kp = (double)vl->kp;
    out->ki = (double)vl->ki;
    out->kd = (double)vl->kd;
    out->tau_d = (double)vl->tau_d;
    out->phase_margin_deg = g.phase_margin_deg;
    out->gain_margin_db = g.gain_margin_db;
    out->u_sat = vl->u_sat_uv * 1e-6;
    out->u_hold = vl->u_hold * (lsb_uv * 1e-6);
    out->safe_hold = vl->safe_state == SCARA_VTAB_SAFE_HOLD;
    return SCARA_OK;
}

/* The table of the plan: voltages quantised per joint, and in version 2 the position references
 * q_ref[k] = q_plan((k + 1) T) (the reference for the drive's reading at the end of sample k,
 * lib/vtab/README.md "Version 2") with the loop of design_loop. pts[k] is the plan at k T,
 * k = 0..ns; codes receives the samples. */
static scara_status_t render_vtab(const scara_plan_problem_t *pr, const scara_plan_point_t *pts,
                                  const double *volts, uint32_t ns, scara_plan_files_t *files, int16_t *codes,
                                  scara_vtab_header_t *hdr)
{
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    scara_vtab_header_t h;
    memset(&h, 0, sizeof h);
    h.n_joints = (uint8_t)n;
    h.n_samples = ns;
    h.period_ns = (uint32_t)llround(dt * 1e9);
    const int16_t *cols[SCARA_MAX_JOINTS];
    int16_t max_abs[SCARA_MAX_JOINTS] = {0, 0, 0};
    for (unsigned j = 0; j < n; ++j)
    {
        h.lsb_uv[j] = volt_lsb(&volts[(size_t)j * ns], ns);
        scara_status_t st = scara_vtab_quantize(&volts[(size_t)j * ns], ns, h.lsb_uv[j],
                                                &codes[(size_t)j * ns], &files->quantisation_error[j]);
        if (st != SCARA_OK)
        {
            return st;
        }
        cols[j] = &codes[(size_t)j * ns];
        for (uint32_t k = 0; k < ns; ++k)
        {
            const int a = abs(codes[(size_t)j * ns + k]);
            max_abs[j] = (int16_t)(a > max_abs[j] ? a : max_abs[j]);
        }
    }
    files->table_version = pr->settings.table_version == 1u ? 1u : 2u;
    if (files->table_version == 1u)
    {
        return emit_table(files, &h, cols, NULL, hdr);
    }
    /* version 2: positions at the sample ends, the mean inertia, the voltage at rest */
    double *q = malloc(sizeof(double) * ns * n);
    int32_t *qi = malloc(sizeof(int32_t) * ns * n);
    if (q == NULL || qi == NULL)
    {
        free(q);
        free(qi);
        return SCARA_E_INTERNAL;
    }
    double q_start[SCARA_MAX_JOINTS], j_mean[SCARA_MAX_JOINTS] = {0, 0, 0};
    double step_max[SCARA_MAX_JOINTS] = {0, 0, 0}, q_abs_max[SCARA_MAX_JOINTS] = {0, 0, 0};
    scara_status_t st = SCARA_OK;
    for (unsigned j = 0; j < n; ++j)
    {
        q_start[j] = pts[0].sample.q[j];
        q_abs_max[j] = fabs(q_start[j]);
    }
    for (uint32_t k = 0; k < ns; ++k)
    {
        const scara_plan_point_t *pt = &pts[k + 1u];
        scara_real_t mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];
        scara_dyn_mass(&pr->robot, pt->sample.q, mass);
        for (unsigned j = 0; j < n; ++j)
        {
            const double prev = k == 0 ? q_start[j] : q[(size_t)j * ns + k - 1u];
            q[(size_t)j * ns + k] = pt->sample.q[j];
            step_max[j] = fmax(step_max[j], fabs(pt->sample.q[j] - prev));
            q_abs_max[j] = fmax(q_abs_max[j], fabs(pt->sample.q[j]));
            j_mean[j] += mass[j][j] / ns;
        }
    }
    /* the last point, at ns dt >= tf: the motion is at rest at its end */
    const double *u_end = pts[ns].sample.u;
    const int32_t *qcols[SCARA_MAX_JOINTS];
    for (unsigned j = 0; j < n && st == SCARA_OK; ++j)
    {
        /* q LSB: 1 nrad (nm) unless a step needs more than 30000 of them or the range more
         * than 2e9 */
        const double need = fmax(step_max[j] * 1e12 / 30000.0, q_abs_max[j] * 1e12 / 2.0e9);
        h.loop[j].q_lsb_p = need > 1000.0 ? (uint32_t)ceil(need) : 1000u;
        st = scara_vtab_quantize_position(&q[(size_t)j * ns], ns, h.loop[j].q_lsb_p, &qi[(size_t)j * ns],
                                          &files->loop[j].q_quantisation);
        int32_t q0 = 0;
        if (st == SCARA_OK)
        {
            st = scara_vtab_quantize_position(&q_start[j], 1, h.loop[j].q_lsb_p, &q0, NULL);
        }
        h.loop[j].q0 = q0;
        qcols[j] = &qi[(size_t)j * ns];
        files->loop[j].q_lsb = h.loop[j].q_lsb_p * 1e-12;
        if (st == SCARA_OK)
        {
            st =
                design_loop(pr, j, j_mean[j], u_end[j], h.lsb_uv[j], max_abs[j], &files->loop[j], &h.loop[j]);
        }
    }
    if (st == SCARA_OK)
    {
        st = emit_table(files, &h, cols, qcols, hdr);
    }
    free(q);
    free(qi);
    return st;
}

static void render_table_csv(sbuf_t *f, unsigned n, uint32_t ns, double dt, const int16_t *codes,
                             const scara_vtab_header_t *hdr)
{
    sb_char(f, 't');
    for (unsigned j = 0; j < n; ++j)
    {
        sb_str(f, ",U");
        sb_u(f, j + 1);
    }
    sb_char(f, '\n');
    for (uint32_t k = 0; k < ns; ++k)
    {
        sb_f(f, k * dt, 6);
        for (unsigned j = 0; j < n; ++j)
        {
            sb_char(f, ',');
            sb_f(f, codes[(size_t)j * ns + k] * (hdr->lsb_uv[j] * 1e-6), 6);
        }
        sb_char(f, '\n');
    }
}

/* pts[k]: the plan at k dt, k = 0..ns */
static void render_trajectory_csv(sbuf_t *f, const scara_plan_problem_t *pr, const scara_plan_point_t *pts,
                                  uint32_t ns)
{
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    static const char *const names[5] = {"q", "qd", "qdd", "U", "I"};
    sb_str(f, "t,gamma,gamma_d,gamma_dd,gamma_ddd");
    for (unsigned c = 0; c < 5; ++c)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            sb_char(f, ',');
            sb_str(f, names[c]);
            sb_u(f, j + 1);
        }
    }
    sb_char(f, '\n');
    for (uint32_t k = 0; k <= ns; ++k)
    {
        const scara_plan_point_t *p = &pts[k];
        sb_f(f, k * dt, 6);
        for (unsigned c = 0; c < 4; ++c)
        {
            sb_char(f, ',');
            sb_g(f, p->x[c], 17);
        }
        const scara_real_t *vals[5] = {p->sample.q, p->sample.qd, p->sample.qdd, p->sample.u, p->sample.i};
        for (unsigned c = 0; c < 5; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                sb_char(f, ',');
                sb_g(f, vals[c][j], 12);
            }
        }
        sb_char(f, '\n');
    }
}

/* The unit of a limit of joint j (scara_rrp's joint 3 is prismatic). */
static const char *unit(const scara_plan_problem_t *pr, scara_limit_kind_t k, unsigned j)
{
    static const char *const rev[SCARA_LIM_COUNT] = {"V",       "A",       "A/s", "rad/s",
                                                     "rad/s^2", "rad/s^3", "rad", "A"};
    static const char *const lin[SCARA_LIM_COUNT] = {"V", "A", "A/s", "m/s", "m/s^2", "m/s^3", "m", "A"};
    return pr->robot.model == SCARA_MODEL_RRP && j == 2 ? lin[k] : rev[k];
}

/* An accepted plan may exceed a limit by up to the tolerance (check grid or held table): say
 * which, for which joint, and by how much. */
static void tolerance_warnings(const scara_plan_problem_t *pr, const scara_plan_result_t *res,
                               scara_plan_files_t *files)
{
    const double tol = pr->settings.tolerance;
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        for (unsigned j = 0; j < pr->robot.n_joints && files->n_warnings < SCARA_PLAN_MAX_WARNINGS; ++j)
        {
            const double e = res->excess[k][j];
            if (!(e > 0.0 && isfinite(e)))
            {
                continue;
            }
            if (k == SCARA_LIM_Q)
            {
                snprintf(
                    files->warnings[files->n_warnings++], sizeof files->warnings[0],
                    "q of joint %u leaves [q_min, q_max] by %.3g %% of its half-width on the check grid, "
                    "within the tolerance of %.3g %%",
                    j + 1, 100.0 * e, 100.0 * tol);
                continue;
            }
            const char *u = unit(pr, (scara_limit_kind_t)k, j);
            snprintf(files->warnings[files->n_warnings++], sizeof files->warnings[0],
                     "%s of joint %u exceeds its limit by %.3g %% on the check grid (peak %.6g %s, limit "
                     "%.6g %s), "
                     "within the tolerance of %.3g %%",
                     scara_limit_str((scara_limit_kind_t)k), j + 1, 100.0 * e, res->peak[k][j], u,
                     res->limit[k][j], u, 100.0 * tol);
        }
    }
    for (unsigned j = 0; j < pr->robot.n_joints && files->n_warnings < SCARA_PLAN_MAX_WARNINGS; ++j)
    {
        const double b = res->limit[SCARA_LIM_DI][j];
        if (isfinite(b) && b > 0.0 && res->peak_di_hold[j] > b)
        {
            snprintf(
                files->warnings[files->n_warnings++], sizeof files->warnings[0],
                "dI of joint %u exceeds its limit by %.3g %% on the held table (%.6g A/s, limit %.6g A/s), "
                "within the tolerance of %.3g %%",
                j + 1, 100.0 * (res->peak_di_hold[j] / b - 1.0), res->peak_di_hold[j], b, 100.0 * tol);
        }
    }
}

/* A joint that needs voltage to stay put at the end (gravity on scara_rrp's axis 3) drops when
 * a version-1 drive falls to 0 V after the table: say so. (A version-2 drive holds it.) */
static void find_warnings(const scara_plan_problem_t *pr, const scara_jpath_t *jp,
                          const scara_plan_result_t *res, scara_plan_files_t *files)
{
    const scara_profile_t *prof = &res->profile;
    scara_plan_point_t end;
    scara_plan_point(pr, jp, prof, prof->tf, &end);
    files->n_warnings = 0;
    tolerance_warnings(pr, res, files);
    for (unsigned j = 0;
         files->table_version == 1u && j < pr->robot.n_joints && files->n_warnings < SCARA_PLAN_MAX_WARNINGS;
         ++j)
    {
        if (fabs(end.sample.u[j]) > 1e-3)
        {
            snprintf(files->warnings[files->n_warnings++], sizeof files->warnings[0],
                     "joint %u needs %.3f V (%.3f A) to hold at the end; the drive plays 0 V after the "
                     "table, so without a brake or a hold it moves",
                     j + 1, end.sample.u[j], end.sample.i[j]);
        }
    }
}

/* "key": number with printf's %.<prec>g */
static void json_g(sbuf_t *f, const char *key, double v, int prec)
{
    sb_str(f, key);
    sb_g(f, v, prec);
}

static void render_plan_json(sbuf_t *f, const char *name, const scara_plan_problem_t *pr,
                             const scara_plan_result_t *res, const scara_plan_files_t *files,
                             const scara_vtab_header_t *hdr)
{
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    sb_str(f, "{\n  \"format\": \"scara-plan/1\",\n  \"task\": ");
    json_string(f, name);
    sb_str(f, ",\n  \"method\": \"");
    sb_str(f, pr->settings.method == SCARA_METHOD_THESIS ? "thesis" : "auto");
    sb_str(f, "\",\n");
    json_g(f, "  \"status\": \"ok\",\n  \"tf\": ", res->profile.tf, 9);
    json_g(f, ",\n  \"tf_start\": ", res->tf_start, 9);
    sb_str(f, ",\n  \"iterations\": ");
    sb_u(f, res->iterations);
    sb_str(f, ",\n  \"rounds\": ");
    sb_u(f, res->rounds);
    sb_str(f, ",\n  \"wall_s\": ");
    sb_f(f, res->wall_s, 4);
    sb_str(f, ",\n  \"cpu_s\": ");
    sb_f(f, res->cpu_s, 4);
    sb_str(f, ",\n  \"grid\": ");
    sb_u(f, res->grid);
    sb_str(f, ",\n  \"dense_grid\": ");
    sb_u(f, res->dense_grid);
    json_g(f, ",\n  \"dense_dt_max\": ", res->dense_dt_max, 6);
    json_g(f, ",\n  \"max_violation_grid\": ", res->max_violation_grid, 6);
    json_g(f, ",\n  \"max_violation_dense\": ", res->max_violation_dense, 6);
    json_g(f, ",\n  \"max_violation_hold\": ",
           isfinite(res->max_violation_hold) ? res->max_violation_hold : -1.0, 6);
    sb_str(f, ",\n  \"dI_hold_peak\": ");
    json_array(f, res->peak_di_hold, n);
    sb_str(f, ",\n  \"warnings\": [");
    for (unsigned w = 0; w < files->n_warnings; ++w)
    {
        sb_str(f, w ? ",\n    " : "\n    ");
        json_string(f, files->warnings[w]);
    }
    sb_str(f, files->n_warnings ? "\n  ],\n" : "],\n");
    /* which solver planned it: SLSQP (NLopt), or the speed-only case's barrier method */
    sb_str(f, res->newton_steps
                  ? "  \"solver\": \"log-barrier Newton (joint speeds alone)\", \"newton_steps\": "
                  : "  \"solver\": \"SLSQP (NLopt)\", \"newton_steps\": ");
    sb_u(f, res->newton_steps);
    /* the refine after SLSQP (plan_refine.c): its Newton steps, t_f before and after it */
    sb_str(f, ", \"refine_steps\": ");
    sb_u(f, res->refine_steps);
    json_g(f, ", \"tf_refine_in\": ", res->tf_refine_in, 9);
    json_g(f, ", \"tf_refine_out\": ", res->tf_refine_out, 9);
    sb_str(f, ",\n");
    /* NLopt's own account of every SLSQP run */
    sb_str(f, "  \"nlopt\": {\"algorithm\": \"");
    sb_str(f, nlopt_algorithm_name(NLOPT_LD_SLSQP));
    sb_str(f, "\", \"runs\": [");
    const unsigned n_rec = res->n_solves < SCARA_PLAN_MAX_SOLVES ? res->n_solves : SCARA_PLAN_MAX_SOLVES;
    for (unsigned r = 0; r < n_rec; ++r)
    {
        const scara_plan_solve_record_t *rec = &res->solves[r];
        sb_str(f, r ? ",\n    {\"round\": " : "\n    {\"round\": ");
        sb_u(f, rec->round);
        sb_str(f, ", \"grid\": ");
        sb_u(f, rec->grid);
        sb_str(f, ", \"constraints\": ");
        sb_u(f, rec->constraints);
        sb_str(f, ", \"evaluations\": ");
        sb_u(f, rec->evaluations);
        sb_str(f, ", \"result\": \"");
        sb_str(f, nlopt_result_to_string((nlopt_result)rec->nlopt_result));
        sb_str(f, "\", \"code\": ");
        sb_i(f, rec->nlopt_result);
        json_g(f, ", \"tf\": ", rec->tf, 9);
        sb_char(f, '}');
    }
    sb_str(f, n_rec ? "\n  ], \"runs_total\": " : "], \"runs_total\": ");
    sb_u(f, res->n_solves);
    sb_str(f, "},\n");
    if (res->warm_from > 0)
    {
        /* the move to a finer basis, where it ran */
        sb_str(f, "  \"warm\": {\"from_coefficients\": ");
        sb_u(f, res->warm_from);
        json_g(f, ", \"tf_from\": ", res->warm_tf_from, 9);
        sb_str(f, res->warm_kept ? ", \"kept\": true},\n" : ", \"kept\": false},\n");
    }
    sb_str(f, "  \"active\": [");
    for (unsigned s = 0; s < res->n_spans; ++s)
    {
        sb_str(f, s ? ",\n    {\"limit\": \"" : "\n    {\"limit\": \"");
        sb_str(f, scara_limit_str(res->spans[s].limit));
        sb_str(f, "\", \"joint\": ");
        sb_u(f, res->spans[s].joint + 1);
        json_g(f, ", \"t0\": ", res->spans[s].t0, 6);
        json_g(f, ", \"t1\": ", res->spans[s].t1, 6);
        sb_char(f, '}');
    }
    sb_str(f, res->n_spans ? "\n  ],\n  \"peaks\": {" : "],\n  \"peaks\": {");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        sb_str(f, k ? ",\n    \"" : "\n    \"");
        sb_str(f, scara_limit_str((scara_limit_kind_t)k));
        sb_str(f, "\": ");
        json_array(f, res->peak[k], n);
    }
    sb_str(f, "\n  },\n  \"limits\": {");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        sb_str(f, k ? ",\n    \"" : "\n    \"");
        sb_str(f, scara_limit_str((scara_limit_kind_t)k));
        sb_str(f, "\": ");
        json_array(f, res->limit[k], n);
    }
    json_g(f, "\n  },\n  \"table\": {\"period_s\": ", dt, 9);
    sb_str(f, ", \"samples\": ");
    sb_u(f, hdr->n_samples);
    sb_str(f, ", \"lsb_uV\": [");
    for (unsigned j = 0; j < n; ++j)
    {
        sb_str(f, j ? ", " : "");
        sb_u(f, hdr->lsb_uv[j]);
    }
    sb_str(f, "], \"quantisation_error_V\": ");
    json_array(f, files->quantisation_error, n);
    sb_str(f, ", \"crc32c\": [");
    for (unsigned j = 0; j < n; ++j)
    {
        sb_str(f, j ? ", " : "");
        sb_u(f, hdr->joint_crc[j]);
    }
    sb_str(f, "], \"version\": ");
    sb_u(f, files->table_version);
    if (files->table_version == 2u)
    {
        sb_str(f, ", \"loop\": [");
        for (unsigned j = 0; j < n; ++j)
        {
            const scara_plan_loop_t *l = &files->loop[j];
            sb_str(f, j ? ",\n    {\"joint\": " : "\n    {\"joint\": ");
            sb_u(f, j + 1);
            json_g(f, ", \"inertia\": ", l->j, 6);
            json_g(f, ", \"bandwidth_hz\": ", l->bandwidth_hz, 6);
            json_g(f, ", \"kp\": ", l->kp, 9);
            json_g(f, ", \"ki\": ", l->ki, 9);
            json_g(f, ", \"kd\": ", l->kd, 9);
            json_g(f, ", \"tau_d_s\": ", l->tau_d, 9);
            json_g(f, ", \"phase_margin_deg\": ", l->phase_margin_deg, 4);
            json_g(f, ", \"gain_margin_dB\": ", isfinite(l->gain_margin_db) ? l->gain_margin_db : 999.0, 4);
            json_g(f, ", \"u_sat_V\": ", l->u_sat, 6);
            json_g(f, ", \"u_hold_V\": ", l->u_hold, 6);
            sb_str(f, ", \"safe_state\": \"");
            sb_str(f, l->safe_hold ? "hold" : "coast");
            json_g(f, "\", \"q_lsb\": ", l->q_lsb, 6);
            json_g(f, ", \"q_quantisation\": ", l->q_quantisation, 3);
            sb_char(f, '}');
        }
        sb_str(f, "\n  ]");
    }
    json_g(f, "},\n  \"headroom\": {\"u\": ", pr->settings.u_headroom, 6);
    json_g(f, ", \"i\": ", pr->settings.i_headroom, 6);
    sb_str(f, ", \"why\": \"share of U_max and I_max left to the drive's loop: the plan meets (1 - u) U_max "
              "and (1 - i) I_max\"}");
    sb_str(f, ",\n  \"profile\": {\"form\": \"");
    sb_str(f, res->profile.phase ? "phase" : "time");
    json_g(f, "\", \"gamma_f\": ", res->profile.gamma_f, 17);
    sb_str(f, ", \"degree\": ");
    sb_u(f, res->profile.degree);
    sb_str(f, ", \"knots\": ");
    json_array(f, res->profile.knots, res->profile.n_coef + res->profile.degree + 1);
    sb_str(f, ", \"coef\": ");
    json_array(f, res->profile.coef, res->profile.n_coef);
    sb_str(f, "}\n}\n");
}

/* scara_plan_render; table: the plan's table as scara_plan_table samples it (NULL: sample it
 * here). */
static scara_status_t render(const char *name, const scara_plan_problem_t *pr, const scara_plan_result_t *res,
                             const double *table, scara_plan_files_t *files)
{
    static const char *const names[SCARA_PLAN_N_FILES] = {"plan.json", "table.vtab", "table.csv",
                                                          "trajectory.csv"};
    if (files == NULL)
    {
        return SCARA_E_ARG;
    }
    memset(files, 0, sizeof *files);
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        files->file[i].name = names[i];
    }
    if (name == NULL || pr == NULL || res == NULL || res->status != SCARA_OK)
    {
        return fail(files, SCARA_E_ARG, "no finished plan to render");
    }
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    const double n_real = ceil(res->profile.tf / dt - 1e-9);
    if (!(n_real >= 1.0 && n_real <= (double)SCARA_VTAB_MAX_SAMPLES))
    {
        return fail(files, SCARA_E_CAPACITY, "the table would need more samples than a table holds");
    }
    const uint32_t ns = (uint32_t)n_real;
    scara_jpath_t jp;
    scara_status_t st = scara_jpath_init(&jp, &pr->robot, &pr->path, NULL);
    if (st != SCARA_OK)
    {
        return fail(files, st, "path set-up");
    }
    double *volts = table != NULL ? NULL : malloc(sizeof(double) * ns * n);
    int16_t *codes = malloc(sizeof(int16_t) * ns * n);
    /* the plan at every table boundary k dt, k = 0..ns: the position references and the
     * trajectory's rows */
    scara_plan_point_t *pts = malloc(sizeof(scara_plan_point_t) * ((size_t)ns + 1u));
    if ((volts == NULL && table == NULL) || codes == NULL || pts == NULL)
    {
        free(volts);
        free(codes);
        free(pts);
        return fail(files, SCARA_E_INTERNAL, "out of memory");
    }
    for (uint32_t k = 0; k <= ns && st == SCARA_OK; ++k)
    {
        st = scara_plan_point(pr, &jp, &res->profile, k * dt, &pts[k]);
    }
    scara_vtab_header_t hdr;
    if (st == SCARA_OK && table == NULL)
    {
        st = scara_plan_table(pr, &jp, &res->profile, dt, ns, volts);
    }
    if (st != SCARA_OK)
    {
        free(volts);
        free(codes);
        free(pts);
        return fail(files, st, "sampling the voltage table");
    }
    st = render_vtab(pr, pts, table != NULL ? table : volts, ns, files, codes, &hdr);
    free(volts);
    if (st != SCARA_OK)
    {
        free(codes);
        free(pts);
        return fail(files, st, "encoding the voltage table");
    }
    find_warnings(pr, &jp, res, files);
    files->n_samples = ns;
    for (unsigned i = 0; i < SCARA_PLAN_N_FILES; ++i)
    {
        if (i == SCARA_PLAN_FILE_VTAB)
        {
            continue;
        }
        sbuf_t f = {NULL, 0, 0, 0};
        if (i == SCARA_PLAN_FILE_JSON)
        {
            render_plan_json(&f, name, pr, res, files, &hdr);
        }
        else if (i == SCARA_PLAN_FILE_TABLE_CSV)
        {
            render_table_csv(&f, n, ns, dt, codes, &hdr);
        }
        else
        {
            render_trajectory_csv(&f, pr, pts, ns);
        }
        if (f.failed || f.p == NULL)
        {
            free(f.p);
            free(codes);
            free(pts);
            return fail(files, SCARA_E_INTERNAL, "out of memory");
        }
        f.p[f.len] = '\0';
        files->file[i].data = f.p;
        files->file[i].len = f.len;
    }
    free(codes);
    free(pts);
    return SCARA_OK;
}

scara_status_t scara_plan_render(const char *name, const scara_plan_problem_t *pr,
                                 const scara_plan_result_t *res, scara_plan_files_t *files)
{
    return render(name, pr, res, NULL, files);
}

scara_status_t scara_plan_solve_render(const char *name, const scara_plan_problem_t *pr,
                                       scara_plan_result_t *res, scara_plan_files_t *files)
{
    if (files == NULL)
    {
        return SCARA_E_ARG;
    }
    double *table = NULL;
    const scara_status_t st = plan_solve_keep(pr, res, &table);
    /* after a failed solve files is left empty with the message of a render without a plan */
    const scara_status_t rst = render(name, pr, st == SCARA_OK ? res : NULL, table, files);
    free(table);
    return st != SCARA_OK ? st : rst;
}
