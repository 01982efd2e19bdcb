cmake_minimum_required(VERSION 3.25)
# C is enabled as well as CXX: FindHDF5 probes the C compiler wrappers.
project(ghostflip LANGUAGES C CXX VERSION 0.1.0)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GHOSTFLIP_TESTS "Build the CTest suite" ON)
option(GHOSTFLIP_WERROR "Treat warnings as errors (developer build)" OFF)
option(GHOSTFLIP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(GHOSTFLIP_ASSERTIONS "Enable libstdc++ assertions (test build)" OFF)
option(GHOSTFLIP_OPENVDB "Write OpenVDB frames (output.vdb); needs libopenvdb-dev" OFF)

# The CUDA per-rank kernels (src/gpu/gpu.hpp, docs/gpu.md): on by default
# where nvcc is found ($CUDA_HOME/bin, PATH, /usr/local/cuda/bin), off
# elsewhere. Built for compute 8.0 and 9.0 (A100, H100/H200) unless
# CMAKE_CUDA_ARCHITECTURES says otherwise, with the CUDA runtime linked
# statically, so that the kernels' test program runs on a machine that has
# the driver and nothing else.
include(CheckLanguage)
if(NOT DEFINED CMAKE_CUDA_COMPILER AND NOT DEFINED ENV{CUDACXX})
  find_program(GHOSTFLIP_NVCC nvcc HINTS "$ENV{CUDA_HOME}/bin" /usr/local/cuda/bin)
  if(GHOSTFLIP_NVCC)
    set(CMAKE_CUDA_COMPILER "${GHOSTFLIP_NVCC}")
  endif()
endif()
check_language(CUDA)
set(GHOSTFLIP_CUDA_DEFAULT OFF)
if(CMAKE_CUDA_COMPILER)
  set(GHOSTFLIP_CUDA_DEFAULT ON)
endif()
option(GHOSTFLIP_CUDA "The CUDA per-rank kernels (src/gpu/); default: on where nvcc is found" ${GHOSTFLIP_CUDA_DEFAULT})
if(GHOSTFLIP_CUDA)
  if(NOT CMAKE_CUDA_COMPILER)
    message(FATAL_ERROR "GHOSTFLIP_CUDA=ON, but no working nvcc was found: set CUDA_HOME (nvcc in $CUDA_HOME/bin) "
                        "or CMAKE_CUDA_COMPILER, or configure with -DGHOSTFLIP_CUDA=OFF")
  endif()
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    set(CMAKE_CUDA_ARCHITECTURES 80 90)
  endif()
  enable_language(CUDA)
  find_package(CUDAToolkit REQUIRED)
  message(STATUS "ghostflip: the CUDA path with ${CMAKE_CUDA_COMPILER} (${CMAKE_CUDA_COMPILER_VERSION}), "
                 "architectures ${CMAKE_CUDA_ARCHITECTURES}")
else()
  message(STATUS "ghostflip: no CUDA path (GHOSTFLIP_CUDA=OFF)")
endif()

include(cmake/GhostflipDependencies.cmake)

add_library(ghostflip_warnings INTERFACE)
target_compile_options(ghostflip_warnings INTERFACE -Wall -Wextra -Wshadow)
if(GHOSTFLIP_WERROR)
  target_compile_options(ghostflip_warnings INTERFACE -Werror)
endif()
if(GHOSTFLIP_ASSERTIONS)
  target_compile_definitions(ghostflip_warnings INTERFACE _GLIBCXX_ASSERTIONS)
endif()
if(GHOSTFLIP_SANITIZE)
  target_compile_options(ghostflip_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(ghostflip_warnings INTERFACE -fsanitize=address,undefined)
endif()

add_subdirectory(src)

if(GHOSTFLIP_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
