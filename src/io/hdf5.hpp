#pragma once
// The HDF5 calls of the writers and of the checkpoint, in one place: error
// checks that throw, collective row and lattice writes (each rank its part),
// independent reads of any part, and scalar attributes. Only io/ includes
// this (it needs MPI through hdf5.h).
#include <hdf5.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "src/core/vec3.hpp"

namespace ghostflip::io::h5 {

using core::Box3i;
using core::Index3;

inline void check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("HDF5 call failed: " + what);
}
inline hid_t id(hid_t i, const std::string& what) {
  if (i < 0) throw std::runtime_error("HDF5 call failed: " + what);
  return i;
}

/// Collective write of a 1D or 2D (n x width) dataset, each rank writing rows
/// [offset, offset + count).
template <class T>
void write_rows(hid_t group, const char* name, hid_t type, const T* data, long long count, long long offset,
                long long total, int width, hid_t xfer) {
  hsize_t dims[2] = {static_cast<hsize_t>(total), static_cast<hsize_t>(width)};
  const int rank = width == 1 ? 1 : 2;
  hid_t fspace = id(H5Screate_simple(rank, dims, nullptr), "H5Screate_simple");
  hid_t dset = id(H5Dcreate2(group, name, type, fspace, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), name);
  hsize_t start[2] = {static_cast<hsize_t>(offset), 0},
          cnt[2] = {static_cast<hsize_t>(count), static_cast<hsize_t>(width)};
  hid_t mspace = id(H5Screate_simple(rank, cnt, nullptr), "H5Screate_simple");
  if (count > 0) {
    check(H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, cnt, nullptr), "select");
  } else {
    H5Sselect_none(fspace);
    H5Sselect_none(mspace);
  }
  check(H5Dwrite(dset, type, mspace, fspace, xfer, data), name);
  H5Sclose(mspace);
  H5Sclose(fspace);
  H5Dclose(dset);
}

/// Collective write of a rank's box o of an n[0] x n[1] x n[2] lattice as a
/// (nz, ny, nx) dataset.
template <class T>
void write_box(hid_t group, const char* name, hid_t type, const Index3& n, const Box3i& o, const std::vector<T>& owned,
               hid_t xfer) {
  hsize_t dims[3] = {hsize_t(n[2]), hsize_t(n[1]), hsize_t(n[0])};
  hsize_t start[3] = {hsize_t(o.lo[2]), hsize_t(o.lo[1]), hsize_t(o.lo[0])};
  hsize_t cnt[3] = {hsize_t(o.extent(2)), hsize_t(o.extent(1)), hsize_t(o.extent(0))};
  hid_t fspace = id(H5Screate_simple(3, dims, nullptr), "H5Screate_simple");
  hid_t dset = id(H5Dcreate2(group, name, type, fspace, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), name);
  hid_t mspace = id(H5Screate_simple(3, cnt, nullptr), "H5Screate_simple");
  if (o.volume() > 0) {
    check(H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, cnt, nullptr), "select");
  } else {
    H5Sselect_none(fspace);
    H5Sselect_none(mspace);
  }
  check(H5Dwrite(dset, type, mspace, fspace, xfer, owned.data()), name);
  H5Sclose(mspace);
  H5Sclose(fspace);
  H5Dclose(dset);
}

/// The dimensions of dataset `name` (empty when it does not exist).
inline std::vector<hsize_t> dims(hid_t group, const char* name) {
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0) return {};
  hid_t dset = id(H5Dopen2(group, name, H5P_DEFAULT), name);
  hid_t space = H5Dget_space(dset);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> d(rank > 0 ? static_cast<size_t>(rank) : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space, d.data(), nullptr);
  H5Sclose(space);
  H5Dclose(dset);
  return d;
}

/// Independent read of the hyperslab [start, start + count) of an n-D dataset
/// (n = rank) into data, laid out as count with the last axis fastest.
inline void read_slab(hid_t group, const char* name, hid_t type, void* data, int rank, const hsize_t* start,
                      const hsize_t* count) {
  hid_t dset = id(H5Dopen2(group, name, H5P_DEFAULT), name);
  hid_t fspace = H5Dget_space(dset);
  hid_t mspace = id(H5Screate_simple(rank, count, nullptr), "H5Screate_simple");
  hsize_t points = 1;
  for (int a = 0; a < rank; ++a) points *= count[a];
  herr_t e = 0;
  if (points > 0) {
    check(H5Sselect_hyperslab(fspace, H5S_SELECT_SET, start, nullptr, count, nullptr), "select");
    e = H5Dread(dset, type, mspace, fspace, H5P_DEFAULT, data);
  }
  H5Sclose(mspace);
  H5Sclose(fspace);
  H5Dclose(dset);
  check(e, std::string("reading ") + name);
}

/// Independent read of rows [offset, offset + count) of a 1D or 2D dataset
/// of `width` columns into data.
template <class T>
void read_rows(hid_t group, const char* name, hid_t type, T* data, long long count, long long offset, int width) {
  const hsize_t start[2] = {static_cast<hsize_t>(offset), 0},
                cnt[2] = {static_cast<hsize_t>(count), static_cast<hsize_t>(width)};
  read_slab(group, name, type, data, width == 1 ? 1 : 2, start, cnt);
}

/// Independent read of box b of a (nz, ny, nx) lattice dataset, x fastest.
inline void read_box(hid_t group, const char* name, const Box3i& b, double* data) {
  const hsize_t start[3] = {hsize_t(b.lo[2]), hsize_t(b.lo[1]), hsize_t(b.lo[0])};
  const hsize_t cnt[3] = {hsize_t(b.extent(2)), hsize_t(b.extent(1)), hsize_t(b.extent(0))};
  read_slab(group, name, H5T_NATIVE_DOUBLE, data, 3, start, cnt);
}

inline void write_attr(hid_t obj, const char* name, hid_t type, const void* v) {
  hid_t sp = H5Screate(H5S_SCALAR);
  hid_t a = id(H5Acreate2(obj, name, type, sp, H5P_DEFAULT, H5P_DEFAULT), name);
  H5Awrite(a, type, v);
  H5Aclose(a);
  H5Sclose(sp);
}
inline void write_attr_double(hid_t obj, const char* name, double v) {
  write_attr(obj, name, H5T_NATIVE_DOUBLE, &v);
}
inline void write_attr_int64(hid_t obj, const char* name, long long v) {
  const std::int64_t x = v;
  write_attr(obj, name, H5T_NATIVE_INT64, &x);
}
inline void write_attr_string(hid_t obj, const char* name, const std::string& v) {
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, v.size() + 1);
  write_attr(obj, name, t, v.c_str());
  H5Tclose(t);
}

inline bool has_attr(hid_t obj, const char* name) {
  return H5Aexists(obj, name) > 0;
}
inline void read_attr(hid_t obj, const char* name, hid_t type, void* v) {
  hid_t a = id(H5Aopen(obj, name, H5P_DEFAULT), std::string("attribute ") + name);
  const herr_t e = H5Aread(a, type, v);
  H5Aclose(a);
  check(e, std::string("reading attribute ") + name);
}
inline double read_attr_double(hid_t obj, const char* name) {
  double v = 0;
  read_attr(obj, name, H5T_NATIVE_DOUBLE, &v);
  return v;
}
inline long long read_attr_int64(hid_t obj, const char* name) {
  std::int64_t v = 0;
  read_attr(obj, name, H5T_NATIVE_INT64, &v);
  return v;
}
inline std::string read_attr_string(hid_t obj, const char* name) {
  hid_t a = id(H5Aopen(obj, name, H5P_DEFAULT), std::string("attribute ") + name);
  hid_t t = H5Aget_type(a);
  const size_t n = H5Tget_size(t);
  std::string s(n, '\0');
  const herr_t e = H5Aread(a, t, s.data());
  H5Tclose(t);
  H5Aclose(a);
  check(e, std::string("reading attribute ") + name);
  s.resize(s.find('\0') == std::string::npos ? s.size() : s.find('\0'));
  return s;
}

}  // namespace ghostflip::io::h5
