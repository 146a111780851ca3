/* replay.c - a pure C driver: replays recorded measurements through the controller and
 * times each step (CLOCK_MONOTONIC).
 *
 *   ./replay IN OUT [u0]
 *
 * IN: one sample a line, "y w" (mm). OUT: one line per sample, "u ns cpu_ns" (the command
 * [V], the step's wall-clock time and its thread CPU time [ns]; the CPU time leaves out
 * the time the process was preempted). The controller is reset to u0 (default: the generated
 * u0) before the first sample. Exit status 0, or 1 for a bad file or argument. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "pmpc.h"

static long long now_ns(clockid_t clock)
{
    struct timespec t;
    clock_gettime(clock, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

int main(int argc, char **argv)
{
    FILE *in, *out;
    double y, w, u;
    long long t0, t1, c0, c1;
    if (argc < 3) {
        fprintf(stderr, "usage: %s IN OUT [u0]\n", argv[0]);
        return 1;
    }
    if ((argc > 3 ? pmpc_reset(atof(argv[3])) : pmpc_init()) != PMPC_OK) {
        fprintf(stderr, "bad u0\n");
        return 1;
    }
    in = fopen(argv[1], "r");
    out = fopen(argv[2], "w");
    if (!in || !out) {
        fprintf(stderr, "cannot open %s or %s\n", argv[1], argv[2]);
        return 1;
    }
    while (fscanf(in, "%lf %lf", &y, &w) == 2) {
        c0 = now_ns(CLOCK_THREAD_CPUTIME_ID);
        t0 = now_ns(CLOCK_MONOTONIC);
        if (pmpc_step(y, w, &u) != PMPC_OK) {
            fprintf(stderr, "step rejected y = %g, w = %g\n", y, w);
            return 1;
        }
        t1 = now_ns(CLOCK_MONOTONIC);
        c1 = now_ns(CLOCK_THREAD_CPUTIME_ID);
        fprintf(out, "%.17g %lld %lld\n", u, t1 - t0, c1 - c0);
    }
    fclose(in);
    fclose(out);
    return 0;
}
