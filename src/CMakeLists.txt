# The solver library: everything but main(), so tests link the same code.
add_library(ghostflip_core
  core/events.cpp
  scene/scene.cpp
  solids/solids.cpp
  grid/liquid.cpp
  transfer/transfer.cpp
  pressure/pressure.cpp
  sheets/sheets.cpp
  sheets/ghost_mass.cpp
  surface/surface.cpp
  io/surface_writer.cpp
  sim/simulation.cpp
  io/frame_writer.cpp)
target_include_directories(ghostflip_core PUBLIC ${PROJECT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(ghostflip_core PUBLIC ${HDF5_DEFINITIONS})
target_link_libraries(ghostflip_core
  PUBLIC ghostflip_decomposition PkgConfig::PETSC PkgConfig::TOMLPP Eigen3::Eigen MPI::MPI_CXX ${HDF5_C_LIBRARIES}
         VTK::CommonCore VTK::CommonDataModel VTK::FiltersCore VTK::IOXML
  PRIVATE ghostflip_warnings)
# `#pragma omp simd` only (vectorised reductions without -ffast-math); no OpenMP runtime.
target_compile_options(ghostflip_core PRIVATE -fopenmp-simd)

# decomposition/ uses the particle and field containers.
target_sources(ghostflip_decomposition PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/particles/particles.cpp)

add_executable(ghostflip main.cpp)
target_link_libraries(ghostflip PRIVATE ghostflip_core ghostflip_warnings)
set_target_properties(ghostflip PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
