#pragma once
// The neighbourhood sums of the sheet stage (Eq. 1-3 and Eq. 11).

namespace ghostflip::sheets {

/// Sums over a particle's neighbours j with w = W_smooth(p_j - p_i, h):
/// sum w, sum m_j w (the density, Eq. 11), and the first and second moments
/// of w (p_j - p_i) (Eq. 1-2), m2 as xx yy zz xy xz yz.
struct Moments {
  double ws = 0, rho = 0, m1[3] = {0, 0, 0}, m2[6] = {0, 0, 0, 0, 0, 0};
};

}  // namespace ghostflip::sheets
