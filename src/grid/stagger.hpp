#pragma once
// MAC staggering as a type: a field lives at cell centres or on the faces
// normal to one axis, so u, v, w and p cannot be confused.
namespace ghostflip::grid {

enum class Stagger { Cell = 0, FaceX = 1, FaceY = 2, FaceZ = 3 };

/// The face stagger normal to axis a (0, 1, 2).
constexpr Stagger face_stagger(int a) {
  return static_cast<Stagger>(a + 1);
}
/// The axis a face stagger is normal to; -1 for cells.
constexpr int normal_axis(Stagger s) {
  return static_cast<int>(s) - 1;
}

/// Offset (in cells) of a sample point of this stagger from the cell corner:
/// cell centres are at (i+1/2)dx on every axis; an x-face at (i, j+1/2, k+1/2)dx.
constexpr double sample_offset(Stagger s, int axis) {
  return normal_axis(s) == axis ? 0.0 : 0.5;
}

}  // namespace ghostflip::grid
