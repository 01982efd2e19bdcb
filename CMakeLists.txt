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
