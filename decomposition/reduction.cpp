#include <mpi.h>

#include <algorithm>
#include <stdexcept>

#include "decomposition/native.hpp"

namespace ghostflip::decomposition {

double Decomposition::sum(double v) const {
  double r = 0;
  count_reduction();
  MPI_Allreduce(&v, &r, 1, MPI_DOUBLE, MPI_SUM, native_->comm);
  return r;
}
void Decomposition::sum(double* v, int n) const {
  count_reduction();
  MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_DOUBLE, MPI_SUM, native_->comm);
}
double Decomposition::max(double v) const {
  double r = 0;
  count_reduction();
  MPI_Allreduce(&v, &r, 1, MPI_DOUBLE, MPI_MAX, native_->comm);
  return r;
}
double Decomposition::min(double v) const {
  double r = 0;
  count_reduction();
  MPI_Allreduce(&v, &r, 1, MPI_DOUBLE, MPI_MIN, native_->comm);
  return r;
}
long long Decomposition::sum(long long v) const {
  long long r = 0;
  count_reduction();
  MPI_Allreduce(&v, &r, 1, MPI_LONG_LONG, MPI_SUM, native_->comm);
  return r;
}
long long Decomposition::max(long long v) const {
  long long r = 0;
  count_reduction();
  MPI_Allreduce(&v, &r, 1, MPI_LONG_LONG, MPI_MAX, native_->comm);
  return r;
}
long long Decomposition::exscan(long long v) const {
  long long r = 0;
  count_reduction();
  MPI_Exscan(&v, &r, 1, MPI_LONG_LONG, MPI_SUM, native_->comm);
  if (rank_ == 0) r = 0;  // MPI_Exscan leaves rank 0's result undefined
  return r;
}
void Decomposition::sum(long long* v, int n) const {
  count_reduction();
  MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_LONG_LONG, MPI_SUM, native_->comm);
}
std::vector<char> Decomposition::allgather(const std::vector<char>& mine) const {
  int n = static_cast<int>(mine.size());
  std::vector<int> counts(size_);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, native_->comm);
  return allgather(mine, counts);
}
std::vector<char> Decomposition::allgather(const std::vector<char>& mine, const std::vector<int>& counts) const {
  if (static_cast<int>(counts.size()) != size_ || counts[static_cast<size_t>(rank_)] != static_cast<int>(mine.size()))
    throw std::logic_error("allgather: the counts do not match the ranks or this rank's bytes");
  std::vector<int> displs(size_ + 1, 0);
  for (int r = 0; r < size_; ++r) displs[r + 1] = displs[r] + counts[r];
  std::vector<char> all(static_cast<size_t>(displs[size_]));
  MPI_Allgatherv(mine.data(), counts[static_cast<size_t>(rank_)], MPI_BYTE, all.data(), counts.data(), displs.data(),
                 MPI_BYTE, native_->comm);
  return all;
}
std::vector<char> Decomposition::gather_to_root(const std::vector<char>& mine) const {
  constexpr long long kChunk = 1LL << 30;
  long long n = static_cast<long long>(mine.size());
  std::vector<long long> counts(rank_ == 0 ? size_ : 0);
  MPI_Gather(&n, 1, MPI_LONG_LONG, counts.data(), 1, MPI_LONG_LONG, 0, native_->comm);
  if (rank_ != 0) {
    for (long long at = 0; at < n; at += kChunk)
      MPI_Send(mine.data() + at, static_cast<int>(std::min(kChunk, n - at)), MPI_BYTE, 0, 0, native_->comm);
    return {};
  }
  long long total = 0;
  for (long long c : counts) total += c;
  std::vector<char> all(static_cast<size_t>(total));
  std::copy(mine.begin(), mine.end(), all.begin());
  long long offset = n;
  for (int r = 1; r < size_; offset += counts[r++])
    for (long long at = 0; at < counts[r]; at += kChunk)
      MPI_Recv(all.data() + offset + at, static_cast<int>(std::min(kChunk, counts[r] - at)), MPI_BYTE, r, 0,
               native_->comm, MPI_STATUS_IGNORE);
  return all;
}
int Decomposition::broadcast(int v) const {
  MPI_Bcast(&v, 1, MPI_INT, 0, native_->comm);
  return v;
}
void Decomposition::barrier() const {
  MPI_Barrier(native_->comm);
}

}  // namespace ghostflip::decomposition
