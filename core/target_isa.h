// Regions of code compiled for an instruction set beyond the build's baseline (AVX, AVX-512), which the
// code runs only after asking the CPU (__builtin_cpu_supports). Every function defined between
// SURFRONT_TARGET_BEGIN("isa,...") and SURFRONT_TARGET_END is compiled for those extensions, with GCC's
// and clang's own pragmas. Templates defined outside the region and instantiated in it must be inlined
// into the region's functions to get its instructions.
#pragma once

#define SURFRONT_PRAGMA_TEXT(x) #x
#if defined(__clang__)
#define SURFRONT_TARGET_BEGIN(isa) \
  _Pragma(SURFRONT_PRAGMA_TEXT(clang attribute push(__attribute__((target(isa))), apply_to = function)))
#define SURFRONT_TARGET_END _Pragma("clang attribute pop")
#elif defined(__GNUC__)
#define SURFRONT_TARGET_BEGIN(isa) _Pragma("GCC push_options") _Pragma(SURFRONT_PRAGMA_TEXT(GCC target(isa)))
#define SURFRONT_TARGET_END _Pragma("GCC pop_options")
#else
#define SURFRONT_TARGET_BEGIN(isa)
#define SURFRONT_TARGET_END
#endif
