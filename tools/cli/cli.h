/* cli.h: the command-line layer of the scara-* programs (host only: POSIX, heap, errno).
 *
 * Not a program: tools/cli/scara_*.c files become programs; this module is linked into them.
 * Four parts, so that every program behaves the same at its edges:
 *
 *  1. Arguments (cli_parse): a table of options drives getopt_long and --help. Numbers are
 *     checked whole ("abc", "12x", "", " 5", overflow, "1e999", "nan", out of range are all
 *     refused with "PROG: --grid: 'abc' is not a whole number in 10..200000"); an unknown
 *     option, a missing value, a missing operand or a required option left out is an error
 *     that names it; every such error exits CLI_USAGE. --help (or -h) prints the synopsis,
 *     the description, the options with their ranges and the program's exit-code table on
 *     stdout and exits 0. Joints are 1-based in every option and message.
 *
 *  2. Exit codes: cli_exit.h (one scheme; scara_status_t maps onto it in one function).
 *
 *  3. Outputs (cli_write_set, cli_write_file): a program's output files are replaced as a set,
 *     whole or not at all:
 *       - the parent folders of each file are created (mkdir -p; the ones this call created
 *         are removed again if the set fails);
 *       - each regular target gets its new content in a temporary ".NAME.tmp.XXXXXX" in its
 *         own directory, written in full and fsync'ed, with the old file's mode (new files:
 *         0666 & ~umask);
 *       - only when every temporary is complete is any target touched: each existing target
 *         is kept as a backup (a hard link ".NAME.tmp.XXXXXX.bak", or a rename where the file
 *         system has no hard links), then the temporary is renamed over it. If any rename
 *         fails, every target already swapped gets its backup back (or is removed if it did
 *         not exist before): the old set is restored. The backups are removed at the end;
 *       - a failure (disk full, permission, a folder in the way) leaves the old set as it was
 *         and no temporary; a crash or kill leaves at most temporaries ".*.tmp.*" beside the
 *         targets, and (only if it strikes during the final renames, a few microseconds) a
 *         set that is part new and part old, with the old files still in the backups;
 *       - a target that exists and is not a regular file (/dev/null, /dev/full, a FIFO, a
 *         character device, a socket...) is written into, never renamed over or removed; an
 *         error writing it (ENOSPC from /dev/full, EPIPE) is reported. Such targets are
 *         written after every temporary is complete and before any rename, so a failure
 *         there still leaves the regular files of the set untouched. A write into a FIFO
 *         waits for a reader, as with any program;
 *       - a symbolic link is written through: the file it finally points to (links followed,
 *         at most 40) is the target, replaced as above, and the link itself stays a link;
 *         a dangling link creates the file it names;
 *       - a directory as target is an error ("is a directory"); two outputs that are the same
 *         file are an error;
 *       - "-" means standard output where the program allows it (cli_write_file, one file);
 *         errors writing stdout (a closed pipe, a full disk behind a redirection) are reported.
 *     Every failure prints one line "PROG: PATH: what failed: reason" on stderr and returns
 *     CLI_IO. Reads the umask by setting it (not for use while other threads create files).
 *
 *  4. Text (cli_buf_t): a growing buffer for the files a program renders before writing them.
 *
 * CSV files written by the programs have one header style: one row of column names, each a
 * quantity, a 1-based joint number where it has one, and its unit after an underscore, e.g.
 * "t_s,U1_V,U2_V" (t in seconds, joint voltages in volts). Unitless quantities have no suffix.
 *
 * Not thread-safe (getopt_long's globals, the umask).
 */
#ifndef CLI_H
#define CLI_H

#include <stddef.h>
#include <stdio.h>

#include "cli_exit.h"

/* ---- 1. arguments ------------------------------------------------------------------------ */

typedef enum
{
    CLI_ARG_FLAG,   /* no value; value: int*, set to 1 */
    CLI_ARG_STRING, /* value: const char **, the argument itself (not copied) */
    CLI_ARG_INT,    /* a whole number in [min, max]; value: long * */
    CLI_ARG_REAL,   /* a finite number in [min, max] (or (min, max] with min_open); double * */
    CLI_ARG_CHOICE, /* one of choices; value: int *, the index into choices */
    CLI_ARG_LIST    /* comma-separated whole numbers in [min, max]; value: cli_list_t * */
} cli_arg_kind_t;

#define CLI_LIST_MAX 16u

typedef struct
{
    long v[CLI_LIST_MAX];
    unsigned n;     /* out: how many were given */
    unsigned max_n; /* in: at most this many (1..CLI_LIST_MAX) */
    int unique;     /* in: refuse a value given twice */
} cli_list_t;

typedef struct
{
    const char *name; /* long name without "--", e.g. "grid" */
    char short_name;  /* e.g. 'o', or 0 */
    cli_arg_kind_t kind;
    const char *metavar;        /* the value's name in --help and messages ("M", "OUTDIR"); NULL for flags */
    const char *help;           /* what it does; may span lines with '\n' */
    void *value;                /* where the parsed value goes (type by kind, above); untouched if absent */
    double min, max;            /* INT, REAL, LIST: the accepted range */
    int min_open;               /* REAL: min itself is refused (e.g. "a positive number") */
    const char *const *choices; /* CHOICE: NULL-terminated list of the accepted words */
    int required;               /* leaving it out is a usage error: "missing -o OUTDIR" */
    int *given;                 /* optional: set to 1 when the option appears */
} cli_opt_t;

typedef struct
{
    const char *prog;        /* "scara-plan": the prefix of every message */
    const char *synopsis;    /* after "usage: PROG ", e.g. "TASK.json -o OUTDIR [options]";
                                   more forms on further lines, each starting with PROG */
    const char *description; /* a paragraph or two for --help */
    const cli_opt_t *opts;   /* the options; --help/-h is added */
    unsigned n_opts;
    const char *const *operands;             /* names of the operands in order, e.g. {"TASK.json"}; the
                                    last one is repeated for extra operands when variadic */
    unsigned n_operands_min, n_operands_max; /* how many operands; max may be CLI_MANY */
    const int *exit_codes;                   /* the codes this program returns, ending with -1 */
} cli_spec_t;

#define CLI_MANY     100000u
#define CLI_CONTINUE (-1) /* cli_parse: go on, the arguments are good */

/* Parse argv by spec. Operands are left in *operands / *n_operands (pointers into argv).
 * Returns CLI_CONTINUE when the program should go on; otherwise the exit status to return
 * from main: CLI_OK after --help (printed on stdout), CLI_USAGE after a one-line message
 * "PROG: what is wrong" and "Try 'PROG --help'." on stderr. "--" ends the options; a lone
 * "-" is an operand. Options may follow operands (GNU order); later occurrences win. */
int cli_parse(const cli_spec_t *spec, int argc, char **argv, char ***operands, int *n_operands);

/* The body of a program: what main does once the arguments are good. ctx is the program's
 * own (the struct its options write into, or NULL); operands as cli_parse leaves them. Returns
 * the exit status. */
typedef int (*cli_run_fn)(void *ctx, char **operands, int n_operands);

/* A program's main in one call: cli_parse(spec, argc, argv) and, when it says CLI_CONTINUE,
 * run(ctx, operands, n_operands) and its status; otherwise cli_parse's status (CLI_OK after
 * --help, CLI_USAGE after its message) without calling run. */
int cli_main(const cli_spec_t *spec, int argc, char **argv, cli_run_fn run, void *ctx);

/* The checks cli_parse applies, for values found elsewhere: 0 if text is a whole number
 * (decimal, optional sign, nothing else) in [min, max], a finite number in the range
 * ((min, max] when min_open), -1 otherwise. *out is written only on success. */
int cli_parse_long(const char *text, long min, long max, long *out);
int cli_parse_real(const char *text, double min, double max, int min_open, double *out);

/* "PROG: " + the formatted message + "\n" on stderr. */
void cli_error(const char *prog, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* The exit-code table of --help: one line per code of codes (ending with -1). */
void cli_print_exit_codes(FILE *f, const int *codes);

/* ---- 3. outputs -------------------------------------------------------------------------- */

typedef struct
{
    const char *path; /* the target ("-" only through cli_write_file) */
    const void *data; /* may be NULL when len is 0 */
    size_t len;
} cli_file_t;

#define CLI_SET_MAX 16u /* files in one set */

/* Replace the n files (1..CLI_SET_MAX) as one set, as described at the top. Returns CLI_OK,
 * or CLI_IO after one line on stderr (CLI_USAGE for an argument that cannot be a file:
 * "-", an empty path, the same file twice). */
int cli_write_set(const char *prog, const cli_file_t *files, unsigned n);

/* One file: "-" writes to standard output (and flushes it, reporting errors); anything else
 * is a set of one. Returns as cli_write_set. */
int cli_write_file(const char *prog, const char *path, const void *data, size_t len);

/* The two halves of cli_write_set, for programs that report differently and for tests.
 * cli_set_stage resolves the targets, creates the parents and writes every temporary; on
 * failure it removes what it made and returns -1. cli_set_commit writes the special targets,
 * swaps the temporaries in and removes the backups; on failure it restores the old set and
 * returns -1. Both leave a one-line message (without the "PROG: " prefix) in s->err and
 * s->code (CLI_IO or CLI_USAGE); after cli_set_commit, or a failed stage, s holds nothing.
 * cli_set_abandon removes the temporaries of a staged set instead of committing it. The
 * data must stay valid until cli_set_commit returns (special targets are written then). */
typedef struct
{
    /* private: one target */
    const char *given; /* the path as the caller gave it (for messages) */
    char *target;      /* the file that is written: the given path, links followed */
    char *tmp;         /* the temporary beside it, or NULL (special targets) */
    char *bak;         /* the backup of the old file while swapping, or NULL */
    const void *data;
    size_t len;
    int special;     /* exists and is not a regular file: written into */
    int existed;     /* a regular file was there before */
    int bak_renamed; /* the backup is the old file renamed, not a hard link */
    int swapped;     /* tmp has been renamed over target */
} cli_set_slot_t;

typedef struct
{
    unsigned n;
    cli_set_slot_t slot[CLI_SET_MAX];
    char *made_dir[4 * CLI_SET_MAX]; /* parents this set created (removed again on failure) */
    unsigned n_made_dirs;
    int code; /* CLI_IO or CLI_USAGE after a failure */
    char err[1024];
} cli_set_t;

int cli_set_stage(cli_set_t *s, const cli_file_t *files, unsigned n);
int cli_set_commit(cli_set_t *s);
void cli_set_abandon(cli_set_t *s);

/* ---- 4. text ----------------------------------------------------------------------------- */

typedef struct
{
    char *p; /* NUL-terminated when len > 0 */
    size_t len;
    size_t cap;
    int failed; /* out of memory (or a format error): later appends do nothing */
} cli_buf_t;

#define CLI_BUF_INIT                                                                                         \
    {                                                                                                        \
        NULL, 0, 0, 0                                                                                        \
    }

/* Append like printf; on failure sets b->failed and keeps what was there. */
void cli_buf_printf(cli_buf_t *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Append len raw bytes. */
void cli_buf_append(cli_buf_t *b, const void *data, size_t len);
void cli_buf_free(cli_buf_t *b);

#endif /* CLI_H */
