/* Plain-data (de)serialisation of FMU and solver state: every value is one
 * little-endian 8-byte word (doubles by their IEEE-754 bits, integers as
 * int64), so a state written by one process or platform reads back in any
 * other. A writer with buf == NULL only counts; a reader never reads past
 * its end and records the first failure. */
#ifndef BEERMAT_STATE_IO_H
#define BEERMAT_STATE_IO_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

typedef struct {
    unsigned char *buf;     /* NULL: count only */
    size_t pos;
} StateWriter;

typedef struct {
    const unsigned char *buf;
    size_t size, pos;
    int failed;
    const char *what;       /* the field being read, for messages */
} StateReader;

static inline void sw_u64(StateWriter *w, uint64_t v) {
    if (w->buf)
        for (int i = 0; i < 8; i++) w->buf[w->pos + i] = (unsigned char)(v >> (8 * i));
    w->pos += 8;
}

static inline void sw_f64(StateWriter *w, double v) {
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    sw_u64(w, bits);
}

static inline void sw_int(StateWriter *w, long long v) { sw_u64(w, (uint64_t)v); }

static inline void sw_f64s(StateWriter *w, const double *v, int n) {
    for (int i = 0; i < n; i++) sw_f64(w, v[i]);
}

static inline uint64_t sr_u64(StateReader *r) {
    uint64_t v = 0;
    if (r->failed || r->size - r->pos < 8 || r->pos > r->size) { r->failed = 1; return 0; }
    for (int i = 0; i < 8; i++) v |= (uint64_t)r->buf[r->pos + i] << (8 * i);
    r->pos += 8;
    return v;
}

static inline double sr_f64(StateReader *r) {
    uint64_t bits = sr_u64(r);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static inline long long sr_int(StateReader *r) { return (long long)sr_u64(r); }

static inline void sr_f64s(StateReader *r, double *v, int n) {
    for (int i = 0; i < n; i++) v[i] = sr_f64(r);
}

/* FNV-1a, 64 bit: the state's checksum */
static inline uint64_t state_checksum(const unsigned char *p, size_t n) {
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ull; }
    return h;
}

#endif
