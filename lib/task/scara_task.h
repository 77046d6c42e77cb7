/* scara_task.h: reader of task files (format "scara-task/1").
 *
 * A task file is JSON that describes one planning problem: robot, motors, limits, path and
 * planner options. The format is tools/tasks/task-format.md; the exact keys, ranges,
 * defaults and error paths are pinned down in tools/tasks/README.md, which this reader
 * follows to the letter (the Python reference in reference_py/ accepts and rejects the same
 * files and names the same field).
 *
 * Host module: uses libc, libm and cJSON (link -lcjson). Not for the MCU.
 *
 * Units in the filled structs are SI, as in the file: m, rad, s, kg, N, N m, V, A, ohm, H.
 * Statuses:
 *   SCARA_OK         the task was read and is valid; *task is filled.
 *   SCARA_E_ARG      a NULL pointer argument (nothing read).
 *   SCARA_E_IO       scara_task_load_file only: the file could not be opened or read.
 *   SCARA_E_FORMAT   the content is invalid: not UTF-8, not JSON, or a field breaks the rules.
 *   SCARA_E_INTERNAL out of memory inside cJSON.
 *   other            a lib/core setup function refused values the reader had accepted (a
 *                    bug: the reader should have rejected them); the status is passed up.
 * On any failure *task is zeroed (it never holds a half-read task) and *err names the field.
 * Thread-safe: no global state (cJSON's global error pointer is not used).
 */
#ifndef SCARA_TASK_H
#define SCARA_TASK_H

#include <stddef.h>

#include "scara_config.h"
#include "scara_plan.h"
#include "scara_status.h"

/* Longest task name in bytes (UTF-8), without the terminating NUL. */
#define SCARA_TASK_NAME_MAX          63
/* Largest file scara_task_load_file reads (bytes); larger files are rejected at "$". */
#define SCARA_TASK_FILE_MAX          (16u * 1024u * 1024u)
/* Most points of a spline path in a task file (task format, not a build option). */
#define SCARA_TASK_SPLINE_MAX_POINTS 32u

/* One task file: a name and the planning problem it describes. Joint arrays of the problem
 * hold robot.n_joints valid entries; the rest are zero (limits: "not enforced").
 *   problem.robot     model, lengths, base parameters (computed from "links" if the file gives
 *                     links), Ia, m3 and g (scara_rrp; 0 for scara2r), friction, tip contact
 *                     (SCARA_CONTACT_NONE with mu = fn = eps_t = 0 when the file has none)
 *   problem.limits    motor limits (absent or null: SCARA_NO_LIMIT) and joint limits (absent:
 *                     SCARA_NO_LIMIT, q_min: -SCARA_NO_LIMIT)
 *   problem.path      set up by scara_path_init_*; 2-vector points have z = 0
 *   problem.settings  the "planner" section; keys it does not have, and the solver's own
 *                     knobs, as scara_plan_settings_default gives them */
typedef struct
{
    char name[SCARA_TASK_NAME_MAX + 1]; /* NUL-terminated UTF-8, 1..63 bytes */
    scara_plan_problem_t problem;
} scara_task_t;

/* Where and why a file was rejected. field is the JSON path of the offending value
 * ("motors[1].R", "path.points[3][1]", "robot.l1" for a missing required key) or "$" for
 * errors that belong to no field (unreadable, empty, invalid JSON with line and column, top
 * level not an object). Both strings are NUL-terminated; overlong ones are cut. */
typedef struct
{
    char field[160];
    char reason[160];
} scara_task_error_t;

/* Read and validate the task file at path `file`. err may be NULL. The file is read whole
 * (at most SCARA_TASK_FILE_MAX bytes); nothing is kept open. */
scara_status_t scara_task_load_file(const char *file, scara_task_t *task, scara_task_error_t *err);

/* Validate and read a task from json_text[0..len) (UTF-8; need not be NUL-terminated; a NUL
 * byte inside is invalid JSON). err may be NULL. */
scara_status_t scara_task_parse(const char *json_text, size_t len, scara_task_t *task,
                                scara_task_error_t *err);

/* Write the one-line message "FILE: FIELD: reason" (without newline; "FIELD: reason" if file
 * is NULL) to buf[0..len), NUL-terminated and cut to fit. buf may be NULL if len is 0.
 * Returns the length of the whole message (as snprintf does: >= len means it was cut), or
 * -1 if err is NULL. */
int scara_task_error_format(const scara_task_error_t *err, const char *file, char *buf, size_t len);

#endif /* SCARA_TASK_H */
