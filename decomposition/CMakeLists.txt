# The only module that knows ranks: every MPI call of the project is here.
add_library(gf_decomposition STATIC balance.cpp decomposition.cpp migration.cpp halo_particles.cpp reduction.cpp node_grid.cpp
                                    runtime.cpp)
target_include_directories(gf_decomposition PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gf_decomposition PUBLIC gf_grid gf_particles PkgConfig::PETSC MPI::MPI_CXX
                                       PRIVATE ghostflip_warnings)
