// GoogleTest main for MPI tests: PETSc (and MPI) are initialised once; only
// rank 0 prints results, and a failure on any rank fails the process. An
// option set (on the command line or by a test) that no code read is a
// failure too: it is a misspelled or dead option, as PETSc's -options_left
// reports.
#include <gtest/gtest.h>
#include <petscsys.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  PetscInitialize(&argc, &argv, nullptr, nullptr);
  int rank = 0;
  MPI_Comm_rank(PETSC_COMM_WORLD, &rank);
  if (rank != 0) {
    auto& listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
  }
  int failed = RUN_ALL_TESTS();
  PetscInt unused = 0;
  PetscOptionsAllUsed(nullptr, &unused);
  if (unused > 0) {
    if (rank == 0) std::fprintf(stderr, "%d option(s) set but never used:\n", static_cast<int>(unused));
    PetscOptionsLeft(nullptr);
    failed = 1;
  }
  int any = 0;
  MPI_Allreduce(&failed, &any, 1, MPI_INT, MPI_MAX, PETSC_COMM_WORLD);
  PetscFinalize();
  return any;
}
