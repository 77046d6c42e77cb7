/* The command-line layer (tools/cli/cli.h): checked numbers, the option parser, and the output
 * set writer on real file systems: a small tmpfs for a full disk (when this process may mount
 * one), RLIMIT_FSIZE for a write that fails part way (always), /dev/null, /dev/full, a FIFO,
 * symbolic links, and a rename that fails in the middle of the swap. */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli.h"
#include "unity.h"

static char root[256]; /* a fresh folder per test */

void setUp(void)
{
    snprintf(root, sizeof root, "%s/scara-test-cli.XXXXXX", getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp");
    TEST_ASSERT_NOT_NULL(mkdtemp(root));
}

void tearDown(void)
{
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", root);
    (void)system(cmd);
}

static const char *at(const char *rel)
{
    static char buf[4][512];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", root, rel);
    return buf[k];
}

static void put(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    TEST_ASSERT_NOT_NULL_MESSAGE(f, path);
    fputs(text, f);
    TEST_ASSERT_EQUAL_INT(0, fclose(f));
}

/* The whole content of path (static buffer), or "(missing)". */
static const char *content(const char *path)
{
    static char buf[1 << 16];
    FILE *f = fopen(path, "r");
    if (f == NULL)
    {
        return "(missing)";
    }
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    buf[n] = '\0';
    fclose(f);
    return buf;
}

/* Files in dir whose name contains ".tmp." (temporaries and backups of the writer). */
static int leftovers(const char *dir)
{
    DIR *d = opendir(dir);
    int n = 0;
    if (d == NULL)
    {
        return 0;
    }
    for (struct dirent *e; (e = readdir(d)) != NULL;)
    {
        n += strstr(e->d_name, ".tmp.") != NULL;
    }
    closedir(d);
    return n;
}

static char *filled(size_t n, char c)
{
    char *p = malloc(n + 1);
    TEST_ASSERT_NOT_NULL(p);
    memset(p, c, n);
    p[n] = '\0';
    return p;
}

/* ---- numbers ----------------------------------------------------------------------------- */

void test_parse_long_ShouldAcceptWholeNumbersInRange(void)
{
    long v = 0;
    TEST_ASSERT_EQUAL_INT(0, cli_parse_long("10", 10, 200000, &v));
    TEST_ASSERT_EQUAL_INT(10, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_long("200000", 10, 200000, &v));
    TEST_ASSERT_EQUAL_INT(200000, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_long("+15", 10, 200000, &v));
    TEST_ASSERT_EQUAL_INT(15, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_long("-3", -5, 5, &v));
    TEST_ASSERT_EQUAL_INT(-3, v);
}

void test_parse_long_ShouldRefuse_WhenTextIsNotAWholeNumberInRange(void)
{
    static const char *const bad[] = {"abc",
                                      "0",
                                      "9",
                                      "200001",
                                      "12x",
                                      "1e3",
                                      "1.0",
                                      "",
                                      " 15",
                                      "15 ",
                                      "0x10",
                                      "+",
                                      "-",
                                      "99999999999999999999999",
                                      "-99999999999999999999999"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i)
    {
        long v = 42;
        TEST_ASSERT_EQUAL_INT_MESSAGE(-1, cli_parse_long(bad[i], 10, 200000, &v), bad[i]);
        TEST_ASSERT_EQUAL_INT_MESSAGE(42, v, "written although refused");
    }
}

void test_parse_real_ShouldAcceptFiniteNumbersInRange(void)
{
    double v = 0;
    TEST_ASSERT_EQUAL_INT(0, cli_parse_real("0.5", 0, 10, 1, &v));
    TEST_ASSERT_EQUAL_DOUBLE(0.5, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_real(".25", 0, 10, 1, &v));
    TEST_ASSERT_EQUAL_DOUBLE(0.25, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_real("1e1", 0, 10, 1, &v));
    TEST_ASSERT_EQUAL_DOUBLE(10.0, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_real("-2.5", -3, 0, 0, &v));
    TEST_ASSERT_EQUAL_DOUBLE(-2.5, v);
    TEST_ASSERT_EQUAL_INT(0, cli_parse_real("0", 0, 1, 0, &v)); /* closed lower bound */
    TEST_ASSERT_EQUAL_DOUBLE(0.0, v);
}

void test_parse_real_ShouldRefuse_WhenTextIsNotAFiniteNumberInRange(void)
{
    static const char *const bad[] = {"abc",   "0",       "1e999", "-1e999", "1e-999", "nan",
                                      "inf",   "-inf",    "1.5x",  "",       " 1",     "1 ",
                                      "0x1p3", "10.0001", "-0.1",  ".",      "1e",     "--1"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i)
    {
        double v = 42;
        TEST_ASSERT_EQUAL_INT_MESSAGE(-1, cli_parse_real(bad[i], 0, 10, 1, &v), bad[i]);
        TEST_ASSERT_EQUAL_DOUBLE_MESSAGE(42, v, "written although refused");
    }
}

/* ---- the option parser ------------------------------------------------------------------- */

static const char *o_out, *o_name;
static long o_grid;
static double o_slow;
static int o_quiet, o_method, o_grid_given;
static cli_list_t o_nodes;
static const char *const methods[] = {"auto", "thesis", NULL};
static const char *const operands[] = {"TASK.json", "MORE"};
static const int codes[] = {CLI_OK, CLI_USAGE, CLI_IO, -1};

static int parse(int argc, const char **argv, char ***ops, int *n)
{
    const cli_opt_t opts[] = {
        {"output", 'o', CLI_ARG_STRING, "OUTDIR", "where", &o_out, 0, 0, 0, NULL, 1, NULL},
        {"grid", 0, CLI_ARG_INT, "M", "grid", &o_grid, 10, 200000, 0, NULL, 0, &o_grid_given},
        {"slow", 0, CLI_ARG_REAL, "F", "slower", &o_slow, 0, 1000, 1, NULL, 0, NULL},
        {"quiet", 'q', CLI_ARG_FLAG, NULL, "quiet", &o_quiet, 0, 0, 0, NULL, 0, NULL},
        {"method", 0, CLI_ARG_CHOICE, "M", "method", &o_method, 0, 0, 0, methods, 0, NULL},
        {"nodes", 0, CLI_ARG_LIST, "N,N", "nodes", &o_nodes, 1, 127, 0, NULL, 0, NULL},
        {"name", 0, CLI_ARG_STRING, "NAME", "name", &o_name, 0, 0, 0, NULL, 0, NULL},
    };
    const cli_spec_t spec = {
        "test-cli", "TASK.json -o OUTDIR", "A test.", opts, sizeof opts / sizeof opts[0], operands, 1, 2,
        codes};
    o_out = o_name = NULL;
    o_grid = 0;
    o_slow = 0;
    o_quiet = o_method = o_grid_given = 0;
    memset(&o_nodes, 0, sizeof o_nodes);
    o_nodes.max_n = 4;
    o_nodes.unique = 1;
    int argc_count = 0;
    while (argv[argc_count] != NULL)
    {
        ++argc_count;
    }
    TEST_ASSERT_EQUAL_INT(argc, argc_count);
    return cli_parse(&spec, argc, (char **)argv, ops, n);
}

/* argv lives in a static array: the operands cli_parse returns point into it */
static const char *argv_keep[32];
#define PARSE(...)                                                                                           \
    ({                                                                                                       \
        const char *argv_[] = {"test-cli", __VA_ARGS__, NULL};                                               \
        memcpy(argv_keep, argv_, sizeof argv_);                                                              \
        parse((int)(sizeof argv_ / sizeof argv_[0]) - 1, argv_keep, &ops, &nops);                            \
    })

void test_cli_parse_ShouldStoreEveryValue_WhenTheArgumentsAreGood(void)
{
    char **ops = NULL;
    int nops = 0;
    int rc = PARSE("task.json", "-o", "out", "--grid", "100", "-q", "--method", "thesis", "--slow=2.5",
                   "--nodes", "1,2,3", "more");
    TEST_ASSERT_EQUAL_INT(CLI_CONTINUE, rc);
    TEST_ASSERT_EQUAL_INT(2, nops);
    TEST_ASSERT_EQUAL_STRING("task.json", ops[0]);
    TEST_ASSERT_EQUAL_STRING("more", ops[1]);
    TEST_ASSERT_EQUAL_STRING("out", o_out);
    TEST_ASSERT_EQUAL_INT(100, o_grid);
    TEST_ASSERT_EQUAL_INT(1, o_grid_given);
    TEST_ASSERT_EQUAL_DOUBLE(2.5, o_slow);
    TEST_ASSERT_EQUAL_INT(1, o_quiet);
    TEST_ASSERT_EQUAL_INT(1, o_method);
    TEST_ASSERT_EQUAL_UINT(3, o_nodes.n);
    TEST_ASSERT_EQUAL_INT(3, o_nodes.v[2]);
}

void test_cli_parse_ShouldTakeDashOperands_AfterDoubleDash(void)
{
    char **ops = NULL;
    int nops = 0;
    TEST_ASSERT_EQUAL_INT(CLI_CONTINUE, PARSE("-o", "out", "--", "-weird.json", "-"));
    TEST_ASSERT_EQUAL_INT(2, nops);
    TEST_ASSERT_EQUAL_STRING("-weird.json", ops[0]);
    TEST_ASSERT_EQUAL_STRING("-", ops[1]);
}

void test_cli_parse_ShouldBeAUsageError_WhenAnythingIsWrong(void)
{
    char **ops = NULL;
    int nops = 0;
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--bogus"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "-x"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--grid", "abc"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--grid", "0"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--grid")); /* no value */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o"));                  /* no value */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--slow", "1e999"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--slow", "0")); /* min is open */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--quiet=1"));   /* a flag */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--method", "fastest"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--nodes", "1,2,3,4,5")); /* > 4 */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--nodes", "1,1"));       /* twice */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--nodes", "1,,2"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--nodes", "0"));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json", "-o", "out", "--name", ""));
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("-o", "out"));                     /* no operand */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("a.json", "b", "c", "-o", "out")); /* one too many */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, PARSE("t.json"));                        /* -o required */
}

void test_cli_parse_ShouldPrintHelpAndReturnOk_WhenAskedForHelp(void)
{
    char **ops = NULL;
    int nops = 0;
    TEST_ASSERT_EQUAL_INT(CLI_OK, PARSE("--help"));
    TEST_ASSERT_EQUAL_INT(CLI_OK, PARSE("t.json", "-h", "--bogus")); /* help wins where it stands */
}

/* cli_main: what its run callback saw */
typedef struct
{
    const char *out; /* -o, written by the parser */
    int calls;
    int n_ops;
    const char *first;
} main_ctx_t;

static int main_run(void *ctx, char **ops, int n_ops)
{
    main_ctx_t *c = ctx;
    c->calls++;
    c->n_ops = n_ops;
    c->first = n_ops > 0 ? ops[0] : NULL;
    return 42; /* the body's own status, returned as it is */
}

static int run_main(main_ctx_t *c, int argc, const char **argv)
{
    const cli_opt_t opts[] = {
        {"output", 'o', CLI_ARG_STRING, "OUT", "where", &c->out, 0, 0, 0, NULL, 1, NULL}};
    const cli_spec_t spec = {"test-cli", "TASK.json -o OUT", "A test.", opts, 1, operands, 1, 2, codes};
    memset(c, 0, sizeof *c);
    memcpy(argv_keep, argv, (size_t)(argc + 1) * sizeof *argv);
    return cli_main(&spec, argc, (char **)argv_keep, main_run, c);
}

void test_cli_main_ShouldRunTheBodyWithItsOperands_OnlyWhenTheArgumentsAreGood(void)
{
    main_ctx_t c;
    const char *good[] = {"test-cli", "t.json", "-o", "out", "more", NULL};
    TEST_ASSERT_EQUAL_INT(42, run_main(&c, 5, good));
    TEST_ASSERT_EQUAL_INT(1, c.calls);
    TEST_ASSERT_EQUAL_INT(2, c.n_ops);
    TEST_ASSERT_EQUAL_STRING("t.json", c.first);
    TEST_ASSERT_EQUAL_STRING("out", c.out); /* the options are parsed before the body runs */

    const char *bad[] = {"test-cli", "t.json", "-o", "out", "--bogus", NULL};
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, run_main(&c, 5, bad));
    TEST_ASSERT_EQUAL_INT(0, c.calls);
    const char *missing[] = {"test-cli", "t.json", NULL}; /* -o is required */
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, run_main(&c, 2, missing));
    TEST_ASSERT_EQUAL_INT(0, c.calls);
    const char *help[] = {"test-cli", "--help", NULL};
    TEST_ASSERT_EQUAL_INT(CLI_OK, run_main(&c, 2, help));
    TEST_ASSERT_EQUAL_INT(0, c.calls);
}

void test_cli_exit_from_status_ShouldMapEveryStatusToItsCause(void)
{
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_exit_from_status(SCARA_OK));
    TEST_ASSERT_EQUAL_INT(CLI_REFUSED_PATH, cli_exit_from_status(SCARA_E_SINGULAR));
    TEST_ASSERT_EQUAL_INT(CLI_REFUSED_PATH, cli_exit_from_status(SCARA_E_UNREACHABLE));
    TEST_ASSERT_EQUAL_INT(CLI_REFUSED_PATH, cli_exit_from_status(SCARA_E_PATH));
    TEST_ASSERT_EQUAL_INT(CLI_INFEASIBLE, cli_exit_from_status(SCARA_E_INFEASIBLE));
    TEST_ASSERT_EQUAL_INT(CLI_NOT_CONVERGED, cli_exit_from_status(SCARA_E_NOT_CONVERGED));
    TEST_ASSERT_EQUAL_INT(CLI_IO, cli_exit_from_status(SCARA_E_IO));
    TEST_ASSERT_EQUAL_INT(CLI_INVALID_INPUT, cli_exit_from_status(SCARA_E_CRC));
    TEST_ASSERT_EQUAL_INT(CLI_INVALID_INPUT, cli_exit_from_status(SCARA_E_FORMAT));
    TEST_ASSERT_EQUAL_INT(CLI_INTERNAL, cli_exit_from_status(SCARA_E_INTERNAL));
    TEST_ASSERT_EQUAL_INT(CLI_INTERNAL, cli_exit_from_status((scara_status_t)-99));
    /* every status has a mapping that is not "unknown" */
    for (int st = 0; st > (int)SCARA_STATUS_LAST; --st)
    {
        TEST_ASSERT_NOT_EQUAL(
            0, strcmp("unknown exit code", cli_exit_str(cli_exit_from_status((scara_status_t)st))));
    }
}

/* ---- output sets: regular files ---------------------------------------------------------- */

void test_write_set_ShouldCreateTheFilesAndTheirFolders_WhenNothingExists(void)
{
    cli_file_t f[2] = {{at("new/deep/a.txt"), "alpha\n", 6}, {at("new/deep/b.txt"), "beta\n", 5}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 2));
    TEST_ASSERT_EQUAL_STRING("alpha\n", content(at("new/deep/a.txt")));
    TEST_ASSERT_EQUAL_STRING("beta\n", content(at("new/deep/b.txt")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(at("new/deep")));
}

void test_write_set_ShouldReplaceEveryFileAndKeepItsMode_WhenTheSetExists(void)
{
    put(at("a"), "old a");
    put(at("b"), "old b");
    TEST_ASSERT_EQUAL_INT(0, chmod(at("a"), 0640));
    cli_file_t f[2] = {{at("a"), "new a", 5}, {at("b"), "new b", 5}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 2));
    TEST_ASSERT_EQUAL_STRING("new a", content(at("a")));
    TEST_ASSERT_EQUAL_STRING("new b", content(at("b")));
    struct stat st;
    TEST_ASSERT_EQUAL_INT(0, stat(at("a"), &st));
    TEST_ASSERT_EQUAL_HEX(0640, st.st_mode & 0777);
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

void test_write_set_ShouldLeaveTheOldSet_WhenTheLastFileCannotBeCreated(void)
{
    put(at("a"), "old a");
    put(at("blocker"), "a file where a folder is needed");
    cli_file_t f[2] = {{at("a"), "new a", 5}, {at("blocker/b"), "new b", 5}};
    cli_set_t s;
    TEST_ASSERT_EQUAL_INT(-1, cli_set_stage(&s, f, 2));
    TEST_ASSERT_EQUAL_INT(CLI_IO, s.code);
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(s.err, "blocker/b: cannot create the folder"), s.err);
    TEST_ASSERT_EQUAL_STRING("old a", content(at("a")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

void test_write_set_ShouldRestoreTheOldSet_WhenARenameFailsInTheSwap(void)
{
    TEST_ASSERT_EQUAL_INT(0, mkdir(at("out"), 0777));
    put(at("out/a"), "old a");
    put(at("out/b"), "old b");
    cli_file_t f[3] = {{at("out/a"), "new a", 5}, {at("out/b"), "new b", 5}, {at("out/c"), "new c", 5}};
    cli_set_t s;
    TEST_ASSERT_EQUAL_INT(0, cli_set_stage(&s, f, 3));
    /* between staging and the swap, a non-empty folder appears where c goes: its rename fails
     * after a and b were swapped in */
    TEST_ASSERT_EQUAL_INT(0, mkdir(at("out/c"), 0777));
    put(at("out/c/keep"), "x");
    TEST_ASSERT_EQUAL_INT(-1, cli_set_commit(&s));
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(s.err, "out/c: cannot rename the new file into place"), s.err);
    TEST_ASSERT_EQUAL_STRING("old a", content(at("out/a")));
    TEST_ASSERT_EQUAL_STRING("old b", content(at("out/b")));
    TEST_ASSERT_EQUAL_STRING("x", content(at("out/c/keep")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(at("out")));
}

void test_write_set_ShouldRemoveNewFilesAgain_WhenTheSwapFailsAfterThem(void)
{
    cli_file_t f[2] = {{at("out/a"), "new a", 5}, {at("out/c"), "new c", 5}};
    cli_set_t s;
    TEST_ASSERT_EQUAL_INT(0, cli_set_stage(&s, f, 2));
    TEST_ASSERT_EQUAL_INT(0, mkdir(at("out/c"), 0777));
    put(at("out/c/keep"), "x");
    TEST_ASSERT_EQUAL_INT(-1, cli_set_commit(&s));
    TEST_ASSERT_EQUAL_STRING("(missing)", content(at("out/a")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(at("out")));
}

void test_write_set_ShouldLeaveNoTemporary_WhenAbandoned(void)
{
    put(at("a"), "old a");
    cli_file_t f[1] = {{at("a"), "new a", 5}};
    cli_set_t s;
    TEST_ASSERT_EQUAL_INT(0, cli_set_stage(&s, f, 1));
    TEST_ASSERT_EQUAL_INT(1, leftovers(root)); /* the staged temporary */
    cli_set_abandon(&s);
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
    TEST_ASSERT_EQUAL_STRING("old a", content(at("a")));
}

void test_write_set_ShouldRefuse_WhenTheTargetIsAFolderOrTheSameFileTwice(void)
{
    TEST_ASSERT_EQUAL_INT(0, mkdir(at("dir"), 0777));
    cli_file_t f1[1] = {{at("dir"), "x", 1}};
    TEST_ASSERT_EQUAL_INT(CLI_IO, cli_write_set("test", f1, 1));
    put(at("a"), "old a");
    TEST_ASSERT_EQUAL_INT(0, link(at("a"), at("hard")));
    cli_file_t f2[2] = {{at("a"), "new a", 5}, {at("hard"), "other", 5}};
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, cli_write_set("test", f2, 2));
    TEST_ASSERT_EQUAL_STRING("old a", content(at("a")));
    cli_file_t f3[1] = {{"-", "x", 1}};
    TEST_ASSERT_EQUAL_INT(CLI_USAGE, cli_write_set("test", f3, 1));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

/* ---- full disk, failing writes ----------------------------------------------------------- */

void test_write_set_ShouldKeepTheOldSet_WhenTheDiskIsFull(void)
{
    const char *mnt = at("small");
    TEST_ASSERT_EQUAL_INT(0, mkdir(mnt, 0777));
    if (mount("tmpfs", mnt, "tmpfs", 0, "size=64k") != 0)
    {
        TEST_IGNORE_MESSAGE("cannot mount a tmpfs here (not root): tests/py/test_cli.py covers a full "
                            "disk in a user namespace, and RLIMIT_FSIZE below a failing write");
    }
    char a[300], b[300];
    snprintf(a, sizeof a, "%s/a", mnt);
    snprintf(b, sizeof b, "%s/b", mnt);
    char *old_a = filled(20000, 'a'), *old_b = filled(20000, 'b');
    cli_file_t old[2] = {{a, old_a, 20000}, {b, old_b, 20000}};
    int first = cli_write_set("test", old, 2);
    /* the new set needs 20 k + 30 k of temporaries beside the old 40 k: more than 64 k */
    char *new_a = filled(20000, 'A'), *new_b = filled(30000, 'B');
    cli_file_t neu[2] = {{a, new_a, 20000}, {b, new_b, 30000}};
    cli_set_t s;
    int staged = cli_set_stage(&s, neu, 2);
    const char *err = strstr(s.err, "No space left on device");
    int a_same = strcmp(content(a), old_a) == 0, b_same = strcmp(content(b), old_b) == 0;
    int left = leftovers(mnt);
    TEST_ASSERT_EQUAL_INT(0, umount2(mnt, MNT_DETACH));
    free(old_a);
    free(old_b);
    free(new_a);
    free(new_b);
    TEST_ASSERT_EQUAL_INT(CLI_OK, first);
    TEST_ASSERT_EQUAL_INT(-1, staged);
    TEST_ASSERT_NOT_NULL_MESSAGE(err, s.err);
    TEST_ASSERT_TRUE_MESSAGE(a_same, "a was changed");
    TEST_ASSERT_TRUE_MESSAGE(b_same, "b was changed");
    TEST_ASSERT_EQUAL_INT(0, left);
}

void test_write_set_ShouldKeepTheOldSet_WhenAWriteFailsPartWay(void)
{
    put(at("a"), "old a");
    put(at("b"), "old b");
    pid_t pid = fork();
    TEST_ASSERT_TRUE(pid >= 0);
    if (pid == 0)
    {
        /* a file size limit of 10 kB: the 40 kB second file fails with EFBIG in write() */
        signal(SIGXFSZ, SIG_IGN);
        struct rlimit rl = {10000, 10000};
        setrlimit(RLIMIT_FSIZE, &rl);
        char *big = filled(40000, 'B');
        cli_file_t f[2] = {{at("a"), "new a", 5}, {at("b"), big, 40000}};
        _exit(cli_write_set("test", f, 2));
    }
    int status = 0;
    TEST_ASSERT_EQUAL_INT(pid, waitpid(pid, &status, 0));
    TEST_ASSERT_TRUE(WIFEXITED(status));
    TEST_ASSERT_EQUAL_INT(CLI_IO, WEXITSTATUS(status));
    TEST_ASSERT_EQUAL_STRING("old a", content(at("a")));
    TEST_ASSERT_EQUAL_STRING("old b", content(at("b")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

/* ---- special files and links ------------------------------------------------------------- */

/* A character device to write into: as root a private node (mknod) in the test's folder, so
 * that a writer that renamed over its target would break only that node and never the
 * system's /dev/null; otherwise the system's device, which a user cannot replace. */
static const char *device(const char *name, unsigned minor)
{
    static char path[2][512];
    char *p = path[minor == 7];
    snprintf(p, sizeof path[0], "%s/%s", root, name);
    if (geteuid() != 0 || mknod(p, S_IFCHR | 0666, makedev(1, minor)) != 0)
    {
        snprintf(p, sizeof path[0], "/dev/%s", name);
    }
    return p;
}

static int is_device(const char *path, unsigned minor)
{
    struct stat st;
    return lstat(path, &st) == 0 && S_ISCHR(st.st_mode) && major(st.st_rdev) == 1 &&
           minor(st.st_rdev) == minor;
}

void test_write_set_ShouldWriteIntoDevNull_AndNeverReplaceIt(void)
{
    const char *null = device("null", 3);
    cli_file_t f[2] = {{at("a"), "new a", 5}, {null, "into the void", 13}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 2));
    TEST_ASSERT_TRUE(is_device(null, 3));
    TEST_ASSERT_EQUAL_STRING("new a", content(at("a")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

void test_write_set_ShouldReportDevFull_AndLeaveTheRegularFilesOld(void)
{
    put(at("a"), "old a");
    const char *full = device("full", 7);
    cli_file_t f[2] = {{at("a"), "new a", 5}, {full, "nowhere", 7}};
    cli_set_t s;
    TEST_ASSERT_EQUAL_INT(0, cli_set_stage(&s, f, 2));
    TEST_ASSERT_EQUAL_INT(-1, cli_set_commit(&s));
    TEST_ASSERT_NOT_NULL_MESSAGE(strstr(s.err, "full: cannot write: No space left on device"), s.err);
    TEST_ASSERT_EQUAL_STRING("old a", content(at("a")));
    TEST_ASSERT_TRUE(is_device(full, 7));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

void test_write_set_ShouldWriteIntoAFifo_ForItsReader(void)
{
    TEST_ASSERT_EQUAL_INT(0, mkfifo(at("fifo"), 0600));
    pid_t pid = fork();
    TEST_ASSERT_TRUE(pid >= 0);
    if (pid == 0)
    {
        /* the reader copies what comes through the FIFO into a file */
        FILE *in = fopen(at("fifo"), "r"), *out = fopen(at("got"), "w");
        int c;
        while (in != NULL && out != NULL && (c = fgetc(in)) != EOF)
        {
            fputc(c, out);
        }
        _exit(in != NULL && out != NULL && fclose(out) == 0 ? 0 : 1);
    }
    cli_file_t f[1] = {{at("fifo"), "through the pipe\n", 17}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 1));
    int status = 0;
    TEST_ASSERT_EQUAL_INT(pid, waitpid(pid, &status, 0));
    TEST_ASSERT_EQUAL_INT(0, WEXITSTATUS(status));
    TEST_ASSERT_EQUAL_STRING("through the pipe\n", content(at("got")));
    struct stat st;
    TEST_ASSERT_EQUAL_INT(0, lstat(at("fifo"), &st));
    TEST_ASSERT_TRUE(S_ISFIFO(st.st_mode));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
}

void test_write_set_ShouldWriteThroughASymlink_AndKeepTheLink(void)
{
    TEST_ASSERT_EQUAL_INT(0, mkdir(at("real"), 0777));
    put(at("real/file"), "old");
    TEST_ASSERT_EQUAL_INT(0, symlink("real/file", at("link")));
    cli_file_t f[1] = {{at("link"), "new", 3}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 1));
    struct stat st;
    TEST_ASSERT_EQUAL_INT(0, lstat(at("link"), &st));
    TEST_ASSERT_TRUE(S_ISLNK(st.st_mode));
    TEST_ASSERT_EQUAL_STRING("new", content(at("real/file")));
    TEST_ASSERT_EQUAL_INT(0, leftovers(root));
    TEST_ASSERT_EQUAL_INT(0, leftovers(at("real")));
}

void test_write_set_ShouldCreateTheNamedFile_WhenTheSymlinkDangles(void)
{
    TEST_ASSERT_EQUAL_INT(0, symlink("elsewhere/target", at("dangling")));
    cli_file_t f[1] = {{at("dangling"), "made", 4}};
    TEST_ASSERT_EQUAL_INT(CLI_OK, cli_write_set("test", f, 1));
    struct stat st;
    TEST_ASSERT_EQUAL_INT(0, lstat(at("dangling"), &st));
    TEST_ASSERT_TRUE(S_ISLNK(st.st_mode));
    TEST_ASSERT_EQUAL_STRING("made", content(at("elsewhere/target")));
}

void test_write_set_ShouldFail_WhenLinksLoop(void)
{
    TEST_ASSERT_EQUAL_INT(0, symlink("loop2", at("loop1")));
    TEST_ASSERT_EQUAL_INT(0, symlink("loop1", at("loop2")));
    cli_file_t f[1] = {{at("loop1"), "x", 1}};
    TEST_ASSERT_EQUAL_INT(CLI_IO, cli_write_set("test", f, 1));
}

/* ---- standard output --------------------------------------------------------------------- */

static int write_stdout_into(const char *path)
{
    fflush(stdout); /* else the child writes Unity's pending output too */
    pid_t pid = fork();
    TEST_ASSERT_TRUE(pid >= 0);
    if (pid == 0)
    {
        int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd < 0 || dup2(fd, STDOUT_FILENO) < 0)
        {
            _exit(99);
        }
        _exit(cli_write_file("test", "-", "to stdout\n", 10));
    }
    int status = 0;
    TEST_ASSERT_EQUAL_INT(pid, waitpid(pid, &status, 0));
    TEST_ASSERT_TRUE(WIFEXITED(status));
    return WEXITSTATUS(status);
}

void test_write_file_ShouldWriteStdout_WhenThePathIsDash(void)
{
    TEST_ASSERT_EQUAL_INT(CLI_OK, write_stdout_into(at("captured")));
    TEST_ASSERT_EQUAL_STRING("to stdout\n", content(at("captured")));
}

void test_write_file_ShouldReportAFullStdout(void)
{
    TEST_ASSERT_EQUAL_INT(CLI_IO, write_stdout_into("/dev/full"));
}

/* ---- text -------------------------------------------------------------------------------- */

void test_buf_ShouldHoldEverythingAppended_AcrossGrowth(void)
{
    cli_buf_t b = CLI_BUF_INIT;
    for (int i = 0; i < 10000; ++i)
    {
        cli_buf_printf(&b, "%d,", i % 10);
    }
    cli_buf_append(&b, "end", 3);
    TEST_ASSERT_FALSE(b.failed);
    TEST_ASSERT_EQUAL_UINT64(20003, b.len);
    TEST_ASSERT_EQUAL_STRING("9,end", b.p + b.len - 5);
    TEST_ASSERT_EQUAL_STRING_LEN("0,1,2,", b.p, 6);
    cli_buf_free(&b);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_parse_long_ShouldAcceptWholeNumbersInRange);
    RUN_TEST(test_parse_long_ShouldRefuse_WhenTextIsNotAWholeNumberInRange);
    RUN_TEST(test_parse_real_ShouldAcceptFiniteNumbersInRange);
    RUN_TEST(test_parse_real_ShouldRefuse_WhenTextIsNotAFiniteNumberInRange);
    RUN_TEST(test_cli_parse_ShouldStoreEveryValue_WhenTheArgumentsAreGood);
    RUN_TEST(test_cli_parse_ShouldTakeDashOperands_AfterDoubleDash);
    RUN_TEST(test_cli_parse_ShouldBeAUsageError_WhenAnythingIsWrong);
    RUN_TEST(test_cli_parse_ShouldPrintHelpAndReturnOk_WhenAskedForHelp);
    RUN_TEST(test_cli_main_ShouldRunTheBodyWithItsOperands_OnlyWhenTheArgumentsAreGood);
    RUN_TEST(test_cli_exit_from_status_ShouldMapEveryStatusToItsCause);
    RUN_TEST(test_write_set_ShouldCreateTheFilesAndTheirFolders_WhenNothingExists);
    RUN_TEST(test_write_set_ShouldReplaceEveryFileAndKeepItsMode_WhenTheSetExists);
    RUN_TEST(test_write_set_ShouldLeaveTheOldSet_WhenTheLastFileCannotBeCreated);
    RUN_TEST(test_write_set_ShouldRestoreTheOldSet_WhenARenameFailsInTheSwap);
    RUN_TEST(test_write_set_ShouldRemoveNewFilesAgain_WhenTheSwapFailsAfterThem);
    RUN_TEST(test_write_set_ShouldLeaveNoTemporary_WhenAbandoned);
    RUN_TEST(test_write_set_ShouldRefuse_WhenTheTargetIsAFolderOrTheSameFileTwice);
    RUN_TEST(test_write_set_ShouldKeepTheOldSet_WhenTheDiskIsFull);
    RUN_TEST(test_write_set_ShouldKeepTheOldSet_WhenAWriteFailsPartWay);
    RUN_TEST(test_write_set_ShouldWriteIntoDevNull_AndNeverReplaceIt);
    RUN_TEST(test_write_set_ShouldReportDevFull_AndLeaveTheRegularFilesOld);
    RUN_TEST(test_write_set_ShouldWriteIntoAFifo_ForItsReader);
    RUN_TEST(test_write_set_ShouldWriteThroughASymlink_AndKeepTheLink);
    RUN_TEST(test_write_set_ShouldCreateTheNamedFile_WhenTheSymlinkDangles);
    RUN_TEST(test_write_set_ShouldFail_WhenLinksLoop);
    RUN_TEST(test_write_file_ShouldWriteStdout_WhenThePathIsDash);
    RUN_TEST(test_write_file_ShouldReportAFullStdout);
    RUN_TEST(test_buf_ShouldHoldEverythingAppended_AcrossGrowth);
    return UNITY_END();
}
