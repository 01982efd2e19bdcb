#pragma once
// Run-time dispatch of the hot neighbour kernels: GCC builds an AVX-512, an
// AVX2+FMA and a baseline x86-64 version of a function marked GF_CLONES and
// picks one at load time from the CPU, so the binary stays portable.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define GF_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define GF_CLONES
#endif
