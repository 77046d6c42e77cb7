/* cli_exit.h: exit codes shared by the scara-* programs (documented in each --help). */
#ifndef CLI_EXIT_H
#define CLI_EXIT_H

enum
{
    CLI_OK = 0,
    CLI_USAGE = 1,         /* bad command line */
    CLI_INVALID_TASK = 2,  /* task file missing fields, wrong types, out of range, bad JSON */
    CLI_REFUSED_PATH = 3,  /* path unreachable or too close to a singularity */
    CLI_INFEASIBLE = 4,    /* no motion along the path satisfies the limits */
    CLI_NOT_CONVERGED = 5, /* the optimiser stopped without a plan that passes the checks */
    CLI_IO = 6             /* a file could not be read or written */
};

#endif /* CLI_EXIT_H */
