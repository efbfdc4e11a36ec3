# PersonaGest Serve: real-time speech-to-gesture service (see README.md).
# This file only declares options, finds the Debian 12 packages and adds the
# subdirectories; every target is defined next to its sources.
cmake_minimum_required(VERSION 3.25)
project(persona_gest_serve VERSION 0.1.0 LANGUAGES CXX C)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# All executables land in build/bin, where scripts and tests look for them.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

option(PERSONA_WERROR "Treat compiler warnings as errors (CI turns this on)" OFF)
option(PERSONA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(PERSONA_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
set(PERSONA_SANITIZE "" CACHE STRING "Sanitizer build: empty, 'address' (ASan+UBSan) or 'thread' (TSan)")
set_property(CACHE PERSONA_SANITIZE PROPERTY STRINGS "" address thread)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(PersonaCompilerOptions)

# ---- Dependencies: exactly the Debian 12 packages listed in scripts/packages/build.txt.
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(PERSONA_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
find_package(Torch REQUIRED)
# libtorch's at::parallel_for is a header template that runs its chunks
# serially unless the including code is compiled with OpenMP (_OPENMP), so
# the model code that calls it builds with the OpenMP libtorch itself uses.
find_package(OpenMP REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
# libzip-dev ships a CMake config that needs the zipcmp tools; pkg-config does not.
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
# zlib: the CRC-32 of npz members written in chunks (WriteNpzChunks).
find_package(ZLIB REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
if(PERSONA_BUILD_TESTS)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  include(GoogleTest)
  enable_testing()
endif()

add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(server)
add_subdirectory(web)
add_subdirectory(client)
add_subdirectory(clients/python)
add_subdirectory(tools)
if(PERSONA_BUILD_TESTS)
  add_subdirectory(tests)
endif()
