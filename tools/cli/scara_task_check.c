/* scara-task-check: validate task files (scara-task/1) without planning anything.
 *
 * One line per file on stdout, so that the output of several files can be compared line by
 * line with the Python reference's.
 */
#include <stdio.h>

#include "cli.h"
#include "scara_task.h"

static const char *const operands[] = {"FILE"};
static const int exit_codes[] = {CLI_OK, CLI_USAGE, CLI_INVALID_INPUT, CLI_IO, -1};

static int run(void *ctx, char **files, int n)
{
    (void)ctx; /* no options */
    /* Static: scara_task_t holds a spline's coefficient table (a few kB). */
    static scara_task_t task;
    int invalid = 0, unreadable = 0;
    for (int i = 0; i < n; ++i)
    {
        scara_task_error_t err;
        char line[sizeof err.field + sizeof err.reason + 4]; /* "FIELD: reason" always fits */
        scara_status_t st = scara_task_load_file(files[i], &task, &err);
        if (st == SCARA_OK)
        {
            printf("%s: ok\n", files[i]);
            continue;
        }
        if (cli_exit_from_status(st) == CLI_IO)
        {
            unreadable = 1;
        }
        else
        {
            invalid = 1;
        }
        /* The file name is printed apart so that no length of it can cut the message. */
        scara_task_error_format(&err, NULL, line, sizeof line);
        printf("%s: %s\n", files[i], line);
    }
    if (fflush(stdout) != 0 || ferror(stdout))
    {
        cli_error("scara-task-check", "cannot write to standard output");
        return CLI_IO;
    }
    return unreadable ? CLI_IO : invalid ? CLI_INVALID_INPUT : CLI_OK;
}

int main(int argc, char **argv)
{
    const cli_spec_t spec = {
        "scara-task-check",
        "FILE...",
        "Reads each task file (format scara-task/1, see tools/tasks/README.md) and prints\n"
        "one line per file on stdout:\n"
        "  FILE: ok                 the file is a valid task\n"
        "  FILE: FIELD: reason      the first error found; FIELD is the JSON path of the\n"
        "                           offending value (e.g. motors[1].R), or $ for errors of\n"
        "                           the whole file (unreadable, empty, invalid JSON)\n"
        "Exit status: 6 if a file could not be read, else 2 if a file is invalid, else 0.\n"
        "A FILE that starts with '-' goes after \"--\".\n",
        NULL,
        0,
        operands,
        1,
        CLI_MANY,
        exit_codes};
    return cli_main(&spec, argc, argv, run, NULL);
}
