// An invariant check for fuzz targets: a violated property aborts, which
// libFuzzer reports as a crash with the input that caused it.
#ifndef PERSONA_TESTS_FUZZ_FUZZ_CHECK_H_
#define PERSONA_TESTS_FUZZ_FUZZ_CHECK_H_

#include <cstdio>
#include <cstdlib>

#define PERSONA_FUZZ_CHECK(condition)                                              \
  do {                                                                             \
    if (!(condition)) {                                                            \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                \
    }                                                                              \
  } while (false)

#endif  // PERSONA_TESTS_FUZZ_FUZZ_CHECK_H_
