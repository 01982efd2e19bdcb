# Finds every dependency of the build and, where one is missing, stops with a
# message that names the Debian 12 package to install (scripts/setup-deps
# installs them all), instead of letting a package's own config file fail first.

# ghostflip_missing(WHAT PACKAGE [DETAIL]): the one way this file stops configure.
function(ghostflip_missing what package)
  set(detail "")
  if(ARGC GREATER 2)
    set(detail "\n  ${ARGV2}")
  endif()
  message(FATAL_ERROR "ghostflip needs ${what}: on Debian 12 install ${package} "
                      "(scripts/setup-deps installs every package the build needs).${detail}")
endfunction()

find_package(MPI QUIET COMPONENTS C CXX)
if(NOT MPI_FOUND)
  ghostflip_missing("an MPI with C and C++ bindings" "libopenmpi-dev")
endif()
if(NOT MPIEXEC_EXECUTABLE)
  ghostflip_missing("mpiexec to run the program and its tests" "openmpi-bin")
endif()
find_package(PkgConfig QUIET)
if(NOT PKG_CONFIG_FOUND)
  ghostflip_missing("pkg-config" "pkg-config")
endif()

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
pkg_check_modules(PETSC QUIET IMPORTED_TARGET PETSc>=3.18)
if(NOT PETSC_FOUND)
  ghostflip_missing("PETSc >= 3.18" "petsc-dev" "Elsewhere set PETSC_DIR (and PETSC_ARCH) to a PETSc build.")
endif()

set(HDF5_PREFER_PARALLEL ON)
find_package(HDF5 QUIET COMPONENTS C)
if(NOT HDF5_FOUND OR NOT HDF5_IS_PARALLEL)
  ghostflip_missing("a parallel (MPI) HDF5" "libhdf5-openmpi-dev")
endif()
find_package(Eigen3 3.3 QUIET NO_MODULE)
if(NOT Eigen3_FOUND)
  ghostflip_missing("Eigen 3" "libeigen3-dev")
endif()
pkg_check_modules(TOMLPP QUIET IMPORTED_TARGET tomlplusplus)
if(NOT TOMLPP_FOUND)
  ghostflip_missing("toml++" "libtomlplusplus-dev")
endif()

# VTK for the surface meshes: Debian's libvtk9-dev cannot be installed next to
# python3-paraview (which pvbatch and the ParaView checks use), so the VTK that
# ParaView ships (paraview-dev, VTK 9.2) is looked for first; any other VTK 9 works.
# ParaView's VTK config imports targets of python3-paraview's modules and fails
# with a bare "file does not exist" when that package is missing: check first.
set(_gf_pv_vtk /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/paraview-5.11/vtk)
if(EXISTS ${_gf_pv_vtk}/VTKPython-targets.cmake)
  file(GLOB _gf_pv_targets ${_gf_pv_vtk}/VTKPython-targets-*.cmake)
  foreach(_gf_file IN LISTS _gf_pv_targets)
    file(STRINGS ${_gf_file} _gf_refs REGEX "_cmake_import_check_files_for_")
    foreach(_gf_ref IN LISTS _gf_refs)
      # The config's _IMPORT_PREFIX is five folders above it (/usr).
      if(_gf_ref MATCHES "\\\${_IMPORT_PREFIX}/([^\"]+)")
        get_filename_component(_gf_prefix ${_gf_pv_vtk}/../../../../.. ABSOLUTE)
        if(NOT EXISTS ${_gf_prefix}/${CMAKE_MATCH_1})
          ghostflip_missing("ParaView's VTK Python modules, which its VTK config (paraview-dev) references"
                            "python3-paraview" "Missing: ${_gf_prefix}/${CMAKE_MATCH_1}")
        endif()
        break()
      endif()
    endforeach()
  endforeach()
  find_package(VTK 9 CONFIG QUIET COMPONENTS CommonCore CommonDataModel FiltersCore IOXML PATHS ${_gf_pv_vtk}
               NO_DEFAULT_PATH)
endif()
if(NOT VTK_FOUND)
  find_package(VTK 9 CONFIG QUIET COMPONENTS CommonCore CommonDataModel FiltersCore IOXML)
endif()
if(NOT VTK_FOUND)
  ghostflip_missing("VTK 9 (CommonCore, CommonDataModel, FiltersCore, IOXML)" "paraview-dev python3-paraview")
endif()
message(STATUS "VTK ${VTK_VERSION} (${VTK_DIR})")

if(GHOSTFLIP_TESTS)
  find_package(GTest QUIET)
  if(NOT GTest_FOUND)
    ghostflip_missing("GoogleTest for the test suite" "libgtest-dev")
  endif()
  # The whole-program tests read frames with h5py and numpy and check the
  # surface series in ParaView: Debian's interpreter has them.
  if(EXISTS /usr/bin/python3 AND NOT Python3_EXECUTABLE)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 QUIET COMPONENTS Interpreter)
  if(NOT Python3_FOUND)
    ghostflip_missing("Python 3 for the test scripts" "python3")
  endif()
  foreach(_gf_mod_pkg "h5py;python3-h5py" "numpy;python3-numpy" "paraview.simple;python3-paraview")
    list(GET _gf_mod_pkg 0 _gf_mod)
    list(GET _gf_mod_pkg 1 _gf_pkg)
    execute_process(COMMAND ${Python3_EXECUTABLE} -c "import ${_gf_mod}" RESULT_VARIABLE _gf_rc OUTPUT_QUIET ERROR_QUIET)
    if(NOT _gf_rc EQUAL 0)
      ghostflip_missing("the Python module ${_gf_mod} in ${Python3_EXECUTABLE} for the test scripts" ${_gf_pkg})
    endif()
  endforeach()
  find_program(GHOSTFLIP_CLANG_FORMAT clang-format)
  if(NOT GHOSTFLIP_CLANG_FORMAT)
    ghostflip_missing("clang-format for the formatting test" "clang-format")
  endif()
  find_program(GHOSTFLIP_TIME_PROGRAM time PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT GHOSTFLIP_TIME_PROGRAM)
    ghostflip_missing("/usr/bin/time for the memory checks of the tests" "time")
  endif()
endif()

# OpenVDB (output.vdb) only when asked for. Its own FindOpenVDB module wants
# Boost's iostreams CMake config, which only the library (built with delayed
# loading) needs, not its headers: look for the library and its TBB directly.
if(GHOSTFLIP_OPENVDB)
  find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h)
  find_library(OPENVDB_LIBRARY openvdb)
  find_library(OPENVDB_TBB_LIBRARY tbb)
  find_library(OPENVDB_IMATH_LIBRARY NAMES Imath Imath-3_1)  # its half type, in the headers
  if(NOT OPENVDB_INCLUDE_DIR OR NOT OPENVDB_LIBRARY OR NOT OPENVDB_TBB_LIBRARY OR NOT OPENVDB_IMATH_LIBRARY)
    ghostflip_missing("OpenVDB for GHOSTFLIP_OPENVDB=ON" "libopenvdb-dev"
                      "Or configure without -DGHOSTFLIP_OPENVDB=ON (output.vdb is then refused).")
  endif()
  add_library(OpenVDB::openvdb INTERFACE IMPORTED)
  set_target_properties(OpenVDB::openvdb PROPERTIES INTERFACE_INCLUDE_DIRECTORIES ${OPENVDB_INCLUDE_DIR}
                        INTERFACE_LINK_LIBRARIES "${OPENVDB_LIBRARY};${OPENVDB_TBB_LIBRARY};${OPENVDB_IMATH_LIBRARY}")
endif()
