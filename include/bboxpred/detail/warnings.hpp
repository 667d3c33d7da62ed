// bboxpred — internals: the compiler warnings the headers' own code silences.
#pragma once

// GCC 12.0 to 12.2 (Debian 12's) report -Wuninitialized / -Wmaybe-uninitialized inside
// their own AVX-512 intrinsics (the _mm512_undefined_* merge operands, GCC bug 105593)
// wherever Eigen's packet math is inlined: dozens of warnings for one user file built
// with -Wall. They also report -Waggressive-loop-optimizations ("iteration 2^62 invokes
// undefined behavior") on the BF16 rounding loop once it is inlined into a step whose
// row bound they cannot see. The headers that do Eigen arithmetic bracket their code
// with these, so that the user's own code keeps every warning.
#if defined(__GNUC__) && !defined(__clang__)
#define BBOXPRED_WARNINGS_PUSH                                    \
  _Pragma("GCC diagnostic push")                                  \
  _Pragma("GCC diagnostic ignored \"-Wuninitialized\"")           \
  _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")   \
  _Pragma("GCC diagnostic ignored \"-Waggressive-loop-optimizations\"")
#define BBOXPRED_WARNINGS_POP _Pragma("GCC diagnostic pop")
#else
#define BBOXPRED_WARNINGS_PUSH
#define BBOXPRED_WARNINGS_POP
#endif
