/* Linux binaries that load on glibc 2.17 (RHEL 7) and later: glibc 2.29 gave exp, log, pow, exp2 and log2
 * new symbol versions; these directives bind the calls to the versions every glibc has (the same
 * results: the old versions wrap the same implementation). Included first into every Linux compilation
 * unit of an FMU (fmu_build.platforms: -include). */
#ifndef BEERMAT_GLIBC_COMPAT_H
#define BEERMAT_GLIBC_COMPAT_H
#if defined(__linux__) && defined(__x86_64__)
#define BEERMAT_GLIBC_BASE "GLIBC_2.2.5"
#elif defined(__linux__) && defined(__aarch64__)
#define BEERMAT_GLIBC_BASE "GLIBC_2.17"
#endif
#ifdef BEERMAT_GLIBC_BASE
__asm__(".symver exp,exp@" BEERMAT_GLIBC_BASE);
__asm__(".symver log,log@" BEERMAT_GLIBC_BASE);
__asm__(".symver pow,pow@" BEERMAT_GLIBC_BASE);
__asm__(".symver exp2,exp2@" BEERMAT_GLIBC_BASE);
__asm__(".symver log2,log2@" BEERMAT_GLIBC_BASE);
#endif
#endif
