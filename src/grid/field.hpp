#pragma once
// Storage of one grid quantity over a rank's ghosted index box.
#include <algorithm>
#include <vector>

#include "src/core/vec3.hpp"
#include "src/grid/stagger.hpp"

namespace ghostflip::grid {

using core::Box3i;
using core::Index3;

/// Values of one quantity on the owned and ghost indices of one rank.
/// The layout matches a PETSc DMDA local vector (x fastest), so halo exchange
/// in decomposition/ works on data() without a copy. Not collective.
template <class T>
class BasicField {
 public:
  BasicField() = default;
  BasicField(Stagger stagger, Box3i ghosted, Box3i owned, T value = T{})
      : stagger_(stagger),
        ghosted_(ghosted),
        owned_(owned),
        nx_(ghosted.extent(0)),
        nxy_(static_cast<long long>(ghosted.extent(0)) * ghosted.extent(1)),
        data_(static_cast<size_t>(ghosted.volume()), value) {}

  Stagger stagger() const { return stagger_; }
  const Box3i& ghosted() const { return ghosted_; }
  const Box3i& owned() const { return owned_; }

  /// Linear index of global index (i, j, k), which must lie in ghosted().
  long long at(int i, int j, int k) const {
    return (i - ghosted_.lo[0]) + nx_ * (j - ghosted_.lo[1]) + nxy_ * (k - ghosted_.lo[2]);
  }
  T& operator()(int i, int j, int k) { return data_[at(i, j, k)]; }
  const T& operator()(int i, int j, int k) const { return data_[at(i, j, k)]; }
  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  size_t size() const { return data_.size(); }
  void fill(T v) { std::fill(data_.begin(), data_.end(), v); }
  /// Strides of the linear index along each axis.
  long long stride(int a) const { return a == 0 ? 1 : (a == 1 ? nx_ : nxy_); }

 private:
  Stagger stagger_ = Stagger::Cell;
  Box3i ghosted_{}, owned_{};
  long long nx_ = 0, nxy_ = 0;
  std::vector<T> data_;
};

using Field = BasicField<double>;

/// Loop over every index of a box, k outermost (matches the memory layout).
template <class F>
inline void for_each(const Box3i& b, F&& f) {
  for (int k = b.lo[2]; k < b.hi[2]; ++k)
    for (int j = b.lo[1]; j < b.hi[1]; ++j)
      for (int i = b.lo[0]; i < b.hi[0]; ++i) f(i, j, k);
}

}  // namespace ghostflip::grid
