# One static library per module, linked in the layer order of
# docs/architecture.md: a module links only the modules below it, so an
# include that ran back up would fail to link (and tests/scripts/layers.py
# checks the includes themselves).
#   ghostflip_module(NAME SOURCES... [DEPS targets...])
function(ghostflip_module name)
  cmake_parse_arguments(M "" "" "SOURCES;DEPS" ${ARGN})
  if(M_SOURCES)
    add_library(gf_${name} STATIC ${M_SOURCES})
    target_include_directories(gf_${name} PUBLIC ${PROJECT_SOURCE_DIR})
    target_link_libraries(gf_${name} PUBLIC ${M_DEPS} PRIVATE ghostflip_warnings)
    # `#pragma omp simd` only (vectorised reductions without -ffast-math); no OpenMP runtime.
    target_compile_options(gf_${name} PRIVATE -fopenmp-simd)
  else()
    add_library(gf_${name} INTERFACE)
    target_include_directories(gf_${name} INTERFACE ${PROJECT_SOURCE_DIR})
    target_link_libraries(gf_${name} INTERFACE ${M_DEPS})
  endif()
endfunction()

set(VTK_MODULES VTK::CommonCore VTK::CommonDataModel VTK::FiltersCore VTK::IOXML)

# The CUDA kernels (gpu.hpp names no MPI, PETSc or CUDA type), or the
# stand-in that says the build has none.
if(GHOSTFLIP_CUDA)
  add_library(gf_gpu STATIC gpu/kernels.cu)
  # --fmad=false: no fused multiply-adds, so that a kernel's arithmetic is
  # the CPU reference's, operation for operation (tests/gpu/gpu_kernels.cpp).
  target_compile_options(gf_gpu PRIVATE --fmad=false -Xcompiler=-Wall,-Wextra,-Wshadow)
  set_target_properties(gf_gpu PROPERTIES CUDA_RUNTIME_LIBRARY Static POSITION_INDEPENDENT_CODE ON CUDA_STANDARD 17)
  target_link_libraries(gf_gpu PUBLIC CUDA::cudart_static)
else()
  add_library(gf_gpu STATIC gpu/none.cpp)
  target_link_libraries(gf_gpu PRIVATE ghostflip_warnings)
endif()
target_include_directories(gf_gpu PUBLIC ${PROJECT_SOURCE_DIR})

# core and configuration
ghostflip_module(core SOURCES core/log.cpp core/module.cpp DEPS PkgConfig::PETSC MPI::MPI_CXX ${CMAKE_DL_LIBS})
ghostflip_module(config SOURCES config/config.cpp DEPS gf_core PkgConfig::TOMLPP)
# storage: no MPI, no PETSc DM
ghostflip_module(grid DEPS gf_core)
ghostflip_module(particles SOURCES particles/particles.cpp DEPS gf_core)
# ranks
add_subdirectory(${PROJECT_SOURCE_DIR}/decomposition ${PROJECT_BINARY_DIR}/decomposition)
# geometry and the stage contract
ghostflip_module(solids SOURCES solids/solids.cpp DEPS gf_decomposition gf_config)
ghostflip_module(stage SOURCES stage/stage.cpp DEPS gf_solids)
# the physics stages
ghostflip_module(transfer SOURCES transfer/transfer.cpp transfer/kernels.cpp DEPS gf_decomposition)
ghostflip_module(flip SOURCES flip/params.cpp flip/liquid.cpp flip/stages.cpp DEPS gf_stage gf_transfer gf_config)
ghostflip_module(pressure SOURCES pressure/pressure.cpp pressure/multigrid.cpp pressure/projection.cpp
                 pressure/volume.cpp
                 DEPS gf_stage gf_transfer gf_config)
ghostflip_module(sheets SOURCES sheets/sheets.cpp sheets/support.cpp sheets/moments.cpp DEPS gf_stage gf_config Eigen3::Eigen)
ghostflip_module(ghost_mass SOURCES ghost_mass/ghost_mass.cpp ghost_mass/density.cpp DEPS gf_stage)
ghostflip_module(surface SOURCES surface/params.cpp surface/factory.cpp DEPS gf_stage gf_config)
# the scene, the pipeline, output, the program
ghostflip_module(scene SOURCES scene/scene.cpp DEPS gf_flip gf_solids gf_stage gf_config)
ghostflip_module(sim SOURCES sim/registry.cpp sim/simulation.cpp
                 DEPS gf_scene gf_flip gf_pressure gf_sheets gf_ghost_mass gf_surface)
ghostflip_module(io SOURCES io/checkpoint.cpp io/files.cpp io/frame_writer.cpp io/mesh_writer.cpp io/output.cpp
                 io/view_state.cpp
                 DEPS gf_sim ${HDF5_C_LIBRARIES})
target_include_directories(gf_io PRIVATE ${HDF5_INCLUDE_DIRS})
target_compile_definitions(gf_io PRIVATE ${HDF5_DEFINITIONS})
# OpenVDB output (output.vdb), only where asked for: the library and its TBB
# are linked into nothing otherwise (cmake/GhostflipDependencies.cmake).
if(GHOSTFLIP_OPENVDB)
  target_sources(gf_io PRIVATE io/vdb_writer.cpp)
  target_link_libraries(gf_io PUBLIC OpenVDB::openvdb)
  target_compile_definitions(gf_io PRIVATE GHOSTFLIP_OPENVDB)
  target_compile_definitions(gf_scene PRIVATE GHOSTFLIP_OPENVDB)
endif()
ghostflip_module(app SOURCES app/app.cpp app/memory.cpp DEPS gf_io gf_sim gf_gpu)

# The VTK module (core/module.hpp, surface/factory.hpp): the surface stage
# and the mesh pieces, the code that calls VTK, as ghostflip_vtk.so beside
# the executable, which loads it only for a pipeline with the surface effect.
# It links VTK and the shared libraries below; every symbol of the project it
# uses resolves against the executable, which exports them (ENABLE_EXPORTS)
# and holds every object of the modules it calls into (whole archive), so
# that no module state exists twice.
add_library(gf_vtk OBJECT surface/surface.cpp io/vtk_piece.cpp)
set_target_properties(gf_vtk PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(gf_vtk PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(gf_vtk PRIVATE -fopenmp-simd)
target_link_libraries(gf_vtk PRIVATE ghostflip_warnings PkgConfig::PETSC MPI::MPI_CXX PkgConfig::TOMLPP Eigen3::Eigen
                                     ${VTK_MODULES})
add_library(ghostflip_vtk MODULE $<TARGET_OBJECTS:gf_vtk>)
target_link_libraries(ghostflip_vtk PRIVATE PkgConfig::PETSC MPI::MPI_CXX PkgConfig::TOMLPP ${VTK_MODULES})
set_target_properties(ghostflip_vtk PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

add_executable(ghostflip main.cpp)
target_link_libraries(ghostflip PRIVATE "-Wl,--whole-archive" gf_core gf_config gf_particles gf_decomposition gf_stage
                                        "-Wl,--no-whole-archive" gf_app ghostflip_warnings)
set_target_properties(ghostflip PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR} ENABLE_EXPORTS ON)
add_dependencies(ghostflip ghostflip_vtk)
# cmake --install BUILD [--prefix P]: P/bin/ghostflip and the module in
# P/lib/ghostflip/, where the executable also looks for it (core/module.cpp).
install(TARGETS ghostflip RUNTIME DESTINATION bin)
install(TARGETS ghostflip_vtk LIBRARY DESTINATION lib/ghostflip)

# Everything, for the tests: the VTK module's objects linked in.
add_library(ghostflip_all INTERFACE)
target_sources(ghostflip_all INTERFACE $<TARGET_OBJECTS:gf_vtk>)
target_link_libraries(ghostflip_all INTERFACE gf_app ${VTK_MODULES} Eigen3::Eigen)
