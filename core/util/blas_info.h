// Which BLAS the process runs with, for the start-up log.
//
// Debian's libtorch links the generic libblas.so.3, which resolves through the
// alternatives system to the reference BLAS (about 30x slower) unless an
// optimised one such as libopenblas0-pthread is installed. Thread-safe.
#ifndef PERSONA_CORE_UTIL_BLAS_INFO_H_
#define PERSONA_CORE_UTIL_BLAS_INFO_H_

#include <string>

namespace persona {

struct BlasInfo {
  std::string library_path;  // Resolved path of the loaded libblas.so.3.
  std::string vendor;        // "openblas", "reference", "mkl", "blis" or "unknown".
  std::string config;        // OpenBLAS' own build/config string, if any.
  int threads = 0;           // BLAS worker threads, 0 if unknown.
  bool optimized = false;    // False for the reference BLAS.
};

// Inspects the running process (its loaded libraries and exported symbols).
BlasInfo DetectBlas();

// Sets the BLAS library's own worker-thread count, where it exposes one
// (OpenBLAS keeps a pthread pool apart from libtorch's OpenMP threads; left
// larger than libtorch's count, its idle workers spin in sched_yield and
// steal the cores). Returns false when the BLAS has no such control.
bool SetBlasThreads(int threads);

}  // namespace persona

#endif  // PERSONA_CORE_UTIL_BLAS_INFO_H_
