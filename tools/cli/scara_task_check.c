/* scara-task-check: validate task files (scara-task/1) without planning anything.
 *
 * One line per file on stdout, so that the output of several files can be compared line by
 * line with the Python reference's.
 */
#include <stdio.h>
#include <string.h>

#include "scara_task.h"

static void usage(FILE *out)
{
    fputs("usage: scara-task-check [--help] [--] FILE...\n"
          "\n"
          "Reads each task file (format scara-task/1, see tools/tasks/README.md) and prints\n"
          "one line per file on stdout:\n"
          "  FILE: ok                 the file is a valid task\n"
          "  FILE: FIELD: reason      the first error found; FIELD is the JSON path of the\n"
          "                           offending value (e.g. motors[1].R), or $ for errors of\n"
          "                           the whole file (unreadable, empty, invalid JSON)\n"
          "\n"
          "Exit status: 0 if every file is valid, 2 if any file was rejected,\n"
          "1 for a usage error (no FILE, unknown option).\n",
          out);
}

int main(int argc, char **argv)
{
    int i, first = 1, rejected = 0, files = 0;
    /* Static: scara_task_t holds a spline's coefficient table (a few kB). */
    static scara_task_t task;

    for (; first < argc; ++first)
    {
        if (strcmp(argv[first], "--help") == 0 || strcmp(argv[first], "-h") == 0)
        {
            usage(stdout);
            return 0;
        }
        if (strcmp(argv[first], "--") == 0)
        {
            ++first;
            break;
        }
        if (argv[first][0] != '-' || argv[first][1] == '\0')
        {
            break; /* a file name ("-" is a file name here, not stdin) */
        }
        fprintf(stderr, "scara-task-check: unknown option %s\n", argv[first]);
        usage(stderr);
        return 1;
    }
    for (i = first; i < argc; ++i)
    {
        scara_task_error_t err;
        char line[sizeof err.field + sizeof err.reason + 4]; /* "FIELD: reason" always fits */
        ++files;
        if (scara_task_load_file(argv[i], &task, &err) == SCARA_OK)
        {
            printf("%s: ok\n", argv[i]);
            continue;
        }
        ++rejected;
        /* The file name is printed apart so that no length of it can cut the message. */
        scara_task_error_format(&err, NULL, line, sizeof line);
        printf("%s: %s\n", argv[i], line);
    }
    if (files == 0)
    {
        usage(stderr);
        return 1;
    }
    return rejected > 0 ? 2 : 0;
}
