// bboxpred — internals: the compiler warnings the headers' own code silences.
#pragma once

// GCC 12.0 to 12.2 (Debian 12's) report -Wuninitialized / -Wmaybe-uninitialized inside
// their own AVX-512 intrinsics (the _mm512_undefined_* merge operands, GCC bug 105593)
// wherever Eigen's packet math is inlined: dozens of warnings for one user file built
// with -Wall. The headers that do Eigen arithmetic bracket their code with these, so
// that the user's own code keeps every warning.
#if defined(__GNUC__) && !defined(__clang__)
#define BBOXPRED_WARNINGS_PUSH                                    \
  _Pragma("GCC diagnostic push")                                  \
  _Pragma("GCC diagnostic ignored \"-Wuninitialized\"")           \
  _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")
#define BBOXPRED_WARNINGS_POP _Pragma("GCC diagnostic pop")
#else
#define BBOXPRED_WARNINGS_PUSH
#define BBOXPRED_WARNINGS_POP
#endif
