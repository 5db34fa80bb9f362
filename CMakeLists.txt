# powderstream compiled core: one nanobind extension module per solver layer,
# installed into the package `powderstream._core`.
#   cpp/common   - small vector maths, threading helpers, build info (header-mostly)
#   cpp/dem      - discrete elements for the powder          -> powderstream._core._dem
#   cpp/cfd      - incompressible PISO finite-volume solver   -> powderstream._core._cfd
#   cpp/coupling - gas <-> particle exchange (depends on both) -> powderstream._core._coupling
# The solver modules are built once per SIMD path (_cfd_baseline, _cfd_avx2, ...); the package
# imports one path per process as _cfd etc. (src/powderstream/_core/__init__.py).
# Nothing is downloaded at configure time: nanobind comes from the build environment (PyPI),
# OpenMP from the compiler.
cmake_minimum_required(VERSION 3.18...3.30)
project(powderstream LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(POWDERSTREAM_BENCHMARKS "Also build the benchmark hooks (powderstream._core._dem_bench)" OFF)
# Instruction-set paths to build ("all", or a list such as "avx2" for a fast developer rebuild).
set(POWDERSTREAM_SIMD_PATHS "all" CACHE STRING "SIMD paths of the solver modules: all, or a list of baseline;avx2;avx512")
if(DEFINED POWDERSTREAM_NATIVE)
  message(WARNING "POWDERSTREAM_NATIVE is gone: the core is built per instruction set and picks its path at import")
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# No -ffast-math: results must be reproducible bit for bit (DESIGN section 2), and
# reassociation would make them depend on vector width. -ffp-contract=off: no fused multiply-add
# that one path would have and another not, so every path computes the same bits.
# -fno-trapping-math changes no result (no FP trap is ever enabled): it lets GCC if-convert a
# select between two quotients, which 256-bit code otherwise keeps as a branch
# (benchmarks/build/results/simd_library.md).
set(POWDERSTREAM_CXX_FLAGS -O3 -Wall -Wextra -Wno-unused-parameter -ffp-contract=off -fno-trapping-math)

# No -march=native (a build must run on any CPU of its architecture): each solver module is
# compiled once per path and powderstream._core imports the best one the CPU supports.
# x86-64: baseline = SSE2 (every x86-64 CPU), avx2 = x86-64-v3 (AVX2, FMA, BMI2), avx512 = x86-64-v4.
# aarch64: NEON is part of armv8-a, so the baseline path is already vectorised. Others: baseline.
include(CheckCXXCompilerFlag)
set(POWDERSTREAM_FLAGS_baseline "")
set(_all_paths baseline)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  check_cxx_compiler_flag(-march=x86-64-v3 POWDERSTREAM_HAS_X86_64_V3)
  check_cxx_compiler_flag(-march=x86-64-v4 POWDERSTREAM_HAS_X86_64_V4)
  if(POWDERSTREAM_HAS_X86_64_V3)
    list(APPEND _all_paths avx2)
    set(POWDERSTREAM_FLAGS_avx2 -march=x86-64-v3)
  endif()
  if(POWDERSTREAM_HAS_X86_64_V4)
    list(APPEND _all_paths avx512)
    set(POWDERSTREAM_FLAGS_avx512 -march=x86-64-v4)
  endif()
endif()
if(POWDERSTREAM_SIMD_PATHS STREQUAL "all")
  set(POWDERSTREAM_PATHS ${_all_paths})
else()
  string(REPLACE "," ";" POWDERSTREAM_PATHS "${POWDERSTREAM_SIMD_PATHS}")
  foreach(path ${POWDERSTREAM_PATHS})
    if(NOT path IN_LIST _all_paths)
      message(FATAL_ERROR "POWDERSTREAM_SIMD_PATHS: '${path}' cannot be built here (possible: ${_all_paths})")
    endif()
  endforeach()
endif()
message(STATUS "powderstream SIMD paths: ${POWDERSTREAM_PATHS}")

function(powderstream_add_module name)
  nanobind_add_module(${name} NB_STATIC ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
  target_compile_options(${name} PRIVATE ${POWDERSTREAM_CXX_FLAGS})
  target_link_libraries(${name} PRIVATE OpenMP::OpenMP_CXX)
  install(TARGETS ${name} LIBRARY DESTINATION powderstream/_core)
endfunction()

# One module per path, named <module>_<path>: nanobind needs the file name and the NB_MODULE name
# to agree, so the binding source takes its name from POWDERSTREAM_MODULE.
function(powderstream_add_variants name)
  foreach(path ${POWDERSTREAM_PATHS})
    powderstream_add_module(${name}_${path} ${ARGN})
    target_compile_options(${name}_${path} PRIVATE ${POWDERSTREAM_FLAGS_${path}})
    target_compile_definitions(${name}_${path} PRIVATE POWDERSTREAM_MODULE=${name}_${path})
  endforeach()
endfunction()

# _common is one baseline module: it answers which paths the CPU supports before any is imported.
string(REPLACE ";" "," _paths_csv "${POWDERSTREAM_PATHS}")
powderstream_add_module(_common cpp/bindings/common_module.cpp)
target_compile_definitions(_common PRIVATE "POWDERSTREAM_PATHS_BUILT=\"${_paths_csv}\"")

# Each solver layer: its sources in cpp/<layer>/*.cpp, its binding in cpp/bindings/<layer>_module.cpp.
foreach(layer dem cfd coupling)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/bindings/${layer}_module.cpp)
    file(GLOB ${layer}_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/${layer}/*.cpp)
    powderstream_add_variants(_${layer} cpp/bindings/${layer}_module.cpp ${${layer}_sources})
  endif()
endforeach()
# Benchmark hooks stay out of the product modules: a separate module, only on request
# (pip install -e . -Ccmake.define.POWDERSTREAM_BENCHMARKS=ON). It compiles the DEM sources
# itself, with the same flags, so what it times is the product's code.
if(POWDERSTREAM_BENCHMARKS)
  powderstream_add_variants(_dem_bench benchmarks/dem/dem_bench_module.cpp ${dem_sources})
endif()
# The coupling's drag loop and the DEM's batched contact pass vectorise only if sqrt() need not
# set errno; the results are the same bits (errno is the only difference, and nothing reads it).
# The coupling's passes gain ~15 % from 512-bit
# vectors where the CPU has them (GCC defaults to 256); lane-wise arithmetic, no vectorised
# floating-point reductions, so the same bits at any width (benchmarks/coupling/results/exchange.md).
foreach(path ${POWDERSTREAM_PATHS})
  foreach(module _coupling _dem _dem_bench)
    if(TARGET ${module}_${path})
      target_compile_options(${module}_${path} PRIVATE -fno-math-errno)
    endif()
  endforeach()
endforeach()
if(TARGET _coupling_avx512)
  target_compile_options(_coupling_avx512 PRIVATE -mprefer-vector-width=512)
endif()
