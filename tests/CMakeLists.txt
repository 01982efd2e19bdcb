# GTest, the Python interpreter and its modules: cmake/GhostflipDependencies.cmake.

add_library(ghostflip_test_main OBJECT common/mpi_main.cpp)
target_link_libraries(ghostflip_test_main PUBLIC GTest::gtest ghostflip_all)

# Open MPI refuses root without these, and 4 ranks on 2 cores need oversubscription.
set(GHOSTFLIP_TEST_ENV "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1;OMPI_MCA_btl_vader_single_copy_mechanism=none")
set(GHOSTFLIP_MPIEXEC ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG})

# ghostflip_mpi_test(NAME SOURCE LABEL RANKS...): one executable, one test per rank count (NAME_np_N).
function(ghostflip_mpi_test name source label)
  add_executable(${name} ${source} $<TARGET_OBJECTS:ghostflip_test_main>)
  target_link_libraries(${name} PRIVATE GTest::gtest ghostflip_all ghostflip_warnings)
  foreach(n ${ARGN})
    add_test(NAME ${name}_np_${n} COMMAND ${GHOSTFLIP_MPIEXEC} ${n} $<TARGET_FILE:${name}>)
    set_tests_properties(${name}_np_${n} PROPERTIES PROCESSORS ${n} LABELS "${label}" ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
  endforeach()
endfunction()

ghostflip_mpi_test(test_scene scene/test_scene.cpp unit 1)
ghostflip_mpi_test(test_decomposition decomposition/test_decomposition.cpp mpi 1 2 4)
ghostflip_mpi_test(test_transfer transfer/test_transfer.cpp mpi 1 2 4)
ghostflip_mpi_test(test_pressure pressure/test_pressure.cpp mpi 1 2 4)
ghostflip_mpi_test(test_volume pressure/test_volume.cpp mpi 1 2 4)
ghostflip_mpi_test(test_invariants sim/test_invariants.cpp regression 1 2 4)
ghostflip_mpi_test(test_pipeline sim/test_pipeline.cpp unit 1 2)
ghostflip_mpi_test(test_time_step sim/test_time_step.cpp regression 1 2)
ghostflip_mpi_test(test_sheets sheets/test_sheets.cpp mpi 1 2 4)
ghostflip_mpi_test(test_ghost_mass sheets/test_ghost_mass.cpp mpi 1 2 4)
ghostflip_mpi_test(test_surface surface/test_surface.cpp mpi 1 2 4)

# Whole-program tests through the ghostflip binary and an independent reader.
set(GF_PY ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/scripts)
set(GF_RUN_ARGS --ghostflip $<TARGET_FILE:ghostflip> --mpiexec ${MPIEXEC_EXECUTABLE} --scenes ${PROJECT_SOURCE_DIR}/scenes --work ${CMAKE_CURRENT_BINARY_DIR}/work)

add_test(NAME bad_scenes COMMAND ${GF_PY}/bad_scenes.py ${GF_RUN_ARGS})
set_tests_properties(bad_scenes PROPERTIES LABELS "unit" ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 300)
# VTK only in the VTK module, loaded for the surface effect alone.
add_test(NAME vtk_module COMMAND ${GF_PY}/vtk_module.py ${GF_RUN_ARGS})
set_tests_properties(vtk_module PROPERTIES LABELS "unit" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 300)

add_test(NAME hard_cases COMMAND ${GF_PY}/hard_cases.py ${GF_RUN_ARGS})
set_tests_properties(hard_cases PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 900)

add_test(NAME restart COMMAND ${GF_PY}/restart.py ${GF_RUN_ARGS})
add_test(NAME rebalance COMMAND ${GF_PY}/rebalance.py ${GF_RUN_ARGS})
set_tests_properties(rebalance PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME slurm_job COMMAND ${GF_PY}/slurm.py ${GF_RUN_ARGS})
# 77: Slurm cannot start here (not root, packages missing); the test says why.
set_tests_properties(slurm_job PROPERTIES LABELS "regression" PROCESSORS 2 SKIP_RETURN_CODE 77
                     ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 900)
set_tests_properties(restart PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)

add_test(NAME diverged_solve_exit_3 COMMAND ${GF_PY}/diverged.py ${GF_RUN_ARGS})
set_tests_properties(diverged_solve_exit_3 PROPERTIES LABELS "regression" ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 300)

add_test(NAME pressure_pc_types COMMAND ${GF_PY}/pc_types.py ${GF_RUN_ARGS})
set_tests_properties(pressure_pc_types PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)

add_test(NAME hydrostatic COMMAND ${GF_PY}/hydrostatic.py ${GF_RUN_ARGS})
set_tests_properties(hydrostatic PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 900)

foreach(n 1 2 4)
  add_test(NAME dam_break_run_np_${n} COMMAND ${GF_PY}/dam_break_run.py ${GF_RUN_ARGS} --ranks ${n})
  set_tests_properties(dam_break_run_np_${n} PROPERTIES LABELS "regression" PROCESSORS ${n} FIXTURES_SETUP dam_break_np_${n}
                       ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
endforeach()
add_test(NAME dam_break_ranks_agree COMMAND ${GF_PY}/compare_ranks.py ${GF_RUN_ARGS})
set_tests_properties(dam_break_ranks_agree PROPERTIES LABELS "regression" FIXTURES_REQUIRED "dam_break_np_1;dam_break_np_2;dam_break_np_4")
add_test(NAME frame_reader COMMAND ${GF_PY}/read_frame.py ${GF_RUN_ARGS})
add_test(NAME sloshing COMMAND ${GF_PY}/sloshing.py ${GF_RUN_ARGS})
set_tests_properties(sloshing PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME martin_moyce COMMAND ${GF_PY}/martin_moyce.py ${GF_RUN_ARGS})
set_tests_properties(martin_moyce PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME effects_cost COMMAND ${GF_PY}/effects_cost.py ${GF_RUN_ARGS})
set_tests_properties(effects_cost PROPERTIES LABELS "regression" ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME surface_ranks_agree COMMAND ${GF_PY}/surface_ranks.py ${GF_RUN_ARGS})
set_tests_properties(surface_ranks_agree PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME paper_profiles COMMAND ${GF_PY}/paper_profiles.py ${GF_RUN_ARGS})
set_tests_properties(paper_profiles PROPERTIES LABELS "regression" ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
add_test(NAME scenes_smoke COMMAND ${GF_PY}/scenes_smoke.py ${GF_RUN_ARGS})
set_tests_properties(scenes_smoke PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 900)
set_tests_properties(frame_reader PROPERTIES LABELS "io" FIXTURES_REQUIRED "dam_break_np_2")
# scripts/view and the run's ParaView state: a 2-rank run, pvbatch renders.
add_test(NAME view COMMAND ${GF_PY}/view.py ${GF_RUN_ARGS})
set_tests_properties(view PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)

# The code's own rules: formatting and the layers of docs/architecture.md.
add_test(NAME clang_format COMMAND ${GF_PY}/format.py ${GF_RUN_ARGS})
add_test(NAME layers COMMAND ${GF_PY}/layers.py ${GF_RUN_ARGS})
set_tests_properties(clang_format layers PROPERTIES LABELS "unit" TIMEOUT 300)
add_test(NAME water_behaves COMMAND ${GF_PY}/water_behaves.py ${GF_RUN_ARGS})
set_tests_properties(water_behaves PROPERTIES LABELS "regression" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 900)

# The OpenVDB frames, where the build has them (GHOSTFLIP_OPENVDB; scripts/test turns it on).
if(GHOSTFLIP_OPENVDB)
  add_executable(vdb_probe io/vdb_probe.cpp)
  target_link_libraries(vdb_probe PRIVATE OpenVDB::openvdb ghostflip_warnings)
  add_test(NAME vdb_output COMMAND ${GF_PY}/vdb_output.py ${GF_RUN_ARGS} --probe $<TARGET_FILE:vdb_probe>)
  set_tests_properties(vdb_output PROPERTIES LABELS "io" PROCESSORS 2 ENVIRONMENT "${GHOSTFLIP_TEST_ENV}" TIMEOUT 600)
endif()

# The CUDA kernels against their CPU references (docs/gpu.md): a program
# with no MPI or PETSc, the CUDA runtime and the C++ library linked in, to
# carry to a GPU machine; here (no device) it exits 77 and ctest shows it as
# skipped, with the reason.
add_executable(gpu_kernels gpu/gpu_kernels.cpp ${PROJECT_SOURCE_DIR}/src/transfer/kernels.cpp
                           ${PROJECT_SOURCE_DIR}/src/particles/particles.cpp
                           ${PROJECT_SOURCE_DIR}/src/ghost_mass/density.cpp ${PROJECT_SOURCE_DIR}/src/sheets/moments.cpp)
target_include_directories(gpu_kernels PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(gpu_kernels PRIVATE -Wall -Wextra -Wshadow -fopenmp-simd)
target_link_libraries(gpu_kernels PRIVATE gf_gpu Eigen3::Eigen)
# The C++ library linked in; libgcc_s stays shared (every Linux has it, and
# its static unwinder would ask for glibc 2.35): the program needs glibc 2.34.
target_link_options(gpu_kernels PRIVATE -static-libstdc++)
add_test(NAME gpu_kernels COMMAND gpu_kernels --sizes 1 --repeat 3)
set_tests_properties(gpu_kernels PROPERTIES LABELS "unit" SKIP_RETURN_CODE 77 TIMEOUT 300)
# The same program without a device: the P2G bounds against the CPU's
# deposit in reverse particle order.
add_test(NAME gpu_kernels_bounds COMMAND gpu_kernels --cpu-only --sizes 1)
set_tests_properties(gpu_kernels_bounds PROPERTIES LABELS "unit" TIMEOUT 300)
