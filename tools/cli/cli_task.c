#include "cli_task.h"

#include <stdio.h>

#include "cli_exit.h"

int cli_load_task(const char *file, scara_task_t *task)
{
    scara_task_error_t err;
    scara_status_t st = scara_task_load_file(file, task, &err);
    if (st == SCARA_OK)
    {
        return CLI_OK;
    }
    char line[512];
    scara_task_error_format(&err, file, line, sizeof line);
    fprintf(stderr, "%s\n", line);
    return cli_exit_from_status(st);
}
