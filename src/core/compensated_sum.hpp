#pragma once
// Compensated (Neumaier) summation of doubles: the local part of a global sum
// whose round-off must stay at the level of one addition (mass, energy, the
// ghost-mass normalisation check), whatever the number of terms.
#include <cmath>

namespace ghostflip::core {

struct CompensatedSum {
  double sum = 0, carry = 0;
  void add(double v) {
    const double t = sum + v;
    carry += std::abs(sum) >= std::abs(v) ? (sum - t) + v : (v - t) + sum;
    sum = t;
  }
  double value() const { return sum + carry; }
};

}  // namespace ghostflip::core
