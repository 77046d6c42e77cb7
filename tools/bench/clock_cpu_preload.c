/*
 * LD_PRELOAD observer for tools/bench/bench_batch.py: the CPU time a process (scara-plan) spends
 * inside scara_plan_solve, which the CLI does not report (plan.json's wall_s is wall time).
 *
 * scara_plan_solve reads CLOCK_MONOTONIC exactly twice (lib/plan/plan_solve.c: on entry and
 * before it returns, for wall_s) and nothing else in scara-plan reads that clock through libc.
 * This library's clock_gettime passes every call through to libc's and, for CLOCK_MONOTONIC,
 * also notes the process's CPU time (CLOCK_PROCESS_CPUTIME_ID). At exit it writes
 * "CALLS FIRST_NS LAST_NS\n" to the file named by SCARA_BENCH_CLOCK_LOG: with CALLS == 2,
 * LAST - FIRST is the solve's CPU time; the bench refuses any other count. It changes no result
 * (the clock's value is libc's); its own cost is two extra clock reads per call.
 *
 * Built by bench_batch.py: cc -O2 -shared -fPIC -o build/bench/libclock-cpu-preload.so THIS -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef int (*clock_gettime_fn)(clockid_t, struct timespec *);

static clock_gettime_fn real_clock_gettime;
static unsigned long calls;
static long long first_ns;
static long long last_ns;

static long long cpu_ns(void)
{
    struct timespec ts;
    if (real_clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0)
    {
        return -1;
    }
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

int clock_gettime(clockid_t id, struct timespec *ts)
{
    if (real_clock_gettime == NULL)
    {
        real_clock_gettime = (clock_gettime_fn)dlsym(RTLD_NEXT, "clock_gettime");
    }
    if (id == CLOCK_MONOTONIC)
    {
        /* read before the clock each time: LAST - FIRST is the code between the two readings */
        const long long c = cpu_ns();
        const int r = real_clock_gettime(id, ts);
        if (calls++ == 0)
        {
            first_ns = c;
        }
        last_ns = c;
        return r;
    }
    return real_clock_gettime(id, ts);
}

__attribute__((destructor)) static void report(void)
{
    const char *path = getenv("SCARA_BENCH_CLOCK_LOG");
    if (path == NULL)
    {
        return;
    }
    FILE *f = fopen(path, "w");
    if (f != NULL)
    {
        fprintf(f, "%lu %lld %lld\n", calls, first_ns, last_ns);
        fclose(f);
    }
}
