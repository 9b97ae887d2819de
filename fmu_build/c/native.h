/* What the toolkit's native library's C files share (native.c, native_bench.c). */
#ifndef BEERMAT_NATIVE_H
#define BEERMAT_NATIVE_H

#if defined(_WIN32)
#define BM_EXPORT __declspec(dllexport)
#else
#define BM_EXPORT __attribute__((visibility("default")))
#endif

#endif
