/* scara_py.h: the C side of the Python binding (tools/scara_mtp), for what Python should not
 * do one call at a time: collect a simulation's output points (the observer runs in C, so the
 * GIL stays released for the whole run), decode a voltage table, swap two directories.
 *
 * Host only (heap, POSIX). Compiled into the cffi extension together with the real headers,
 * so the extension's declarations are checked against them.
 */
#ifndef SCARA_PY_H
#define SCARA_PY_H

#include <stddef.h>
#include <stdint.h>

#include "scara_cosim.h"
#include "scara_kin.h"
#include "scara_plan.h"
#include "scara_sim.h"
#include "scara_status.h"
#include "scara_task.h"
#include "scara_version.h"
#include "scara_vtab.h"

/* What scara_py_sim_observe keeps of every output point: the point itself, the tip position
 * (FK of q; z = 0 when planar) and its distance from the path curve (scara_sim_path_nearest,
 * followed from the previous point, as scara-sim does), and, when loop_e is set (a closed-loop
 * run: scara_cosim_report_t.e), the drives' position errors at that point. Arrays grow on the
 * heap; free with scara_py_collect_free. Set robot, path, planar, gamma_near (0) and loop_e
 * (NULL for an open-loop run) before the run. */
typedef struct
{
    const scara_robot_t *robot;
    const scara_path_t *path;
    int planar;
    double gamma_near;
    size_t n, cap;
    scara_sim_point_t *points;
    double *tip;          /* 3 per point */
    double *dist;         /* m */
    const double *loop_e; /* SCARA_MAX_JOINTS errors to copy at each point, or NULL */
    double *e;            /* SCARA_MAX_JOINTS per point (when loop_e) */
    int out_of_memory;
} scara_py_collect_t;

/* A scara_sim_observer_t; user is a scara_py_collect_t. Stops the run (returns 1) only when
 * memory runs out (out_of_memory is then set). */
int scara_py_sim_observe(const scara_sim_point_t *point, void *user);
void scara_py_collect_free(scara_py_collect_t *c);

/* The samples of a table that scara_vtab_check accepted, in volts: volts[j * n_samples + k]
 * (n_joints * n_samples entries). */
void scara_py_vtab_volts(const uint8_t *buf, const scara_vtab_header_t *header, double *volts);

/* Swap the directory entries a and b atomically (Linux renameat2 RENAME_EXCHANGE). Returns 0
 * or the errno (EINVAL / ENOSYS where the file system or kernel cannot). */
int scara_py_exchange(const char *a, const char *b);

/* SCARA_SIM_PERTURB_COMBINED (scara-sim --perturb combined): every error of the robustness
 * figures at once. */
const char *scara_py_perturb_combined(void);

#endif /* SCARA_PY_H */
