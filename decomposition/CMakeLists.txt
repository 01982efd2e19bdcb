add_library(ghostflip_decomposition
  decomposition.cpp
  migration.cpp
  halo_particles.cpp
  reduction.cpp
  node_grid.cpp)
target_include_directories(ghostflip_decomposition PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ghostflip_decomposition
  PUBLIC PkgConfig::PETSC MPI::MPI_CXX
  PRIVATE ghostflip_warnings)
