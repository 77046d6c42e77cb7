/* cli_task.h: load a task file the way every scara-* program does. */
#ifndef CLI_TASK_H
#define CLI_TASK_H

#include "scara_task.h"

/* Load file into task. On failure prints the one-line "FILE: FIELD: reason" on stderr and
 * returns cli_exit_from_status of the reader's status: CLI_IO (unreadable),
 * CLI_INVALID_INPUT (the file is not a valid task); CLI_OK otherwise. */
int cli_load_task(const char *file, scara_task_t *task);

#endif /* CLI_TASK_H */
