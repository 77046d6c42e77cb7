/* Task reader: shipped tasks, the good/bad corpus, JSON strictness, errors, ownership.
 *
 * Paths are relative to the repository root: the working directory (as tests/run_tests.sh
 * runs the suites), or the first argument, or -DSCARA_TEST_ROOT="...".
 */
#define _POSIX_C_SOURCE 200809L /* opendir/readdir for the corpus folders */

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scara_task.h"
#include "unity.h"

#ifndef SCARA_TEST_ROOT
#define SCARA_TEST_ROOT "."
#endif

static const char *g_root = SCARA_TEST_ROOT;
static scara_task_t g_task; /* static: a task holds a spline table of a few kB */

void setUp(void)
{
}
void tearDown(void)
{
}

static const char *in_root(const char *rel)
{
    static char buf[4096];
    snprintf(buf, sizeof buf, "%s/%s", g_root, rel);
    return buf;
}

static scara_status_t load(const char *rel, scara_task_error_t *err)
{
    return scara_task_load_file(in_root(rel), &g_task, err);
}

static void load_ok(const char *rel)
{
    scara_task_error_t err;
    char msg[1200];
    scara_status_t st = load(rel, &err);
    snprintf(msg, sizeof msg, "%s: %s: %s", rel, err.field, err.reason);
    TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_OK, st, msg);
}

/* The whole file in a malloc'd buffer (caller frees). */
static char *read_text(const char *rel, size_t *len)
{
    FILE *fp = fopen(in_root(rel), "rb");
    char *buf;
    long size;
    TEST_ASSERT_NOT_NULL_MESSAGE(fp, rel);
    fseek(fp, 0, SEEK_END);
    size = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    buf = malloc((size_t)size + 1);
    TEST_ASSERT_NOT_NULL(buf);
    *len = fread(buf, 1, (size_t)size, fp);
    buf[*len] = '\0';
    fclose(fp);
    return buf;
}

static scara_status_t parse_str(const char *text, scara_task_error_t *err)
{
    return scara_task_parse(text, strlen(text), &g_task, err);
}

/* ---------------------------------------------------------------------------------------- */

static void test_task_load_ShouldFillThesisSpiralValues(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tools/tasks/thesis_spiral.json");
    TEST_ASSERT_EQUAL_STRING("thesis_spiral", t->name);
    TEST_ASSERT_EQUAL_INT(SCARA_MODEL_2R, t->problem.robot.model);
    TEST_ASSERT_EQUAL_UINT(2, t->problem.robot.n_joints);
    TEST_ASSERT_EQUAL_DOUBLE(0.21, t->problem.robot.l1);
    TEST_ASSERT_EQUAL_DOUBLE(0.30, t->problem.robot.l2);
    TEST_ASSERT_EQUAL_DOUBLE(3.70, t->problem.robot.zz1r);
    TEST_ASSERT_EQUAL_DOUBLE(0.08, t->problem.robot.zz2);
    TEST_ASSERT_EQUAL_DOUBLE(0.136, t->problem.robot.l1mx2);
    TEST_ASSERT_EQUAL_DOUBLE(-0.011, t->problem.robot.l1my2);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.ia[0]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.ia[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.07, t->problem.robot.fv[0]);
    TEST_ASSERT_EQUAL_DOUBLE(0.013, t->problem.robot.fv[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.62, t->problem.robot.fs[0]);
    TEST_ASSERT_EQUAL_DOUBLE(0.17, t->problem.robot.fs[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.02, t->problem.robot.eps_v);
    TEST_ASSERT_EQUAL_INT(SCARA_CONTACT_COULOMB, t->problem.robot.contact);
    TEST_ASSERT_EQUAL_DOUBLE(0.2, t->problem.robot.mu);
    TEST_ASSERT_EQUAL_DOUBLE(0.1, t->problem.robot.fn);
    TEST_ASSERT_EQUAL_DOUBLE(0.001, t->problem.robot.eps_t);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.m3);

    TEST_ASSERT_EQUAL_DOUBLE(3.0, t->problem.motors[0].r);
    TEST_ASSERT_EQUAL_DOUBLE(0.005, t->problem.motors[0].l);
    TEST_ASSERT_EQUAL_DOUBLE(0.08, t->problem.motors[0].kt);
    TEST_ASSERT_EQUAL_DOUBLE(0.08, t->problem.motors[0].kb);
    TEST_ASSERT_EQUAL_DOUBLE(60.0, t->problem.motors[0].gear);
    TEST_ASSERT_EQUAL_DOUBLE(4.0, t->problem.motors[1].r);
    TEST_ASSERT_EQUAL_DOUBLE(0.005, t->problem.motors[1].l);
    TEST_ASSERT_EQUAL_DOUBLE(0.06, t->problem.motors[1].kt);
    TEST_ASSERT_EQUAL_DOUBLE(0.06, t->problem.motors[1].kb);
    TEST_ASSERT_EQUAL_DOUBLE(30.0, t->problem.motors[1].gear);

    TEST_ASSERT_EQUAL_DOUBLE(20.0, t->problem.limits.u_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(20.0, t->problem.limits.u_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(5.0, t->problem.limits.i_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(4.0, t->problem.limits.i_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(2000.0, t->problem.limits.di_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(2000.0, t->problem.limits.di_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(3.0, t->problem.limits.i_rms_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(2.5, t->problem.limits.i_rms_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(1.5, t->problem.limits.qd_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(2.0, t->problem.limits.qd_max[1]);
    for (int i = 0; i < 2; ++i)
    {
        TEST_ASSERT_EQUAL_DOUBLE(-SCARA_NO_LIMIT, t->problem.limits.q_min[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.q_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.qdd_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.qddd_max[i]);
    }

    TEST_ASSERT_EQUAL_INT(SCARA_PATH_SPIRAL, t->problem.path.kind);
    TEST_ASSERT_EQUAL_DOUBLE(200.0 * 3.14159265358979323846 / 180.0, t->problem.path.gamma_f);
    TEST_ASSERT_EQUAL_INT(1, t->problem.path.elbow);

    TEST_ASSERT_EQUAL_INT(SCARA_METHOD_AUTO, t->problem.settings.method);
    TEST_ASSERT_EQUAL_UINT(5000, t->problem.settings.grid);
    TEST_ASSERT_EQUAL_DOUBLE(0.001, t->problem.settings.table_dt);
    TEST_ASSERT_EQUAL_UINT(10, t->problem.settings.degree);
    TEST_ASSERT_EQUAL_UINT(5, t->problem.settings.min_power);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.settings.tf_init);
    /* a file without headroom gets the documented defaults (tools/tasks/README.md) */
    TEST_ASSERT_EQUAL_DOUBLE(0.15, t->problem.settings.u_headroom);
    TEST_ASSERT_EQUAL_DOUBLE(0.20, t->problem.settings.i_headroom);
}

static void test_task_load_ShouldReadTheHeadroomFields(void)
{
    scara_task_error_t err;
    load_ok("tests/data/tasks/good/headroom_bounds.json");
    TEST_ASSERT_EQUAL_DOUBLE(0.0, g_task.problem.settings.u_headroom);
    TEST_ASSERT_EQUAL_DOUBLE(0.49, g_task.problem.settings.i_headroom);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, load("tests/data/tasks/bad/u_headroom_half.json", &err));
    TEST_ASSERT_EQUAL_STRING("planner.u_headroom", err.field);
}

static void test_task_load_ShouldGiveTheTorqueVariantOnlyCurrentLimitsOfTwentyAndSevenPointFiveNm(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tools/tasks/thesis_spiral_torque.json");
    TEST_ASSERT_EQUAL_STRING("thesis_spiral_torque", t->name);
    /* tau_max = N Kt I_max: 60 * 0.08 * I = 20 N m, 30 * 0.06 * I = 7.5 N m */
    TEST_ASSERT_DOUBLE_WITHIN(
        1e-12, 20.0, t->problem.motors[0].gear * t->problem.motors[0].kt * t->problem.limits.i_max[0]);
    TEST_ASSERT_DOUBLE_WITHIN(
        1e-12, 7.5, t->problem.motors[1].gear * t->problem.motors[1].kt * t->problem.limits.i_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(20.0 / 4.8, t->problem.limits.i_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(7.5 / 1.8, t->problem.limits.i_max[1]);
    for (int i = 0; i < 2; ++i)
    {
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.u_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.di_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.i_rms_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.fv[i]);
    }
    TEST_ASSERT_EQUAL_INT(SCARA_CONTACT_NONE, t->problem.robot.contact);
    TEST_ASSERT_EQUAL_DOUBLE(0.62, t->problem.robot.fs[0]);
    TEST_ASSERT_EQUAL_DOUBLE(3.490658503988659, t->problem.path.gamma_f);
}

static void test_task_load_ShouldComputeRrpBaseParametersFromPhysicalLinks(void)
{
    /* model.md sec. 2 with m = 1 kg, a = 0.5 m, izz = 1/12 kg m^2, l = 1 m, m3 = 1 kg */
    const double izz = 1.0 / 12.0;
    const scara_task_t *t = &g_task;
    load_ok("tools/tasks/thesis_rrp.json");
    TEST_ASSERT_EQUAL_INT(SCARA_MODEL_RRP, t->problem.robot.model);
    TEST_ASSERT_EQUAL_UINT(3, t->problem.robot.n_joints);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, izz + 0.25 + 1.0 + 1.0, t->problem.robot.zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, izz + 0.25 + 1.0, t->problem.robot.zz2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.5 + 1.0, t->problem.robot.l1mx2);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.l1my2);
    TEST_ASSERT_EQUAL_DOUBLE(1.0, t->problem.robot.m3);
    TEST_ASSERT_EQUAL_DOUBLE(9.81, t->problem.robot.g);
    for (int i = 0; i < 3; ++i)
    {
        TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.ia[i]);
        /* every limit of the RRP task is given */
        TEST_ASSERT_TRUE(isfinite(t->problem.limits.u_max[i]) && isfinite(t->problem.limits.i_max[i]));
        TEST_ASSERT_TRUE(isfinite(t->problem.limits.di_max[i]) && isfinite(t->problem.limits.i_rms_max[i]));
        TEST_ASSERT_TRUE(isfinite(t->problem.limits.qd_max[i]) && isfinite(t->problem.limits.qdd_max[i]));
        TEST_ASSERT_TRUE(isfinite(t->problem.limits.qddd_max[i]));
        TEST_ASSERT_TRUE(t->problem.limits.q_min[i] < t->problem.limits.q_max[i]);
    }
    /* joint 3 is a ball screw of 10 mm lead: 2 pi motor radians per 0.01 m */
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 2.0 * 3.14159265358979323846 / 0.01, t->problem.motors[2].gear);
    TEST_ASSERT_EQUAL_INT(SCARA_PATH_SPLINE, t->problem.path.kind);
    TEST_ASSERT_EQUAL_UINT(7, t->problem.path.n_points);
}

/* The spline goes through the file's points at its knots: the reader hands lib/core the
 * points in the right layout, z included. */
static void test_task_load_ShouldPassRrpSplinePointsWithTheirHeights(void)
{
    static const double pts[7][3] = {{1.2, -0.4, -0.12}, {1.3, 0.1, -0.16}, {1.1, 0.6, -0.25},
                                     {0.7, 0.8, -0.28},  {0.3, 1.0, -0.34}, {-0.2, 1.1, -0.30},
                                     {-0.6, 0.9, -0.20}};
    double knot = 0.0;
    load_ok("tools/tasks/thesis_rrp.json");
    for (int i = 0; i < 7; ++i)
    {
        scara_real_t r[SCARA_PATH_ORDERS][3];
        if (i > 0)
        {
            double dx = pts[i][0] - pts[i - 1][0], dy = pts[i][1] - pts[i - 1][1],
                   dz = pts[i][2] - pts[i - 1][2];
            knot += sqrt(dx * dx + dy * dy + dz * dz);
        }
        TEST_ASSERT_DOUBLE_WITHIN(1e-12, knot, g_task.problem.path.knots[i]);
        scara_path_eval(&g_task.problem.path, g_task.problem.path.knots[i], r);
        for (int a = 0; a < 3; ++a)
        {
            TEST_ASSERT_DOUBLE_WITHIN(1e-12, pts[i][a], r[0][a]);
        }
    }
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, knot, g_task.problem.path.gamma_f);
}

static void test_task_load_ShouldSetUpLineAndArcByArcLength(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tools/tasks/line.json");
    TEST_ASSERT_EQUAL_INT(SCARA_PATH_LINE, t->problem.path.kind);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, sqrt(0.25 * 0.25 + 0.45 * 0.45), t->problem.path.gamma_f);
    TEST_ASSERT_EQUAL_DOUBLE(0.40, t->problem.path.p0[0]);
    TEST_ASSERT_EQUAL_DOUBLE(-0.10, t->problem.path.p0[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.path.p0[2]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, -0.25 / t->problem.path.gamma_f, t->problem.path.u[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.45 / t->problem.path.gamma_f, t->problem.path.u[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.path.u[2]);
    /* same robot and motors as the thesis task */
    TEST_ASSERT_EQUAL_DOUBLE(3.70, t->problem.robot.zz1r);
    TEST_ASSERT_EQUAL_DOUBLE(60.0, t->problem.motors[0].gear);

    load_ok("tools/tasks/arc.json");
    TEST_ASSERT_EQUAL_INT(SCARA_PATH_ARC, t->problem.path.kind);
    TEST_ASSERT_EQUAL_DOUBLE(0.2, t->problem.path.centre[0]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.path.centre[1]);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.path.centre[2]);
    TEST_ASSERT_EQUAL_DOUBLE(0.15, t->problem.path.radius);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, -3.14159265358979323846 / 2.0, t->problem.path.theta0);
    TEST_ASSERT_EQUAL_DOUBLE(1.0, t->problem.path.sense);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.15 * 3.14159265358979323846, t->problem.path.gamma_f);
}

/* Every file of a folder that ends in .json, sorted. Returns the count; names are malloc'd. */
static int list_json(const char *rel_dir, char ***names_out)
{
    DIR *dir = opendir(in_root(rel_dir));
    struct dirent *de;
    char **names = NULL;
    int n = 0;
    TEST_ASSERT_NOT_NULL_MESSAGE(dir, rel_dir);
    while ((de = readdir(dir)) != NULL)
    {
        size_t len = strlen(de->d_name);
        if (len > 5 && strcmp(de->d_name + len - 5, ".json") == 0)
        {
            names = realloc(names, (size_t)(n + 1) * sizeof *names);
            TEST_ASSERT_NOT_NULL(names);
            names[n] = malloc(len + 1);
            TEST_ASSERT_NOT_NULL(names[n]);
            memcpy(names[n], de->d_name, len + 1);
            ++n;
        }
    }
    closedir(dir);
    *names_out = names;
    return n;
}

static void free_names(char **names, int n)
{
    for (int i = 0; i < n; ++i)
    {
        free(names[i]);
    }
    free(names);
}

static void test_task_load_ShouldAcceptEveryShippedTaskAndEveryGoodCorpusFile(void)
{
    static const char *const shipped[] = {"thesis_spiral", "thesis_spiral_torque", "thesis_rrp", "line",
                                          "arc"};
    char **names;
    int n, bad = 0;
    char rel[512];
    for (size_t i = 0; i < sizeof shipped / sizeof shipped[0]; ++i)
    {
        snprintf(rel, sizeof rel, "tools/tasks/%s.json", shipped[i]);
        load_ok(rel);
        TEST_ASSERT_EQUAL_STRING(shipped[i], g_task.name); /* name = file name */
    }
    n = list_json("tests/data/tasks/good", &names);
    TEST_ASSERT_TRUE_MESSAGE(n >= 8, "the good corpus needs at least 8 files");
    for (int i = 0; i < n; ++i)
    {
        scara_task_error_t err;
        snprintf(rel, sizeof rel, "tests/data/tasks/good/%s", names[i]);
        if (load(rel, &err) != SCARA_OK)
        {
            printf("good/%s rejected: %s: %s\n", names[i], err.field, err.reason);
            ++bad;
        }
    }
    free_names(names, n);
    TEST_ASSERT_EQUAL_INT_MESSAGE(0, bad, "good corpus files rejected (listed above)");
}

static void test_task_parse_ShouldRejectEveryCorpusFileNamingItsField(void)
{
    FILE *tsv = fopen(in_root("tests/data/tasks/bad/EXPECTED.tsv"), "r");
    char line[1024], rel[1100];
    char **names;
    int rows = 0, wrong = 0, n, unlisted = 0;
    char listed[512][96];
    TEST_ASSERT_NOT_NULL_MESSAGE(tsv, "tests/data/tasks/bad/EXPECTED.tsv");
    while (fgets(line, sizeof line, tsv) != NULL)
    {
        char *tab, *field, *end;
        scara_task_error_t err;
        scara_status_t st;
        if (line[0] == '#' || line[0] == '\n')
        {
            continue;
        }
        tab = strchr(line, '\t');
        TEST_ASSERT_NOT_NULL_MESSAGE(tab, line);
        *tab = '\0';
        field = tab + 1;
        end = field + strcspn(field, "\r\n");
        *end = '\0';
        TEST_ASSERT_TRUE(rows < 512 && strlen(line) < sizeof listed[0]);
        strcpy(listed[rows++], line);
        snprintf(rel, sizeof rel, "tests/data/tasks/bad/%s", line);
        st = load(rel, &err);
        if (st != SCARA_E_FORMAT || strcmp(err.field, field) != 0)
        {
            printf("bad/%s: expected %s, got status %d, %s: %s\n", line, field, (int)st, err.field,
                   err.reason);
            ++wrong;
        }
    }
    fclose(tsv);
    TEST_ASSERT_TRUE_MESSAGE(rows >= 40, "the bad corpus needs at least 40 files");
    /* every .json file in bad/ must have its line in EXPECTED.tsv */
    n = list_json("tests/data/tasks/bad", &names);
    for (int i = 0; i < n; ++i)
    {
        int found = 0;
        for (int r = 0; r < rows && !found; ++r)
        {
            found = strcmp(names[i], listed[r]) == 0;
        }
        if (!found)
        {
            printf("bad/%s is not in EXPECTED.tsv\n", names[i]);
            ++unlisted;
        }
    }
    free_names(names, n);
    TEST_ASSERT_EQUAL_INT_MESSAGE(rows, n, "EXPECTED.tsv rows vs files in bad/");
    TEST_ASSERT_EQUAL_INT_MESSAGE(0, unlisted, "files missing from EXPECTED.tsv (listed above)");
    TEST_ASSERT_EQUAL_INT_MESSAGE(0, wrong, "corpus files with the wrong result (listed above)");
}

static void test_task_parse_ShouldApplyTheDefaultsOfAbsentOptionalKeys(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tests/data/tasks/good/minimal.json");
    TEST_ASSERT_EQUAL_INT(SCARA_CONTACT_NONE, t->problem.robot.contact);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.mu);
    for (int i = 0; i < 2; ++i)
    {
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.u_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.i_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.di_max[i]);
        TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.i_rms_max[i]);
    }
    TEST_ASSERT_EQUAL_INT(SCARA_METHOD_AUTO, t->problem.settings.method);
    TEST_ASSERT_EQUAL_UINT(5000, t->problem.settings.grid);
    TEST_ASSERT_EQUAL_DOUBLE(0.001, t->problem.settings.table_dt);
    TEST_ASSERT_EQUAL_UINT(10, t->problem.settings.degree);
    TEST_ASSERT_EQUAL_UINT(5, t->problem.settings.min_power);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.settings.tf_init);

    load_ok("tests/data/tasks/good/contact_defaults.json");
    TEST_ASSERT_EQUAL_INT(SCARA_CONTACT_COULOMB, t->problem.robot.contact);
    TEST_ASSERT_EQUAL_DOUBLE(0.001, t->problem.robot.eps_t);
    load_ok("tests/data/tasks/good/spiral_default_elbow.json");
    TEST_ASSERT_EQUAL_INT(1, t->problem.path.elbow);
    load_ok("tests/data/tasks/good/rrp_line_3d_default_g.json");
    TEST_ASSERT_EQUAL_DOUBLE(9.81, t->problem.robot.g);
    /* joints beyond n_joints stay "not enforced" */
    load_ok("tools/tasks/thesis_spiral.json");
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.qd_max[2]);
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.u_max[2]);
}

static void test_task_parse_ShouldReadOptionalValuesWhereTheyAreGiven(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tests/data/tasks/good/viscous_contact.json");
    TEST_ASSERT_EQUAL_INT(SCARA_CONTACT_VISCOUS, t->problem.robot.contact);
    TEST_ASSERT_EQUAL_DOUBLE(0.2, t->problem.robot.mu);

    load_ok("tests/data/tasks/good/all_joint_limits.json");
    TEST_ASSERT_EQUAL_DOUBLE(-3.2, t->problem.limits.q_min[0]);
    TEST_ASSERT_EQUAL_DOUBLE(3.0, t->problem.limits.q_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(40.0, t->problem.limits.qdd_max[1]);
    TEST_ASSERT_EQUAL_DOUBLE(500.0, t->problem.limits.qddd_max[0]);

    load_ok("tests/data/tasks/good/null_motor_limits.json");
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.u_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(5.0, t->problem.limits.i_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.di_max[0]);
    TEST_ASSERT_EQUAL_DOUBLE(SCARA_NO_LIMIT, t->problem.limits.i_max[1]);

    load_ok("tests/data/tasks/good/spiral_negative_elbow.json");
    TEST_ASSERT_EQUAL_INT(-1, t->problem.path.elbow);

    load_ok("tests/data/tasks/good/arc_clockwise.json");
    TEST_ASSERT_EQUAL_DOUBLE(-1.0, t->problem.path.sense);

    load_ok("tests/data/tasks/good/rrp_base_params_ia.json");
    TEST_ASSERT_EQUAL_DOUBLE(0.4, t->problem.robot.ia[2]);
    TEST_ASSERT_EQUAL_DOUBLE(2.3333333333333335, t->problem.robot.zz1r);
}

static void test_task_parse_ShouldAddRotorInertiaTimesGearSquaredToIa(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tests/data/tasks/good/links_with_rotor_inertia.json");
    /* links: m1 8 kg at 0.1 m, izz1 0.05; m2 2.5 kg at 0.15 m, izz2 0.02; l1 0.21 */
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.05 + 8.0 * 0.01 + 2.5 * 0.21 * 0.21, t->problem.robot.zz1r);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.02 + 2.5 * 0.15 * 0.15, t->problem.robot.zz2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 0.21 * 2.5 * 0.15, t->problem.robot.l1mx2);
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.l1my2);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 1.2e-5 * 60.0 * 60.0, t->problem.robot.ia[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-15, 8e-6 * 30.0 * 30.0, t->problem.robot.ia[1]);

    load_ok("tests/data/tasks/good/links_instead_of_base_params.json");
    TEST_ASSERT_EQUAL_DOUBLE(0.0, t->problem.robot.ia[0]);
}

static void test_task_parse_ShouldAcceptIntegralFloatsForIntegerOptions(void)
{
    const scara_task_t *t = &g_task;
    load_ok("tests/data/tasks/good/integral_floats.json");
    TEST_ASSERT_EQUAL_INT(SCARA_METHOD_THESIS, t->problem.settings.method);
    TEST_ASSERT_EQUAL_UINT(5000, t->problem.settings.grid);
    TEST_ASSERT_EQUAL_UINT(12, t->problem.settings.degree);
    TEST_ASSERT_EQUAL_UINT(4, t->problem.settings.min_power);
    TEST_ASSERT_EQUAL_DOUBLE(17.0, t->problem.settings.tf_init);
    load_ok("tests/data/tasks/good/number_forms.json");
    TEST_ASSERT_EQUAL_UINT(5000, t->problem.settings.grid); /* 5e3 */
    TEST_ASSERT_EQUAL_DOUBLE(0.21, t->problem.robot.l1);    /* 2.1e-1 */
}

static void test_task_parse_ShouldTreatTwoCoordinatePointsAsZeroHeight(void)
{
    scara_real_t r[SCARA_PATH_ORDERS][3];
    load_ok("tests/data/tasks/good/rrp_spline_2d_points.json");
    TEST_ASSERT_EQUAL_UINT(3, g_task.problem.robot.n_joints);
    for (unsigned i = 0; i < g_task.problem.path.n_points; ++i)
    {
        scara_path_eval(&g_task.problem.path, g_task.problem.path.knots[i], r);
        TEST_ASSERT_DOUBLE_WITHIN(1e-12, 0.0, r[0][2]);
    }
    load_ok("tests/data/tasks/good/rrp_arc_2d_points_mean_z0.json");
    TEST_ASSERT_EQUAL_DOUBLE(0.0, g_task.problem.path.centre[2]);
    load_ok("tests/data/tasks/good/line_3d_points_z0.json");
    TEST_ASSERT_EQUAL_DOUBLE(0.0, g_task.problem.path.p0[2]);
}

static void test_task_parse_ShouldKeepUtf8NamesAndCountTheirBytes(void)
{
    load_ok("tests/data/tasks/good/unicode_name.json");
    /* "spirale_th\u00e8se_" raw, then \u00e9 and a surrogate pair, as UTF-8 */
    TEST_ASSERT_EQUAL_STRING("spirale_th\xc3\xa8se_\xc3\xa9\xf0\x9f\x98\x80", g_task.name);
    load_ok("tests/data/tasks/good/name_63_bytes_utf8.json");
    TEST_ASSERT_EQUAL_UINT(63, (unsigned)strlen(g_task.name));
}

static void test_task_parse_ShouldReportLineAndColumnOfInvalidJson(void)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str("{\n  \"format\": NaN\n}", &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(err.reason, "line 2, column 13"), err.reason);
    /* columns count characters, not bytes: the two-byte e-acute is one column */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str("{\"name\": \"\xc3\xa9\", x}", &err));
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(err.reason, "line 1, column 15"), err.reason);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str("{\"format\": \"scara-task/1\"", &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(err.reason, "end of file"), err.reason);
}

/* cJSON alone accepts all of these; Python's json module rejects them, so must we. */
static void test_task_parse_ShouldBeStrictWhereCjsonIsLenient(void)
{
    static const char *const cases[] = {
        "{\"a\": 01}",
        "{\"a\": 1.}",
        "\xef\xbb\xbf{}",
        "{}\f",
        "{\x01}",
        "{\"a\": \"\x01\"}",
        "{\"a\": \"\xff\"}",
        "{} x",
        "{}{}",
        "{\"a\": 1e5.}",
        "{\"a\": \"\xed\xa0\x80\"}", /* UTF-8 surrogate */
        "{\"a\": \"\\ud800\"}",
        "{\"\\u0000\": 1}",
        "{\"a\": -}",
        "{\"a\": tru}",
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i)
    {
        scara_task_error_t err;
        TEST_ASSERT_EQUAL_INT_MESSAGE(SCARA_E_FORMAT, parse_str(cases[i], &err), cases[i]);
        TEST_ASSERT_EQUAL_STRING_MESSAGE("$", err.field, cases[i]);
    }
}

static void test_task_parse_ShouldReadExactlyLenBytesAndRejectAnEmbeddedNul(void)
{
    size_t len;
    char *text = read_text("tools/tasks/thesis_spiral.json", &len);
    char *padded = malloc(len + 8);
    scara_task_error_t err;
    TEST_ASSERT_NOT_NULL(padded);
    memcpy(padded, text, len);
    memcpy(padded + len, "garbage", 8); /* beyond len: must not be read */
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_task_parse(padded, len, &g_task, &err));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_task_parse(padded, len + 7, &g_task, &err));
    padded[len - 2] = '\0'; /* inside the text: a NUL is not JSON whitespace */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_task_parse(padded, len, &g_task, &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
    /* a prefix that ends inside the document */
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_task_parse(text, len / 2, &g_task, &err));
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, scara_task_parse(text, 0, &g_task, &err));
    free(padded);
    free(text);
}

static void test_task_parse_ShouldZeroTheTaskWhenItFails(void)
{
    static const unsigned char zero[sizeof(scara_task_t)];
    scara_task_error_t err;
    memset(&g_task, 0xAB, sizeof g_task);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, load("tests/data/tasks/bad/motors1_R_zero.json", &err));
    TEST_ASSERT_EQUAL_MEMORY(zero, &g_task, sizeof g_task);
    /* a failure late in the file, after robot and motors were filled */
    memset(&g_task, 0xAB, sizeof g_task);
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, load("tests/data/tasks/bad/tf_init_zero.json", &err));
    TEST_ASSERT_EQUAL_MEMORY(zero, &g_task, sizeof g_task);
}

static void test_task_parse_ShouldAcceptANullErrorPointer(void)
{
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str("[]", NULL));
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_task_load_file(in_root("tools/tasks/line.json"), &g_task, NULL));
}

static void test_task_ShouldRefuseNullArguments(void)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_task_parse(NULL, 0, &g_task, &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_task_parse("{}", 2, NULL, &err));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_task_load_file(NULL, &g_task, &err));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_task_load_file("x.json", NULL, &err));
}

static void test_task_load_ShouldReturnIoErrorForUnreadableFiles(void)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT(SCARA_E_IO, load("tests/data/tasks/no_such_file.json", &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(err.reason, "cannot open"), err.reason);
    /* a directory opens on Linux but cannot be read */
    TEST_ASSERT_EQUAL_INT(SCARA_E_IO, load("tests/data/tasks/good", &err));
    TEST_ASSERT_EQUAL_STRING("$", err.field);
}

static void test_task_error_format_ShouldWriteFileFieldAndReasonOnOneLine(void)
{
    scara_task_error_t err;
    char buf[128];
    int n;
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, load("tests/data/tasks/bad/motors1_R_zero.json", &err));
    n = scara_task_error_format(&err, "task.json", buf, sizeof buf);
    TEST_ASSERT_EQUAL_STRING("task.json: motors[1].R: must be > 0", buf);
    TEST_ASSERT_EQUAL_INT((int)strlen(buf), n);
    scara_task_error_format(&err, NULL, buf, sizeof buf);
    TEST_ASSERT_EQUAL_STRING("motors[1].R: must be > 0", buf);
    /* cut to fit, NUL-terminated, and the full length returned */
    n = scara_task_error_format(&err, "task.json", buf, 10);
    TEST_ASSERT_EQUAL_STRING("task.json", buf);
    TEST_ASSERT_EQUAL_INT((int)strlen("task.json: motors[1].R: must be > 0"), n);
    TEST_ASSERT_EQUAL_INT(n, scara_task_error_format(&err, "task.json", NULL, 0));
    TEST_ASSERT_EQUAL_INT(-1, scara_task_error_format(NULL, "task.json", buf, sizeof buf));
}

static void test_task_parse_ShouldShowControlCharactersOfUnknownKeysAsQuestionMarks(void)
{
    scara_task_error_t err;
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str("{\"a\\nb\": 1}", &err));
    TEST_ASSERT_EQUAL_STRING("a?b", err.field);
    TEST_ASSERT_EQUAL_STRING("unknown key", err.reason);
}

static void test_task_parse_ShouldCutOverlongFieldPathsWithoutOverflow(void)
{
    char text[600];
    scara_task_error_t err;
    memset(text, 0, sizeof text);
    strcpy(text, "{\"");
    memset(text + 2, 'k', 400);
    strcat(text, "\": 1}");
    TEST_ASSERT_EQUAL_INT(SCARA_E_FORMAT, parse_str(text, &err));
    TEST_ASSERT_EQUAL_UINT((unsigned)sizeof err.field - 1, (unsigned)strlen(err.field));
    TEST_ASSERT_EQUAL_STRING("unknown key", err.reason);
}

int main(int argc, char **argv)
{
    if (argc > 1)
    {
        g_root = argv[1];
    }
    UNITY_BEGIN();
    RUN_TEST(test_task_load_ShouldFillThesisSpiralValues);
    RUN_TEST(test_task_load_ShouldGiveTheTorqueVariantOnlyCurrentLimitsOfTwentyAndSevenPointFiveNm);
    RUN_TEST(test_task_load_ShouldComputeRrpBaseParametersFromPhysicalLinks);
    RUN_TEST(test_task_load_ShouldPassRrpSplinePointsWithTheirHeights);
    RUN_TEST(test_task_load_ShouldSetUpLineAndArcByArcLength);
    RUN_TEST(test_task_load_ShouldAcceptEveryShippedTaskAndEveryGoodCorpusFile);
    RUN_TEST(test_task_parse_ShouldRejectEveryCorpusFileNamingItsField);
    RUN_TEST(test_task_parse_ShouldApplyTheDefaultsOfAbsentOptionalKeys);
    RUN_TEST(test_task_parse_ShouldReadOptionalValuesWhereTheyAreGiven);
    RUN_TEST(test_task_parse_ShouldAddRotorInertiaTimesGearSquaredToIa);
    RUN_TEST(test_task_parse_ShouldAcceptIntegralFloatsForIntegerOptions);
    RUN_TEST(test_task_parse_ShouldTreatTwoCoordinatePointsAsZeroHeight);
    RUN_TEST(test_task_parse_ShouldKeepUtf8NamesAndCountTheirBytes);
    RUN_TEST(test_task_parse_ShouldReportLineAndColumnOfInvalidJson);
    RUN_TEST(test_task_parse_ShouldBeStrictWhereCjsonIsLenient);
    RUN_TEST(test_task_parse_ShouldReadExactlyLenBytesAndRejectAnEmbeddedNul);
    RUN_TEST(test_task_parse_ShouldZeroTheTaskWhenItFails);
    RUN_TEST(test_task_parse_ShouldAcceptANullErrorPointer);
    RUN_TEST(test_task_ShouldRefuseNullArguments);
    RUN_TEST(test_task_load_ShouldReturnIoErrorForUnreadableFiles);
    RUN_TEST(test_task_error_format_ShouldWriteFileFieldAndReasonOnOneLine);
    RUN_TEST(test_task_parse_ShouldShowControlCharactersOfUnknownKeysAsQuestionMarks);
    RUN_TEST(test_task_parse_ShouldCutOverlongFieldPathsWithoutOverflow);
    RUN_TEST(test_task_load_ShouldReadTheHeadroomFields);
    return UNITY_END();
}
