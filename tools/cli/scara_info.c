/* scara-info: load a task, map its path to joint space and print a short model summary.
 *
 * The first step of the main job (make demo): it shows whether the arm can follow the path
 * at all, how far it stays from the workspace boundary and singularities, how fast each joint
 * turns per unit path speed, and what the motors must supply at rest.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "cli_task.h"
#include "scara_kin.h"
#include "scara_plan.h"
#include "scara_task.h"

#define SCAN 10000 /* samples of gamma for the summary */

static const char *path_kind_str(scara_path_kind_t kind)
{
    switch (kind)
    {
    case SCARA_PATH_SPIRAL:
        return "spiral";
    case SCARA_PATH_LINE:
        return "line";
    case SCARA_PATH_ARC:
        return "arc";
    case SCARA_PATH_SPLINE:
        return "spline";
    }
    return "?";
}

/* "FILE: path refused at gamma = G: reason: the measure and its bound" on stderr. */
static int refuse(const char *file, const scara_robot_t *rb, const scara_path_t *path, double gamma,
                  scara_status_t st)
{
    scara_real_t r[SCARA_PATH_ORDERS][3], q[SCARA_MAX_JOINTS] = {0, 0, 0};
    scara_path_eval(path, (scara_real_t)gamma, r);
    double reach = hypot(r[0][0], r[0][1]);
    char why[200] = "";
    if (st == SCARA_E_SINGULAR)
    {
        (void)scara_kin_ik(rb, r[0], path->elbow, q);
        snprintf(why, sizeof why, ": |sin q2| = %.4f, refused below %.2f (SCARA_KIN_SINGULAR_TOL)",
                 fabs(sin(q[1])), (double)SCARA_KIN_SINGULAR_TOL);
    }
    else if (st == SCARA_E_UNREACHABLE)
    {
        snprintf(why, sizeof why, ": the tip is %.4f m from the base, the arm reaches %.4f .. %.4f m", reach,
                 fabs(rb->l1 - rb->l2), rb->l1 + rb->l2);
    }
    fprintf(stderr, "%s: path refused at gamma = %.6f: %s%s\n", file, gamma, scara_status_str(st), why);
    return CLI_REFUSED_PATH;
}

static const char *const operands[] = {"TASK.json"};
static const int exit_codes[] = {CLI_OK, CLI_USAGE, CLI_INVALID_INPUT, CLI_REFUSED_PATH, CLI_IO, -1};

static int run(void *ctx, char **ops, int n_ops)
{
    (void)ctx;   /* no options */
    (void)n_ops; /* one: the spec says so */
    const char *file = ops[0];
    static scara_task_t task;
    int loaded = cli_load_task(file, &task);
    if (loaded != CLI_OK)
    {
        return loaded;
    }
    scara_status_t st = SCARA_OK;
    const scara_robot_t *rb = &task.problem.robot;
    const scara_path_t *path = &task.problem.path;
    const unsigned n = rb->n_joints;
    printf("task %s: %s, %u joints (%s)\n", task.name, rb->model == SCARA_MODEL_RRP ? "scara_rrp" : "scara2r",
           n, file);

    scara_jpath_t jp;
    scara_plan_path_info_t info;
    st = scara_plan_path_analyse(&task.problem, SCAN, &jp, &info);
    if (st != SCARA_OK)
    {
        return refuse(file, rb, path, info.fail_gamma, st);
    }
    scara_jgeom_t g0, g1;
    (void)scara_jpath_eval(&jp, 0, &g0);
    (void)scara_jpath_eval(&jp, path->gamma_f, &g1);
    printf("path: %s, gamma 0 .. %.4f, elbow %s\n", path_kind_str(path->kind), path->gamma_f,
           path->elbow > 0 ? "positive" : "negative");
    printf("  start r = (%.4f, %.4f, %.4f) m, end r = (%.4f, %.4f, %.4f) m\n", g0.r[0][0], g0.r[0][1],
           g0.r[0][2], g1.r[0][0], g1.r[0][1], g1.r[0][2]);

    double inner = fabs(rb->l1 - rb->l2), outer = rb->l1 + rb->l2;
    printf("reach: tip %.3f .. %.3f m from the base, workspace %.3f .. %.3f m (margins %.3f, %.3f m)\n",
           info.min_reach, info.max_reach, inner, outer, info.min_reach - inner, outer - info.max_reach);
    printf("  min |sin q2| = %.3f at gamma = %.4f (refused below %.2f)\n", info.min_abs_sin_q2,
           info.gamma_min_sin_q2, (double)SCARA_KIN_SINGULAR_TOL);
    for (unsigned j = 0; j < n; ++j)
    {
        int prismatic = rb->model == SCARA_MODEL_RRP && j == 2;
        double k = prismatic ? 1.0 : 180.0 / 3.14159265358979;
        printf("joint %u: q %.3f .. %.3f %s, peak |dq/dgamma| %.4f %s per unit of gamma\n", j + 1,
               info.q_min[j] * k, info.q_max[j] * k, prismatic ? "m" : "deg", info.dq_max[j],
               prismatic ? "m" : "rad");
    }
    printf("velocity limits alone: minimum time %.4f s (integral of max_i |q_i'| / qd_max_i dgamma)\n",
           info.t_velocity);

    /* at rest at the start: gravity only; to start moving the motors must also beat Coulomb */
    scara_plan_static_t rest;
    (void)scara_plan_static_check(&task.problem, &jp, &info, &rest);
    for (unsigned j = 0; j < n; ++j)
    {
        printf("joint %u at rest: hold %.4f N m (%.3f A), breakaway %.4f N m (%.3f A, I_max %s%.3g A)\n",
               j + 1, rest.hold_torque[j],
               rest.hold_torque[j] / (task.problem.motors[j].gear * task.problem.motors[j].kt),
               rest.breakaway_torque[j], rest.breakaway_current[j],
               isfinite(task.problem.limits.i_max[j]) ? "" : "none ",
               isfinite(task.problem.limits.i_max[j]) ? task.problem.limits.i_max[j] : 0.0);
    }
    /* what no timing can meet (the planner refuses it as infeasible, exit 4): said, not refused */
    printf("static check: %s\n", rest.status == SCARA_OK ? "ok" : rest.message);
    return CLI_OK;
}

int main(int argc, char **argv)
{
    const cli_spec_t spec = {
        "scara-info",
        "TASK.json",
        "Loads a scara-task/1 file, maps the path to joint space and prints a summary on stdout:\n"
        "reach margins, the distance from singularities (|sin q2|), joint ranges, the\n"
        "velocity-only minimum time, the currents needed at rest and the static check (limits no\n"
        "timing can meet: the joint range, holding and breakaway currents; the planner's exit 4).\n"
        "A path the planner would refuse (unreachable or near-singular) is refused here too, with\n"
        "the measure and its bound.\n",
        NULL,
        0,
        operands,
        1,
        1,
        exit_codes};
    return cli_main(&spec, argc, argv, run, NULL);
}
