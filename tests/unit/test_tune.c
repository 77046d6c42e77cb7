/* test_tune.c: the gain design rule (lib/core/scara_tune.h). The plant's frequency response is
 * checked against an independent formula in tests/py/test_tune_reference.py; here: the rule's
 * equation holds at the crossover, its refusals, and the PI fallback of a damped axis. */
#include <math.h>

#include "scara_tune.h"
#include "unity.h"

void setUp(void);
void tearDown(void);
void setUp(void)
{
}
void tearDown(void)
{
}

#define PI 3.14159265358979323846

/* thesis_spiral joint 1 (J = mean M11), joint 2, thesis_rrp joint 3 (J = m3) */
static const scara_tune_plant_t spiral_j1 = {4.0, 0.07, 3.0, 0.005, 0.08, 0.08, 60.0, 1e-3, 1};
static const scara_tune_plant_t spiral_j2 = {0.08, 0.013, 4.0, 0.005, 0.06, 0.06, 30.0, 1e-3, 1};
static const scara_tune_plant_t rrp_j3 = {1.0, 2.0, 2.0, 0.001, 0.03, 0.03, 628.3185, 1e-3, 1};

static void check_design(const scara_tune_plant_t *p, double bw)
{
    scara_tune_spec_t s;
    scara_tune_spec_default(&s);
    s.bandwidth_hz = bw;
    scara_tune_gains_t g;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_tune_design(p, &s, &g));
    double re = 0, im = 0;
    const double wc = 2 * PI * bw;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_tune_loop_response(p, g.kp, g.ki, g.kd, g.tau_d, wc, &re, &im));
    /* |L| = 1 and arg L = -180 + PM at w_c, to rounding (a 2x2 solve of doubles) */
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, 1.0, hypot(re, im));
    TEST_ASSERT_DOUBLE_WITHIN(1e-7, s.phase_margin_deg, atan2(im, re) * 180.0 / PI + 180.0);
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, s.phase_margin_deg, g.phase_margin_deg);
    TEST_ASSERT_TRUE(g.kp > 0 && g.kd >= 0 && g.ki >= 0);
    TEST_ASSERT_DOUBLE_WITHIN(1e-12, 1.0 / (s.filter_ratio * wc), g.tau_d);
    TEST_ASSERT_TRUE(g.gain_margin_db > 6.0); /* at least a factor 2 of gain to spare */
    /* below w_c the loop gain is above 1, above it below 1 */
    TEST_ASSERT_EQUAL_INT(SCARA_OK,
                          scara_tune_loop_response(p, g.kp, g.ki, g.kd, g.tau_d, 0.8 * wc, &re, &im));
    TEST_ASSERT_TRUE(hypot(re, im) > 1.0);
    TEST_ASSERT_EQUAL_INT(SCARA_OK,
                          scara_tune_loop_response(p, g.kp, g.ki, g.kd, g.tau_d, 1.25 * wc, &re, &im));
    TEST_ASSERT_TRUE(hypot(re, im) < 1.0);
}

static void test_tune_design_ShouldMeetBandwidthAndPhaseMarginOnTheShippedJoints(void)
{
    const double bws[] = {5.0, 10.0, 20.0};
    for (unsigned b = 0; b < 3u; b++)
    {
        check_design(&spiral_j1, bws[b]);
        check_design(&spiral_j2, bws[b]);
        check_design(&rrp_j3, bws[b]);
    }
}

static void test_tune_design_ShouldUseAPIForAStronglyDampedAxis(void)
{
    scara_tune_spec_t s;
    scara_tune_spec_default(&s);
    s.bandwidth_hz = 5.0;
    scara_tune_gains_t g;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_tune_design(&rrp_j3, &s, &g));
    TEST_ASSERT_EQUAL_DOUBLE(0.0, g.kd);
    TEST_ASSERT_TRUE(g.ki > 0);
}

static void test_tune_design_ShouldRefuseWhatThePidCannotDo(void)
{
    scara_tune_spec_t s;
    scara_tune_spec_default(&s);
    scara_tune_gains_t g = {1, 2, 3, 4, 5, 6, 7, 8};
    /* 60 Hz on joint 1: the delay and the armature lag take more phase than the PID gives */
    s.bandwidth_hz = 60.0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_INFEASIBLE, scara_tune_design(&spiral_j1, &s, &g));
    TEST_ASSERT_EQUAL_DOUBLE(1.0, g.kp); /* untouched */
    s.bandwidth_hz = 150.0;              /* above a fifth of Nyquist (100 Hz) */
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(&spiral_j1, &s, &g));
    scara_tune_spec_default(&s);
    s.phase_margin_deg = 95.0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(&spiral_j1, &s, &g));
    scara_tune_spec_default(&s);
    s.filter_ratio = 1.0;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(&spiral_j1, &s, &g));
    scara_tune_plant_t p = spiral_j1;
    p.j = 0.0;
    scara_tune_spec_default(&s);
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(&p, &s, &g));
    p = spiral_j1;
    p.delay_ticks = 5;
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(&p, &s, &g));
    TEST_ASSERT_EQUAL_INT(SCARA_E_ARG, scara_tune_design(NULL, &s, &g));
}

static void test_tune_plant_response_ShouldApproachTheContinuousOneAtLowFrequency(void)
{
    /* well below the sampling rate, ZOH adds a half-period delay: P_d ~ P(jw) e^{-jwT/2} */
    const scara_tune_plant_t *p = &spiral_j2;
    const double w = 5.0;
    double re = 0, im = 0;
    TEST_ASSERT_EQUAL_INT(SCARA_OK, scara_tune_plant_response(p, w, &re, &im));
    /* continuous: N Kt / (jw ((L jw + R)(J jw + Fv) + Kt Kb N^2)) */
    const double nk = p->gear * p->kt;
    const double a_re = p->r * p->fv - p->l * p->j * w * w + nk * p->gear * p->kb;
    const double a_im = w * (p->l * p->fv + p->r * p->j);
    /* jw (a_re + j a_im) = -w a_im + j w a_re */
    const double d_re = -w * a_im, d_im = w * a_re;
    const double c_re = nk * d_re / (d_re * d_re + d_im * d_im);
    const double c_im = -nk * d_im / (d_re * d_re + d_im * d_im);
    const double ph = -w * p->period / 2.0;
    const double e_re = c_re * cos(ph) - c_im * sin(ph), e_im = c_re * sin(ph) + c_im * cos(ph);
    /* the approximation's error is O((w T)^2) relative: 2.5e-5 here */
    TEST_ASSERT_DOUBLE_WITHIN(1e-4 * hypot(e_re, e_im), e_re, re);
    TEST_ASSERT_DOUBLE_WITHIN(1e-4 * hypot(e_re, e_im), e_im, im);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_tune_design_ShouldMeetBandwidthAndPhaseMarginOnTheShippedJoints);
    RUN_TEST(test_tune_design_ShouldUseAPIForAStronglyDampedAxis);
    RUN_TEST(test_tune_design_ShouldRefuseWhatThePidCannotDo);
    RUN_TEST(test_tune_plant_response_ShouldApproachTheContinuousOneAtLowFrequency);
    return UNITY_END();
}
