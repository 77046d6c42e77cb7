/* scara_robot.h: the data that describe one arm, its motors and its limits.
 *
 * Plain structs, filled by the caller (the task reader, a test, or an aggregate initialiser
 * in flash). All SI: m, rad, s, kg, N, N*m, V, A, ohm, H. Joint arrays hold n_joints valid
 * entries; the rest are ignored.
 */
#ifndef SCARA_ROBOT_H
#define SCARA_ROBOT_H

#include "scara_config.h"
#include "scara_status.h"

typedef enum
{
    SCARA_MODEL_2R = 0, /* planar revolute-revolute, joints about vertical axes */
    SCARA_MODEL_RRP = 1 /* plus joint 3: vertical prismatic d, positive downwards, z = -d */
} scara_model_t;

typedef enum
{
    SCARA_CONTACT_NONE = 0,
    SCARA_CONTACT_COULOMB = 1, /* F = -mu fn v / sqrt(|v|^2 + eps_t^2) */
    SCARA_CONTACT_VISCOUS = 2  /* F = -mu fn v (the thesis's eq. 4.4 as printed) */
} scara_contact_model_t;

typedef struct
{
    scara_model_t model;
    unsigned n_joints;   /* 2 (SCARA_MODEL_2R) or 3 (SCARA_MODEL_RRP) */
    scara_real_t l1, l2; /* link lengths, m, > 0 */
    /* Base parameters of the planar arm (model.md sec. 2), kg m^2. */
    scara_real_t zz1r, zz2, l1mx2, l1my2;
    scara_real_t ia[SCARA_MAX_JOINTS]; /* actuator inertia on diag(M), kg m^2 (kg for d) */
    scara_real_t m3;                   /* SCARA_MODEL_RRP: mass moved by joint 3, kg */
    scara_real_t g;                    /* SCARA_MODEL_RRP: gravity, m/s^2 */
    /* Joint friction: tau_f = fv qd + fs tanh(qd / eps_v). */
    scara_real_t fv[SCARA_MAX_JOINTS]; /* viscous, N m s/rad (N s/m), >= 0 */
    scara_real_t fs[SCARA_MAX_JOINTS]; /* Coulomb, N m (N), >= 0 */
    scara_real_t eps_v;                /* smoothing, rad/s, > 0 */
    /* Tip contact with the work plane (planar components only). */
    scara_contact_model_t contact;
    scara_real_t mu;    /* friction coefficient (s/m for VISCOUS) */
    scara_real_t fn;    /* normal force, N, >= 0 */
    scara_real_t eps_t; /* smoothing of |v|, m/s, > 0 for COULOMB */
} scara_robot_t;

/* One physical link (for scara_robot_from_links). */
typedef struct
{
    scara_real_t mass; /* kg */
    scara_real_t com;  /* distance of the centre of mass from the joint, along the link, m */
    scara_real_t izz;  /* inertia about the centre of mass, kg m^2 */
} scara_link_t;

/* DC motor and gear of one joint (model.md sec. 5). */
typedef struct
{
    scara_real_t r;    /* armature resistance, ohm, > 0 */
    scara_real_t l;    /* armature inductance, H, >= 0 (0: no electrical dynamics) */
    scara_real_t kt;   /* torque constant, N m/A, > 0 */
    scara_real_t kb;   /* back-EMF constant, V s/rad, > 0 */
    scara_real_t gear; /* N: motor rad per joint rad (per m for a prismatic joint), > 0 */
} scara_motor_t;

/* Limits per joint. A field equal to SCARA_NO_LIMIT (q_min: -SCARA_NO_LIMIT) is not enforced. */
typedef struct
{
    scara_real_t u_max[SCARA_MAX_JOINTS];     /* |U| <= u_max, V */
    scara_real_t i_max[SCARA_MAX_JOINTS];     /* |I| <= i_max, A */
    scara_real_t di_max[SCARA_MAX_JOINTS];    /* |dI/dt| <= di_max, A/s */
    scara_real_t i_rms_max[SCARA_MAX_JOINTS]; /* RMS current over [0, tf], A */
    scara_real_t qd_max[SCARA_MAX_JOINTS];    /* |qd|, rad/s (m/s) */
    scara_real_t q_min[SCARA_MAX_JOINTS];     /* q >= q_min */
    scara_real_t q_max[SCARA_MAX_JOINTS];     /* q <= q_max */
    scara_real_t qdd_max[SCARA_MAX_JOINTS];   /* |qdd| */
    scara_real_t qddd_max[SCARA_MAX_JOINTS];  /* |qddd| */
} scara_limits_t;

/* Set every limit to "not enforced". */
void scara_limits_clear(scara_limits_t *limits);

/* Fill robot->zz1r, zz2, l1mx2, l1my2 and ia from two planar links (model.md sec. 2) and the
 * rotor inertias J_m (kg m^2 at the motor, one per joint, may be NULL for none): Ia = J_m N^2.
 * Needs robot->model, n_joints, l1, l2 and (RRP) m3 set; gears has n_joints entries.
 * Returns SCARA_E_ARG for NULL pointers or negative/non-finite values. */
scara_status_t scara_robot_from_links(scara_robot_t *robot, const scara_link_t links[2],
                                      const scara_real_t *rotor_inertia, const scara_real_t *gears);

#endif /* SCARA_ROBOT_H */
