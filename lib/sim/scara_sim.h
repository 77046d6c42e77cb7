/* scara_sim.h: forward simulation of a SCARA arm driven by a voltage table (host only).
 *
 * The plant is model.md sec. 2-5, integrated with SUNDIALS CVODE (BDF, Newton with a dense
 * linear solver) in the states q, qd and, for every joint with L > 0, the armature current I:
 *
 *     M(q) qdd = N Kt I - (c(q, qd) + G(q) + tau_f(qd) - J^T F(q, qd))   (scara_dyn_passive)
 *     L dI/dt  = U(t) - R I - Kb N qd
 *
 * A joint with L = 0 has no current state: I = (U - Kb N qd) / R is algebraic.
 * Besides the plant, CVODE integrates the energy integrals of sec. "Energy" below, so that
 * the balance can be checked to the integrator's tolerance.
 *
 * Voltage input (scara_sim_drive_t): n_samples samples per joint at a period T, played as a
 * drive plays a .vtab (lib/vtab/README.md):
 *   SCARA_SIM_HOLD_ZOH     sample k on [k T, (k+1) T)  (the drive's behaviour)
 *   SCARA_SIM_HOLD_LINEAR  linear between the sample values placed at the interval
 *                          midpoints (k + 1/2) T; U_0 on [0, T/2), U_{N-1} on
 *                          [(N - 1/2) T, N T) (a smoothing drive fed with interval means)
 * From N T on: the settle phase, opts.settle_time long, with, per joint, 0 V
 * (SCARA_SIM_SETTLE_ZERO, what the drive does) or the last sample held
 * (SCARA_SIM_SETTLE_HOLD_LAST: for an axis that carries gravity, where 0 V lets it fall; a
 * reporting aid, not drive behaviour; on an axis without load the last sample, the mean of
 * U over the final interval, is not a holding voltage and makes it creep).
 * The voltage is piecewise smooth; the integrator is stopped exactly at every point where
 * it changes its formula (CVodeSetStopTime) and restarted there (CVodeReInit) when the value
 * or slope changes, so no discontinuity is smeared over a step.
 *
 * Energy (all J, from t = 0): e_in = integral of sum U I dt (electrical energy in);
 * e_copper = sum R integral I^2; e_friction = integral tau_f . qd (joint friction
 * dissipation, >= 0); e_contact = integral -(J^T F) . qd (contact dissipation, >= 0);
 * e_kin = 1/2 qd^T M qd; e_pot = -m3 g d (scara_rrp; 0 for 2R); e_ind = 1/2 sum L I^2.
 * For a plant with Kt = Kb (SI; every shipped task)
 *     e_in = e_copper + e_friction + e_contact + (e_kin + e_pot + e_ind)(t) - (...)(0)
 * holds exactly; scara_sim_energy_residual gives the difference.
 *
 * Caller-owned structs, no globals; SUNDIALS allocates its own memory and it is freed before
 * scara_sim_run returns. Link: -lsundials_cvode -lsundials_nvecserial (SUNDIALS 6.x).
 * Double precision only (CVODE's sunrealtype).
 */
#ifndef SCARA_SIM_H
#define SCARA_SIM_H

#include <stddef.h>
#include <stdint.h>

#include "scara_config.h"
#include "scara_path.h"
#include "scara_robot.h"
#include "scara_status.h"

typedef enum
{
    SCARA_SIM_HOLD_ZOH = 0,
    SCARA_SIM_HOLD_LINEAR = 1
} scara_sim_hold_t;

typedef enum
{
    SCARA_SIM_SETTLE_ZERO = 0,     /* 0 V after the table, as the drive */
    SCARA_SIM_SETTLE_HOLD_LAST = 1 /* last sample held (report aid for gravity axes) */
} scara_sim_settle_t;

/* The voltages to play: volts[j][k] in V, j < n_joints, k < n_samples (caller-owned, read
 * during scara_sim_run only). */
typedef struct
{
    const double *volts[SCARA_MAX_JOINTS];
    unsigned n_joints;  /* must equal robot->n_joints */
    uint32_t n_samples; /* >= 1 */
    double period;      /* T, s, > 0 */
} scara_sim_drive_t;

/* Integrator options; scara_sim_opts_default fills the documented defaults. */
typedef struct
{
    scara_sim_hold_t hold;                       /* default ZOH */
    scara_sim_settle_t settle[SCARA_MAX_JOINTS]; /* per joint, default ZERO */
    double settle_time;                          /* s, >= 0, default 0.5 */
    /* CVODE tolerances: relative rtol for every state, absolute per kind of state. Defaults
     * 1e-9; q 1e-10 rad (m), qd 1e-9 rad/s (m/s), I 1e-9 A, energies 1e-9 J: the global
     * error of q stays below ~1e-8 rad on the shipped tasks (lib/sim/README.md). */
    double rtol, atol_q, atol_qd, atol_i, atol_energy;
    long max_steps;  /* CVodeSetMaxNumSteps per segment, > 0, default 100000 */
    double max_step; /* CVodeSetMaxStep, s; 0 = none (default) */
    /* Output points: every segment end, every extra time, and within a segment at most
     * out_dt apart (s; 0 = the table period, the default). extra_times (may be NULL) sorted
     * ascending, in [0, N T + settle_time]; times outside are ignored. */
    double out_dt;
    const double *extra_times;
    size_t n_extra;
} scara_sim_opts_t;

enum
{
    SCARA_SIM_PHASE_MOTION = 0, /* t <= N T */
    SCARA_SIM_PHASE_SETTLE = 1  /* t > N T */
};

/* The state at one output time. u, di are right limits (the voltage applied from t on), u_left,
 * di_left left limits (before t; at t = 0 the voltage before playback, 0 V). */
typedef struct
{
    double t;
    int phase;    /* SCARA_SIM_PHASE_*; the point t = N T is MOTION */
    int boundary; /* 1 at a segment boundary (where U may jump), 0 otherwise */
    double q[SCARA_MAX_JOINTS], qd[SCARA_MAX_JOINTS], qdd[SCARA_MAX_JOINTS];
    double i[SCARA_MAX_JOINTS], di[SCARA_MAX_JOINTS], di_left[SCARA_MAX_JOINTS];
    double u[SCARA_MAX_JOINTS], u_left[SCARA_MAX_JOINTS];
    double i2_int[SCARA_MAX_JOINTS]; /* integral of I_j^2 dt from 0, A^2 s */
    double e_in, e_copper, e_friction, e_contact, e_kin, e_pot, e_ind; /* J, see above */
} scara_sim_point_t;

/* Called at every output time, in increasing t (t = 0 first). Return 0 to go on, anything
 * else to stop the run early (scara_sim_run then returns SCARA_OK with result->stopped = 1). */
typedef int (*scara_sim_observer_t)(const scara_sim_point_t *point, void *user);

/* Integrator statistics, summed over all restarts. */
typedef struct
{
    long steps, rhs_evals, jac_evals, err_test_fails, nonlin_iters, nonlin_conv_fails;
    long restarts;    /* CVodeReInit calls (one per voltage discontinuity) */
    long segments;    /* stop times */
    double wall_time; /* s, monotonic clock, whole run */
    double sim_time;  /* s of simulated time */
} scara_sim_stats_t;

typedef struct
{
    scara_sim_stats_t stats;
    scara_sim_point_t start;      /* t = 0 */
    scara_sim_point_t end_motion; /* t = N T (the table's end) */
    scara_sim_point_t end_settle; /* t = N T + settle_time */
    int stopped;                  /* the observer stopped the run */
    /* On SCARA_E_NOT_CONVERGED / SCARA_E_INTERNAL: the failing SUNDIALS call, its return
     * value and name (CVodeGetReturnFlagName, e.g. "CV_TOO_MUCH_WORK"), and the time reached. */
    char failed_call[32];
    int cvode_flag;
    char cvode_flag_name[48];
    char message[256]; /* CVODE's own error message, "" if none */
    double fail_time;
} scara_sim_result_t;

void scara_sim_opts_default(scara_sim_opts_t *opts);

/* Simulate from rest (qd = 0) at q0 with armature currents i0 (joints with L > 0; ignored
 * for L = 0), playing drive; observer (may be NULL) sees every output point.
 * Statuses: SCARA_OK; SCARA_E_ARG for NULL pointers, joint-count mismatch, bad options;
 * SCARA_E_NONFINITE for a non-finite input or a non-finite right-hand side;
 * SCARA_E_NOT_CONVERGED when CVODE fails (result names the flag); SCARA_E_INTERNAL when a
 * SUNDIALS constructor fails. result is always filled as far as the run got.
 * Cost: per segment one CVODE restart and a few steps; the RHS is O(n^3) with n <= 3. */
scara_status_t scara_sim_run(const scara_robot_t *robot, const scara_motor_t motors[],
                             const scara_real_t q0[], const scara_real_t i0[], const scara_sim_drive_t *drive,
                             const scara_sim_opts_t *opts, scara_sim_observer_t observer, void *user,
                             scara_sim_result_t *result);

/* ---- stepping: the plant advanced one interval at a time (co-simulation with a drive) ---- */

/* A plant being stepped: created at rest (qd = 0) at q0 with currents i0 at t = 0, it is
 * advanced by scara_sim_stepper_step over [t, t1] with a voltage held constant, as a drive's
 * tick holds its output. The voltage may change at every step (CVODE is restarted there, as
 * scara_sim_run restarts at every sample), so a controller can decide each interval's voltage
 * from the state at its start. The model, tolerances and energy integrals are those of
 * scara_sim_run; of opts only rtol, atol_*, max_steps and max_step are used. Opaque, heap
 * (SUNDIALS's own memory too): release with scara_sim_stepper_free. Not thread-safe per
 * object; separate objects are independent. */
typedef struct scara_sim_stepper scara_sim_stepper_t;

/* Statuses: SCARA_OK; SCARA_E_ARG (NULL, bad plant or options); SCARA_E_NONFINITE (q0, i0);
 * SCARA_E_INTERNAL (a SUNDIALS constructor or allocation failed; *stepper stays NULL). robot
 * and motors are copied. */
scara_status_t scara_sim_stepper_create(const scara_robot_t *robot, const scara_motor_t motors[],
                                        const scara_real_t q0[], const scara_real_t i0[],
                                        const scara_sim_opts_t *opts, scara_sim_stepper_t **stepper);

/* Integrate from the current time to t1 (> it) with u[j] volts on joint j; *end (may be NULL)
 * receives the state at t1 (u and u_left both the voltage of this step). SCARA_E_NOT_CONVERGED
 * when CVODE fails (scara_sim_stepper_failure names the flag; the stepper cannot continue). */
scara_status_t scara_sim_stepper_step(scara_sim_stepper_t *stepper, const double u[], double t1,
                                      scara_sim_point_t *end);

/* The state at the current time as a boundary point: u_left, di_left under the voltage of the
 * last step (0 V before the first), u, di under u_next (the voltage about to be applied). */
scara_status_t scara_sim_stepper_point(scara_sim_stepper_t *stepper, const double u_next[],
                                       scara_sim_point_t *point);

double scara_sim_stepper_time(const scara_sim_stepper_t *stepper);
/* Statistics so far (summed over restarts, wall time since creation). */
scara_status_t scara_sim_stepper_stats(const scara_sim_stepper_t *stepper, scara_sim_stats_t *stats);
/* After a failed step: the call, CVODE's flag and message (a scara_sim_result_t's fields). */
const scara_sim_result_t *scara_sim_stepper_failure(const scara_sim_stepper_t *stepper);
void scara_sim_stepper_free(scara_sim_stepper_t *stepper);

/* Armature currents that hold the arm at rest at q: I = G(q) / (N Kt) (friction and contact
 * vanish at rest). i0 has n_joints entries. */
void scara_sim_rest_current(const scara_robot_t *robot, const scara_motor_t motors[], const scara_real_t q[],
                            scara_real_t i0[]);

/* e_in - e_copper - e_friction - e_contact - (e_kin + e_pot + e_ind)(p) + (...)(p0), J. */
double scara_sim_energy_residual(const scara_sim_point_t *p0, const scara_sim_point_t *p);

/* Nearest point of the path curve to the tip position p: a local search (safeguarded Newton
 * on (r(g) - p) . r'(g) = 0, clamped to [0, gamma_f]) started at *gamma, which receives the
 * nearest gamma. planar != 0 measures in x, y only (scara2r, whose tip has no z). Returns the
 * distance, m. Finds the nearest point of the branch around *gamma; follow a moving tip by
 * passing the previous result. Cost: at most 50 path evaluations. */
double scara_sim_path_nearest(const scara_path_t *path, int planar, const double p[3], double *gamma);

/* ---- model perturbations (robustness runs) ---- */

/* Relative changes: each field is a factor - 1 (0.1 = +10 %). */
typedef struct
{
    double inertia;  /* ZZ1R, ZZ2, l1MX2, l1MY2, Ia, m3 (everything that has mass) */
    double friction; /* Fv and Fs of every joint */
    double contact;  /* mu (the contact force) */
    double r, l;     /* armature resistance, inductance */
    double kt;       /* torque constant only */
    double kb;       /* back-EMF constant only */
    double km;       /* motor constant: Kt and Kb together (one constant in SI) */
} scara_sim_perturb_t;

/* The "all at once" set of the robustness figures (lib/sim/README.md): every single error of
 * the figures in the direction that asks more of the motor. scara-sim --perturb combined. */
#define SCARA_SIM_PERTURB_COMBINED "inertia=+10%,friction=+20%,R=+5%,Kt=-5%,L=+20%"

/* Parse "key=+10%,key=-5%,..." (keys inertia friction contact R L Kt Kb Km; a signed number
 * followed by %; spaces not allowed; the empty string is no perturbation). On failure
 * returns SCARA_E_FORMAT and writes a one-line reason to err (err may be NULL). */
scara_status_t scara_sim_perturb_parse(const char *spec, scara_sim_perturb_t *perturb, char *err,
                                       size_t errlen);

/* Scale the robot's and motors' parameters in place by the factors (1 + field). */
void scara_sim_perturb_apply(const scara_sim_perturb_t *perturb, scara_robot_t *robot,
                             scara_motor_t motors[]);

#endif /* SCARA_SIM_H */
