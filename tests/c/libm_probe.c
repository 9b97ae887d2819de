/* Prints the math library's results for the functions the FMU calls, on a fixed set of arguments,
 * as the bits of each double, so that the libm of each platform can be compared in ulps. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static uint64_t state = 88172645463325252ull;
static double uniform(double lo, double hi) {            /* xorshift64: the same numbers everywhere */
    state ^= state << 13; state ^= state >> 7; state ^= state << 17;
    return lo + (hi - lo) * (double)(state >> 11) / 9007199254740992.0;
}
static void out(const char *name, double v) {
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    printf("%s %016llx\n", name, (unsigned long long)bits);
}

int main(void) {
    for (int i = 0; i < 2000; i++) {
        double a = uniform(-10.0, 10.0), b = uniform(-10.0, 10.0), p = uniform(1e-3, 50.0), u = uniform(-1.0, 1.0);
        out("sin", sin(a)); out("cos", cos(a)); out("atan2", atan2(a, b)); out("acos", acos(u));
        out("exp", exp(a)); out("log", log(p)); out("pow", pow(p, b / 4)); out("sqrt", sqrt(p));
        out("fmin", fmin(a, b)); out("fmax", fmax(a, b)); out("ldexp", ldexp(a, (int)b));
    }
    return 0;
}
