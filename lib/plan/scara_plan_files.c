/* scara_plan_files.c: a finished plan as the files scara-plan writes (lib/plan/README.md,
 * "Outputs"), rendered in memory so that every caller (the CLI, the Python binding) writes the
 * same bytes. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <nlopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scara_dyn.h"
#include "scara_plan.h"
#include "scara_tune.h"
#include "scara_vtab.h"

/* A JSON string: task names may hold quotes and backslashes (control characters are refused
 * by the task reader). */
static void json_string(FILE *f, const char *str)
{
    fputc('"', f);
    for (const char *c = str; *c != '\0'; ++c)
    {
        if (*c == '"' || *c == '\\')
        {
            fputc('\\', f);
        }
        fputc(*c, f);
    }
    fputc('"', f);
}

static void json_array(FILE *f, const double *v, unsigned n)
{
    fputc('[', f);
    for (unsigned j = 0; j < n; ++j)
    {
        if (isfinite(v[j]))
        {
            fprintf(f, "%s%.9g", j ? ", " : "", v[j]);
        }
        else
        {
            fprintf(f, "%snull", j ? ", " : "");
        }
    }
    fputc(']', f);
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
 * lib/vtab/README.md "Version 2") with the loop of design_loop. codes receives the samples. */
static scara_status_t render_vtab(const scara_plan_problem_t *pr, const scara_jpath_t *jp,
                                  const scara_profile_t *prof, const double *volts, uint32_t ns,
                                  scara_plan_files_t *files, int16_t *codes, scara_vtab_header_t *hdr)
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
    scara_plan_point_t pt;
    scara_status_t st = scara_plan_point(pr, jp, prof, 0.0, &pt);
    for (unsigned j = 0; j < n; ++j)
    {
        q_start[j] = pt.sample.q[j];
        q_abs_max[j] = fabs(q_start[j]);
    }
    for (uint32_t k = 0; k < ns && st == SCARA_OK; ++k)
    {
        st = scara_plan_point(pr, jp, prof, (double)(k + 1u) * dt, &pt);
        scara_real_t mass[SCARA_MAX_JOINTS][SCARA_MAX_JOINTS];
        scara_dyn_mass(&pr->robot, pt.sample.q, mass);
        for (unsigned j = 0; j < n; ++j)
        {
            const double prev = k == 0 ? q_start[j] : q[(size_t)j * ns + k - 1u];
            q[(size_t)j * ns + k] = pt.sample.q[j];
            step_max[j] = fmax(step_max[j], fabs(pt.sample.q[j] - prev));
            q_abs_max[j] = fmax(q_abs_max[j], fabs(pt.sample.q[j]));
            j_mean[j] += mass[j][j] / ns;
        }
    }
    /* the last point, at ns dt >= tf: the motion is at rest at its end */
    const double *u_end = pt.sample.u;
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

static void render_table_csv(FILE *f, unsigned n, uint32_t ns, double dt, const int16_t *codes,
                             const scara_vtab_header_t *hdr)
{
    fprintf(f, "t");
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, ",U%u", j + 1);
    }
    fputc('\n', f);
    for (uint32_t k = 0; k < ns; ++k)
    {
        fprintf(f, "%.6f", k * dt);
        for (unsigned j = 0; j < n; ++j)
        {
            fprintf(f, ",%.6f", codes[(size_t)j * ns + k] * (hdr->lsb_uv[j] * 1e-6));
        }
        fputc('\n', f);
    }
}

static void render_trajectory_csv(FILE *f, const scara_plan_problem_t *pr, const scara_jpath_t *jp,
                                  const scara_profile_t *prof, uint32_t ns)
{
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    static const char *const names[5] = {"q", "qd", "qdd", "U", "I"};
    fprintf(f, "t,gamma,gamma_d,gamma_dd,gamma_ddd");
    for (unsigned c = 0; c < 5; ++c)
    {
        for (unsigned j = 0; j < n; ++j)
        {
            fprintf(f, ",%s%u", names[c], j + 1);
        }
    }
    fputc('\n', f);
    for (uint32_t k = 0; k <= ns; ++k)
    {
        scara_plan_point_t p;
        scara_plan_point(pr, jp, prof, k * dt, &p);
        fprintf(f, "%.6f,%.17g,%.17g,%.17g,%.17g", k * dt, p.x[0], p.x[1], p.x[2], p.x[3]);
        const scara_real_t *vals[5] = {p.sample.q, p.sample.qd, p.sample.qdd, p.sample.u, p.sample.i};
        for (unsigned c = 0; c < 5; ++c)
        {
            for (unsigned j = 0; j < n; ++j)
            {
                fprintf(f, ",%.12g", vals[c][j]);
            }
        }
        fputc('\n', f);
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

static void render_plan_json(FILE *f, const char *name, const scara_plan_problem_t *pr,
                             const scara_plan_result_t *res, const scara_plan_files_t *files,
                             const scara_vtab_header_t *hdr)
{
    const unsigned n = pr->robot.n_joints;
    const double dt = pr->settings.table_dt;
    fprintf(f, "{\n  \"format\": \"scara-plan/1\",\n  \"task\": ");
    json_string(f, name);
    fprintf(f, ",\n  \"method\": \"%s\",\n", pr->settings.method == SCARA_METHOD_THESIS ? "thesis" : "auto");
    fprintf(f, "  \"status\": \"ok\",\n  \"tf\": %.9g,\n  \"tf_start\": %.9g,\n  \"iterations\": %u,\n",
            res->profile.tf, res->tf_start, res->iterations);
    fprintf(f, "  \"rounds\": %u,\n  \"wall_s\": %.4f,\n  \"grid\": %u,\n  \"dense_grid\": %u,\n",
            res->rounds, res->wall_s, res->grid, res->dense_grid);
    fprintf(f, "  \"max_violation_grid\": %.6g,\n  \"max_violation_dense\": %.6g,\n", res->max_violation_grid,
            res->max_violation_dense);
    fprintf(f, "  \"max_violation_hold\": %.6g,\n  \"dI_hold_peak\": ",
            isfinite(res->max_violation_hold) ? res->max_violation_hold : -1.0);
    json_array(f, res->peak_di_hold, n);
    fprintf(f, ",\n  \"warnings\": [");
    for (unsigned w = 0; w < files->n_warnings; ++w)
    {
        fprintf(f, "%s\n    ", w ? "," : "");
        json_string(f, files->warnings[w]);
    }
    fprintf(f, "%s],\n", files->n_warnings ? "\n  " : "");
    /* NLopt's own account of every SLSQP run */
    fprintf(f, "  \"nlopt\": {\"algorithm\": \"%s\", \"runs\": [", nlopt_algorithm_name(NLOPT_LD_SLSQP));
    const unsigned n_rec = res->n_solves < SCARA_PLAN_MAX_SOLVES ? res->n_solves : SCARA_PLAN_MAX_SOLVES;
    for (unsigned r = 0; r < n_rec; ++r)
    {
        const scara_plan_solve_record_t *rec = &res->solves[r];
        fprintf(f,
                "%s\n    {\"round\": %u, \"grid\": %u, \"constraints\": %u, \"evaluations\": %u, "
                "\"result\": \"%s\", \"code\": %d, \"tf\": %.9g}",
                r ? "," : "", rec->round, rec->grid, rec->constraints, rec->evaluations,
                nlopt_result_to_string((nlopt_result)rec->nlopt_result), rec->nlopt_result, rec->tf);
    }
    fprintf(f, "%s], \"runs_total\": %u},\n", n_rec ? "\n  " : "", res->n_solves);
    fprintf(f, "  \"active\": [");
    for (unsigned s = 0; s < res->n_spans; ++s)
    {
        fprintf(f, "%s\n    {\"limit\": \"%s\", \"joint\": %u, \"t0\": %.6g, \"t1\": %.6g}", s ? "," : "",
                scara_limit_str(res->spans[s].limit), res->spans[s].joint + 1, res->spans[s].t0,
                res->spans[s].t1);
    }
    fprintf(f, "%s],\n  \"peaks\": {", res->n_spans ? "\n  " : "");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        fprintf(f, "%s\n    \"%s\": ", k ? "," : "", scara_limit_str((scara_limit_kind_t)k));
        json_array(f, res->peak[k], n);
    }
    fprintf(f, "\n  },\n  \"limits\": {");
    for (unsigned k = 0; k < SCARA_LIM_COUNT; ++k)
    {
        fprintf(f, "%s\n    \"%s\": ", k ? "," : "", scara_limit_str((scara_limit_kind_t)k));
        json_array(f, res->limit[k], n);
    }
    fprintf(f, "\n  },\n  \"table\": {\"period_s\": %.9g, \"samples\": %u, \"lsb_uV\": [", dt,
            hdr->n_samples);
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, "%s%u", j ? ", " : "", hdr->lsb_uv[j]);
    }
    fprintf(f, "], \"quantisation_error_V\": ");
    json_array(f, files->quantisation_error, n);
    fprintf(f, ", \"crc32c\": [");
    for (unsigned j = 0; j < n; ++j)
    {
        fprintf(f, "%s%u", j ? ", " : "", hdr->joint_crc[j]);
    }
    fprintf(f, "], \"version\": %u", files->table_version);
    if (files->table_version == 2u)
    {
        fprintf(f, ", \"loop\": [");
        for (unsigned j = 0; j < n; ++j)
        {
            const scara_plan_loop_t *l = &files->loop[j];
            fprintf(
                f,
                "%s\n    {\"joint\": %u, \"inertia\": %.6g, \"bandwidth_hz\": %.6g, \"kp\": %.9g, "
                "\"ki\": %.9g, \"kd\": %.9g, \"tau_d_s\": %.9g, \"phase_margin_deg\": %.4g, "
                "\"gain_margin_dB\": %.4g, \"u_sat_V\": %.6g, \"u_hold_V\": %.6g, \"safe_state\": \"%s\", "
                "\"q_lsb\": %.6g, \"q_quantisation\": %.3g}",
                j ? "," : "", j + 1, l->j, l->bandwidth_hz, l->kp, l->ki, l->kd, l->tau_d,
                l->phase_margin_deg, isfinite(l->gain_margin_db) ? l->gain_margin_db : 999.0, l->u_sat,
                l->u_hold, l->safe_hold ? "hold" : "coast", l->q_lsb, l->q_quantisation);
        }
        fprintf(f, "\n  ]");
    }
    fprintf(f,
            "},\n  \"headroom\": {\"u\": %.6g, \"i\": %.6g, \"why\": \"share of U_max and I_max "
            "left to the drive's loop: the plan meets (1 - u) U_max and (1 - i) I_max\"}",
            pr->settings.u_headroom, pr->settings.i_headroom);
    fprintf(f, ",\n  \"profile\": {\"form\": \"%s\", \"gamma_f\": %.17g, \"degree\": %u, \"knots\": ",
            res->profile.phase ? "phase" : "time", res->profile.gamma_f, res->profile.degree);
    json_array(f, res->profile.knots, res->profile.n_coef + res->profile.degree + 1);
    fprintf(f, ", \"coef\": ");
    json_array(f, res->profile.coef, res->profile.n_coef);
    fprintf(f, "}\n}\n");
}

scara_status_t scara_plan_render(const char *name, const scara_plan_problem_t *pr,
                                 const scara_plan_result_t *res, scara_plan_files_t *files)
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
    double *volts = malloc(sizeof(double) * ns * n);
    int16_t *codes = malloc(sizeof(int16_t) * ns * n);
    if (volts == NULL || codes == NULL)
    {
        free(volts);
        free(codes);
        return fail(files, SCARA_E_INTERNAL, "out of memory");
    }
    scara_vtab_header_t hdr;
    st = scara_plan_table(pr, &jp, &res->profile, dt, ns, volts);
    if (st != SCARA_OK)
    {
        free(volts);
        free(codes);
        return fail(files, st, "sampling the voltage table");
    }
    st = render_vtab(pr, &jp, &res->profile, volts, ns, files, codes, &hdr);
    free(volts);
    if (st != SCARA_OK)
    {
        free(codes);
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
        scara_plan_file_t *o = &files->file[i];
        FILE *f = open_memstream(&o->data, &o->len);
        if (f == NULL)
        {
            free(codes);
            return fail(files, SCARA_E_INTERNAL, "out of memory");
        }
        if (i == SCARA_PLAN_FILE_JSON)
        {
            render_plan_json(f, name, pr, res, files, &hdr);
        }
        else if (i == SCARA_PLAN_FILE_TABLE_CSV)
        {
            render_table_csv(f, n, ns, dt, codes, &hdr);
        }
        else
        {
            render_trajectory_csv(f, pr, &jp, &res->profile, ns);
        }
        if (fclose(f) != 0 || o->data == NULL)
        {
            free(codes);
            return fail(files, SCARA_E_INTERNAL, "out of memory");
        }
    }
    free(codes);
    return SCARA_OK;
}
