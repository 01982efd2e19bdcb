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

find_package(MPI REQUIRED COMPONENTS C CXX)
find_package(PkgConfig REQUIRED)

# PETSc: PETSC_DIR/PETSC_ARCH when given (a PETSc build tree), else pkg-config.
if(DEFINED ENV{PETSC_DIR} AND NOT DEFINED PETSC_DIR)
  set(PETSC_DIR $ENV{PETSC_DIR})
endif()
if(DEFINED ENV{PETSC_ARCH} AND NOT DEFINED PETSC_ARCH)
  set(PETSC_ARCH $ENV{PETSC_ARCH})
endif()
if(PETSC_DIR)
  set(ENV{PKG_CONFIG_PATH} "${PETSC_DIR}/${PETSC_ARCH}/lib/pkgconfig:${PETSC_DIR}/lib/pkgconfig:$ENV{PKG_CONFIG_PATH}")
endif()
pkg_check_modules(PETSC REQUIRED IMPORTED_TARGET PETSc>=3.18)

set(HDF5_PREFER_PARALLEL ON)
find_package(HDF5 REQUIRED COMPONENTS C)
if(NOT HDF5_IS_PARALLEL)
  message(FATAL_ERROR "ghostflip needs a parallel (MPI) HDF5 build; on Debian: libhdf5-openmpi-dev")
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
# VTK for the surface meshes: Debian's libvtk9-dev cannot be installed next to
# python3-paraview (which the rendering scripts use), so the VTK that ParaView
# ships (paraview-dev, VTK 9.2) is looked for first; any other VTK 9 works.
find_package(VTK 9 CONFIG QUIET COMPONENTS CommonCore CommonDataModel FiltersCore IOXML
             PATHS /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/paraview-5.11/vtk NO_DEFAULT_PATH)
if(NOT VTK_FOUND)
  find_package(VTK 9 CONFIG REQUIRED COMPONENTS CommonCore CommonDataModel FiltersCore IOXML)
endif()
message(STATUS "VTK ${VTK_VERSION} (${VTK_DIR})")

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

add_subdirectory(decomposition)
add_subdirectory(src)

if(GHOSTFLIP_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
