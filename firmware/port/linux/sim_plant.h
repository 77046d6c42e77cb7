/* sim_plant.h: a simulated joint behind scara-drive's encoder (Linux port only).
 *
 * For end-to-end runs without a motor: one joint's decoupled model (model.md sec. 3, 5),
 *     J qdd = N Kt I - Fv qd - Fs tanh(qd / eps) - G,      L dI/dt = U - R I - Kb N qd,
 * integrated by RK4 (20 steps a tick) in the drive's tick time: each tick advances it by one
 * period with the voltage the drive applied, whatever the wall clock did (an emulated machine
 * stalls; the plant does not notice). Its encoder reads floor(q / scale) counts,
 * scale = 2 pi / (counts_per_rev N). It starts at rest at a given position. Host code (libm,
 * doubles); not part of the drive. */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#include <stddef.h>
#include <stdint.h>

typedef struct
{
    double j, fv, fs, eps, r, l, kt, kb, n, g; /* parameters (SI, joint side) */
    double q, qd, i;                           /* state */
    double u;                                  /* the voltage being applied, V */
    double scale;                              /* rad (m) per count */
    int started;
} sim_plant_t;

/* "J=4.05,Fv=0.07,Fs=0.62,eps=0.02,R=3,L=0.005,Kt=0.08,Kb=0.08,N=60,G=0": J, R, Kt, N required
 * (> 0), the others default to 0 (eps 0.02; L 0 is refused: the current is a state here).
 * Returns 0, or -1 with a reason in err. */
int sim_plant_parse(const char *spec, uint32_t counts_per_rev, sim_plant_t *p, char *err, size_t errlen);

/* Rest at q with the current that holds G, from now on. */
void sim_plant_start(sim_plant_t *p, double q);

/* Advance by dt seconds with the voltage p->u held. */
void sim_plant_step(sim_plant_t *p, double dt);

/* What the encoder reads now. */
int32_t sim_plant_counts(const sim_plant_t *p);

#endif /* SIM_PLANT_H */
