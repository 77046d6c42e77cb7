/* The planner's problem set up as scara_plan_solve sets it up, for the white-box suites of
 * lib/plan (test_plan_grad, test_plan_polish): scara_plan_path_analyse, plan_setup, the coarse
 * grid SLSQP runs on (auto), plan_initial_shape, plan_feasible_z, plan_phase_start. Header-only:
 * each suite keeps the task, problem and result in its own statics. */
#ifndef PLAN_FIXTURE_H
#define PLAN_FIXTURE_H

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plan_internal.h"
#include "scara_task.h"
#include "unity.h"

/* name: a shipped task (tools/tasks/NAME.json) or a path (it has a '/'); table_dt > 0 replaces
 * the task's table period. x0: the smoothstep stretched until feasible on the coarse grid, x1
 * (when had) the phase-plane start stretched so. Returns whether x1 was had. */
static int plan_fixture_setup(const char *name, scara_method_t method, double table_dt, scara_task_t *task,
                              plan_t *pb, scara_plan_result_t *res, double *x0, double *x1)
{
    char path[256];
    if (strchr(name, '/') != NULL)
    {
        snprintf(path, sizeof path, "%s", name);
    }
    else
    {
        snprintf(path, sizeof path, "tools/tasks/%s.json", name);
    }
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, scara_task_load_file(path, task, &err), err.field);
    task->problem.settings.method = method;
    task->problem.settings.progress = NULL;
    if (table_dt > 0.0)
    {
        task->problem.settings.table_dt = table_dt;
    }
    memset(pb, 0, sizeof *pb);
    memset(res, 0, sizeof *res);
    pb->pr = &task->problem;
    pb->opts = &task->problem.settings;
    pb->res = res;
    pb->gamma_f = task->problem.path.gamma_f;
    scara_plan_path_info_t info;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_plan_path_analyse(pb->pr, SCARA_PLAN_PATH_SCAN, &pb->jpath, &info));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_setup(pb));
    const unsigned coarse =
        pb->phase && 10 * pb->n_coef < pb->pr->settings.grid ? 10 * pb->n_coef : pb->pr->settings.grid;
    if (coarse != pb->grid)
    {
        TEST_ASSERT_EQUAL_INT(SCARA_OK, plan_set_grid(pb, coarse));
    }
    plan_initial_shape(pb);
    for (unsigned i = 0; i < pb->n_free; ++i)
    {
        x0[i] = pb->coef[pb->lo + i];
    }
    pb->t_scale = info.t_velocity > 1e-3 ? info.t_velocity : 1e-3;
    x0[pb->n_free] = 1.0;
    x0[pb->n_free] = plan_feasible_z(pb, x0, 1.0);
    TEST_ASSERT_TRUE(isfinite(x0[pb->n_free]));
    int have1 = 0;
    if (pb->phase && pb->bounded)
    {
        memcpy(x1, x0, sizeof(double) * (pb->n_free + 1));
        if (plan_phase_start(pb, x1, 8))
        {
            x1[pb->n_free] = plan_feasible_z(pb, x1, 0.98 * x1[pb->n_free]);
            have1 = isfinite(x1[pb->n_free]);
        }
    }
    return have1;
}

#endif
