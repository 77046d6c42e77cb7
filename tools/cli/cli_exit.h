/* cli_exit.h: the exit codes of every scara-* program: one code per cause, the same in all.
 *
 * A program's --help prints the rows it can return (cli_print_exit_codes in cli.h). Library
 * statuses map onto these codes in one place, cli_exit_from_status; the CAN host engine's
 * results (firmware/host) map onto CLI_NO_NODE .. CLI_MISMATCH: no node -> CLI_NO_NODE, upload
 * rejected -> CLI_REJECTED, timeout -> CLI_TIMEOUT, bus-off or socket -> CLI_BUS, drive fault or
 * abort -> CLI_FAULT, played CRC differs -> CLI_MISMATCH. A code is never reused for another cause:
 * a script can test `$? -eq 6` for "a file could not be read or written" whatever program ran.
 */
#ifndef CLI_EXIT_H
#define CLI_EXIT_H

#include "scara_status.h"

typedef enum
{
    CLI_OK = 0,            /* done */
    CLI_USAGE = 1,         /* bad command line: unknown option, missing or malformed argument */
    CLI_INVALID_INPUT = 2, /* an input file is invalid: task (missing field, wrong type, out of
                               range, bad JSON) or voltage table (bad header, CRC, truncated) */
    CLI_REFUSED_PATH = 3,  /* path unreachable or too close to a singularity */
    CLI_INFEASIBLE = 4,    /* no motion along the path satisfies the limits */
    CLI_NOT_CONVERGED = 5, /* the optimiser or integrator stopped without a result that passes */
    CLI_IO = 6,            /* a file could not be read or written (missing, permission, disk full) */
    CLI_CHECK_FAILED = 7,  /* the result was computed and written, but fails its check (FAIL) */
    CLI_NO_NODE = 8,       /* a CAN node never answered, or speaks another protocol version */
    CLI_TIMEOUT = 9,       /* a protocol step timed out */
    CLI_BUS = 10,          /* CAN interface or bus error (no interface, bus-off, TX failure) */
    CLI_REJECTED = 11,     /* a drive rejected the table or a run step */
    CLI_FAULT = 12,        /* a drive reported a fault, or the run was aborted */
    CLI_MISMATCH = 13,     /* what was played differs from the table (CRC mismatch) */
    CLI_INTERNAL = 14,     /* internal error: out of memory, a library failed unexpectedly */
    CLI_INTERRUPTED = 130  /* stopped by SIGINT or SIGTERM (128 + 2, the shell's convention) */
} cli_exit_t;

/* The name these codes had before the scheme covered tables too. */
#define CLI_INVALID_TASK CLI_INVALID_INPUT

/* One line describing code, as --help prints it ("unknown exit code" for others). */
const char *cli_exit_str(int code);

/* The exit code for a library status: the one mapping of scara_status_t onto the scheme.
 *   SCARA_OK                                     -> CLI_OK
 *   UNREACHABLE, SINGULAR, PATH                  -> CLI_REFUSED_PATH
 *   INFEASIBLE                                   -> CLI_INFEASIBLE
 *   NOT_CONVERGED                                -> CLI_NOT_CONVERGED
 *   IO                                           -> CLI_IO
 *   ARG, NONFINITE, CAPACITY, FORMAT, VERSION,
 *   TRUNCATED, CRC, RANGE                        -> CLI_INVALID_INPUT (the input asked for it)
 *   INTERNAL and unknown values                  -> CLI_INTERNAL */
cli_exit_t cli_exit_from_status(scara_status_t status);

#endif /* CLI_EXIT_H */
