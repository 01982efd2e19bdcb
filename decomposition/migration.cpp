// Particle migration: decide destinations, pack, exchange counts, exchange
// payloads, unpack; and the exchange of a cell field's first ghost layers,
// which uses the same neighbour messages. Assumption: between two migrations a particle moves less
// than one subdomain, so its new owner is this rank or a neighbour (the CFL
// limit, CFL <= halo width, guarantees it as long as every rank owns at least
// `halo` cells per axis, which the constructor checks).
#include <mpi.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "decomposition/native.hpp"
#include "src/core/log.hpp"

namespace ghostflip::decomposition {

namespace {
Traffic g_traffic;
/// An all-to-all's share: the bytes and messages to other ranks.
void count_alltoall(const std::vector<int>& counts, int self, size_t unit) {
  for (size_t r = 0; r < counts.size(); ++r)
    if (static_cast<int>(r) != self && counts[r] > 0) {
      ++g_traffic.messages;
      g_traffic.bytes += static_cast<long long>(counts[r]) * static_cast<long long>(unit);
    }
}
}  // namespace

Traffic traffic() {
  return g_traffic;
}

void count_reduction() {
  ++g_traffic.reductions;
}

void Decomposition::exchange(const std::vector<std::vector<char>>& send, std::vector<std::vector<char>>& recv) const {
  const int n = static_cast<int>(neighbours_.size());
  recv.assign(n, {});
  if (n == 0) return;
  std::vector<long long> scount(n), rcount(n);
  std::vector<MPI_Request> req(2 * static_cast<size_t>(n));
  for (int s = 0; s < n; ++s) {
    scount[s] = static_cast<long long>(send[s].size());
    MPI_Irecv(&rcount[s], 1, MPI_LONG_LONG, neighbours_[s], 101, native_->comm, &req[s]);
    if (s == 0) g_traffic.rounds += 2;  // counts, then payloads
    g_traffic.messages += 1 + (scount[s] > 0);
    g_traffic.bytes += static_cast<long long>(sizeof(long long)) + scount[s];
  }
  for (int s = 0; s < n; ++s) MPI_Isend(&scount[s], 1, MPI_LONG_LONG, neighbours_[s], 101, native_->comm, &req[n + s]);
  // Waiting for neighbours' particles (migration, halo particles): apart
  // from the field halos' gfHaloWait in -log_view.
  static const core::Event wait("gfParticleWait");
  wait.begin();
  MPI_Waitall(2 * n, req.data(), MPI_STATUSES_IGNORE);
  wait.end();
  int nreq = 0;
  for (int s = 0; s < n; ++s) {
    recv[s].resize(static_cast<size_t>(rcount[s]));
    if (rcount[s] > 0)
      MPI_Irecv(recv[s].data(), static_cast<int>(rcount[s]), MPI_BYTE, neighbours_[s], 102, native_->comm,
                &req[nreq++]);
  }
  for (int s = 0; s < n; ++s)
    if (scount[s] > 0)
      MPI_Isend(send[s].data(), static_cast<int>(scount[s]), MPI_BYTE, neighbours_[s], 102, native_->comm,
                &req[nreq++]);
  wait.begin();
  MPI_Waitall(nreq, req.data(), MPI_STATUSES_IGNORE);
  wait.end();
}

void Decomposition::fill_halo(Field& f, int width) const {
  exchange_layers(f, width, false);
}

void Decomposition::sum_halo(Field& f, int width) const {
  exchange_layers(f, width, true);
}

void Decomposition::fill_faces(Field& f, int width) const {
  exchange_layers(f, width, false, true);
}

struct HaloExchange::State {
  Field* f = nullptr;
  bool add = false;
  std::vector<Box3i> regions;  ///< per neighbour slot: where its message lands (empty: skipped)
  std::vector<std::vector<double>> send, recv;
  std::vector<MPI_Request> req;
};

HaloExchange::HaloExchange() = default;
HaloExchange::HaloExchange(HaloExchange&&) noexcept = default;
HaloExchange& HaloExchange::operator=(HaloExchange&& o) noexcept {
  if (this != &o) {
    finish();
    state_ = std::move(o.state_);
  }
  return *this;
}
HaloExchange::~HaloExchange() {
  finish();
}

void HaloExchange::progress() {
  if (!state_) return;
  int done = 0;
  MPI_Testall(static_cast<int>(state_->req.size()), state_->req.data(), &done, MPI_STATUSES_IGNORE);
}

void HaloExchange::finish() {
  if (!state_) return;
  State& st = *state_;
  {
    static const core::Event wait("gfHaloWait");
    core::Phase phase(wait);
    MPI_Waitall(static_cast<int>(st.req.size()), st.req.data(), MPI_STATUSES_IGNORE);
  }
  Field& f = *st.f;
  for (size_t s = 0; s < st.regions.size(); ++s) {
    const std::vector<double>& in = st.recv[s];
    if (in.empty()) continue;
    size_t m = 0;
    if (st.add)
      grid::for_each(st.regions[s], [&](int i, int j, int k) { f(i, j, k) += in[m++]; });
    else
      grid::for_each(st.regions[s], [&](int i, int j, int k) { f(i, j, k) = in[m++]; });
  }
  state_.reset();
}

void Decomposition::exchange_layers(Field& f, int width, bool add, bool faces_only) const {
  begin_layers(f, width, add, faces_only).finish();
}

HaloExchange Decomposition::begin_fill_halo(Field& f, int width) const {
  return begin_layers(f, width, false, false);
}

HaloExchange Decomposition::begin_fill_faces(Field& f, int width) const {
  return begin_layers(f, width, false, true);
}

HaloExchange Decomposition::begin_sum_halo(Field& f, int width) const {
  return begin_layers(f, width, true, false);
}

HaloExchange Decomposition::begin_layers(Field& f, int width, bool add, bool faces_only) const {
  HaloExchange ex;
  if (size_ == 1) return ex;
  ++(faces_only ? g_traffic.face_rounds : g_traffic.rounds);
  const Box3i own = f.owned();
  // Any stagger: a face grid's owned box is its cells' along the other axes
  // and starts where they start along its own, so neighbours meet on the same
  // planes. The owned layers next to neighbour d, or the ghost layers toward
  // it; the neighbour's own box has the same extent along the axes where d is
  // 0 (a tensor-product process grid), so both ends agree on every size.
  auto region = [&](const Index3& d, bool ghost) {
    Box3i b = own;
    for (int a = 0; a < 3; ++a) {
      if (d[a] < 0) {
        b.lo[a] = ghost ? own.lo[a] - width : own.lo[a];
        b.hi[a] = ghost ? own.lo[a] : own.lo[a] + width;
      } else if (d[a] > 0) {
        b.lo[a] = ghost ? own.hi[a] : own.hi[a] - width;
        b.hi[a] = ghost ? own.hi[a] + width : own.hi[a];
      }
    }
    return b;
  };
  const int n = static_cast<int>(neighbours_.size());
  // The ghost layers toward every neighbour must lie in the field's box.
  const Box3i& held = f.ghosted();
  bool fits = width >= 1;
  for (int s = 0; s < n && fits; ++s) {
    const Box3i g = region(neighbour_dirs_[s], true);
    for (int a = 0; a < 3; ++a) fits = fits && g.lo[a] >= held.lo[a] && g.hi[a] <= held.hi[a];
  }
  if (!fits) throw std::invalid_argument("halo layers: 1 <= width <= the field's ghost layers expected");
  ex.state_ = std::make_unique<HaloExchange::State>();
  HaloExchange::State& st = *ex.state_;
  st.f = &f;
  st.add = add;
  st.regions.resize(n);
  st.send.resize(n);
  st.recv.resize(n);
  st.req.assign(2 * static_cast<size_t>(n), MPI_REQUEST_NULL);
  // A face neighbour differs from this rank along one axis only (the
  // relation is symmetric, so both ends skip the same pairs).
  auto skipped = [&](int s) {
    const Index3& d = neighbour_dirs_[s];
    return faces_only && (d[0] != 0) + (d[1] != 0) + (d[2] != 0) > 1;
  };
  for (int s = 0; s < n; ++s) {
    if (skipped(s)) continue;
    // fill: my owned layers to the neighbour's ghosts; add: my ghosts to its owned layers.
    st.regions[s] = region(neighbour_dirs_[s], !add);
    st.recv[s].resize(static_cast<size_t>(st.regions[s].volume()));
    MPI_Irecv(st.recv[s].data(), static_cast<int>(st.recv[s].size()), MPI_DOUBLE, neighbours_[s], 103, native_->comm,
              &st.req[s]);
  }
  for (int s = 0; s < n; ++s) {
    if (skipped(s)) continue;
    const Box3i sb = region(neighbour_dirs_[s], add);
    auto& buf = st.send[s];
    buf.reserve(static_cast<size_t>(sb.volume()));
    grid::for_each(sb, [&](int i, int j, int k) { buf.push_back(f(i, j, k)); });
    ++g_traffic.messages;
    g_traffic.bytes += static_cast<long long>(buf.size() * sizeof(double));
    MPI_Isend(buf.data(), static_cast<int>(buf.size()), MPI_DOUBLE, neighbours_[s], 103, native_->comm, &st.req[n + s]);
  }
  if (!overlap_) ex.finish();
  return ex;
}

void Decomposition::migrate(Particles& p) const {
  // One rank owns every cell: nothing can leave it, and the owner of each
  // particle's cell need not be looked up.
  if (size_ == 1) return;
  const size_t rec = p.packed_bytes();
  const int n = static_cast<int>(neighbours_.size());
  std::vector<std::vector<char>> send(n);
  std::vector<char> keep(p.size(), 1);
  long long moved = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const int dest = owner_of_cell(cell_of(p.position[i]));
    if (dest == rank_) continue;
    const auto it = std::find(neighbours_.begin(), neighbours_.end(), dest);
    if (it == neighbours_.end())
      throw std::runtime_error("migration: particle " + std::to_string(p.id[i]) + " on rank " + std::to_string(rank_) +
                               " moved past the neighbouring subdomains to rank " + std::to_string(dest) +
                               " (time step too large for the decomposition)");
    auto& buf = send[it - neighbours_.begin()];
    const size_t off = buf.size();
    buf.resize(off + rec);
    p.pack(i, buf.data() + off);
    keep[i] = 0;
    ++moved;
  }
  if (max(moved) == 0) return;
  std::vector<std::vector<char>> recv;
  exchange(send, recv);
  p.compact(keep);
  size_t incoming = 0;
  for (const auto& b : recv) incoming += b.size() / rec;
  // Grow with 5% slack: exact reserves would reallocate every substep, and
  // doubling would leave up to half of every array unused.
  const size_t needed = p.size() + incoming;
  if (needed > p.position.capacity()) p.reserve(needed + needed / 20);
  for (const auto& b : recv)
    for (size_t off = 0; off < b.size(); off += rec) p.unpack_append(b.data() + off);
}

void Decomposition::redistribute(Particles& p) const {
  send_to_owners(p, false);
}

void Decomposition::migrate_far(Particles& p) const {
  // Only the movers are packed: a new split moves a fraction of the
  // particles, and a copy of all of them would raise the job's memory peak
  // at every rebalance.
  send_to_owners(p, true);
}

void Decomposition::send_to_owners(Particles& p, bool movers_only) const {
  const size_t rec = p.packed_bytes();
  std::vector<int> dest(p.size()), scount(size_, 0), rcount(size_, 0), sdispl(size_ + 1, 0), rdispl(size_ + 1, 0);
  std::vector<char> keep(p.size(), 0);  // movers_only: stays here, in place
  for (size_t i = 0; i < p.size(); ++i) {
    dest[i] = owner_of_cell(cell_of(p.position[i]));
    if (movers_only && dest[i] == rank_)
      keep[i] = 1;
    else
      ++scount[dest[i]];
  }
  MPI_Alltoall(scount.data(), 1, MPI_INT, rcount.data(), 1, MPI_INT, native_->comm);
  count_alltoall(scount, rank_, rec);
  for (int r = 0; r < size_; ++r) {
    sdispl[r + 1] = sdispl[r] + scount[r];
    rdispl[r + 1] = rdispl[r] + rcount[r];
  }
  // Counts in whole records (one MPI type of rec bytes): a byte count would
  // overflow int at 2^31 bytes, some 20 M particles of one rank.
  MPI_Datatype record;
  MPI_Type_contiguous(static_cast<int>(rec), MPI_BYTE, &record);
  MPI_Type_commit(&record);
  std::vector<char> send(rec * static_cast<size_t>(sdispl[size_])), recv(rec * static_cast<size_t>(rdispl[size_]));
  std::vector<int> fill(sdispl.begin(), sdispl.end() - 1);
  for (size_t i = 0; i < p.size(); ++i)
    if (!keep[i]) p.pack(i, send.data() + rec * static_cast<size_t>(fill[dest[i]]++));
  MPI_Alltoallv(send.data(), scount.data(), sdispl.data(), record, recv.data(), rcount.data(), rdispl.data(), record,
                native_->comm);
  MPI_Type_free(&record);
  std::vector<char>().swap(send);
  p.compact(keep);
  p.reserve(p.size() + static_cast<size_t>(rdispl[size_]));
  for (size_t off = 0; off < recv.size(); off += rec) p.unpack_append(recv.data() + off);
}

void Decomposition::remap(const Decomposition& from, const Field& f, Field& to) const {
  const Stagger s = f.stagger();
  auto meet = [](Box3i a, const Box3i& b) {
    for (int k = 0; k < 3; ++k) {
      a.lo[k] = std::max(a.lo[k], b.lo[k]);
      a.hi[k] = std::max(a.lo[k], std::min(a.hi[k], b.hi[k]));
    }
    return a;
  };
  std::vector<int> scount(size_), rcount(size_), sdispl(size_ + 1, 0), rdispl(size_ + 1, 0);
  for (int r = 0; r < size_; ++r) {
    scount[r] = static_cast<int>(meet(f.owned(), owned_by(r, s)).volume());
    rcount[r] = static_cast<int>(meet(from.owned_by(r, s), to.owned()).volume());
    sdispl[r + 1] = sdispl[r] + scount[r];
    rdispl[r + 1] = rdispl[r] + rcount[r];
  }
  count_alltoall(scount, rank_, sizeof(double));
  std::vector<double> send(static_cast<size_t>(sdispl[size_])), recv(static_cast<size_t>(rdispl[size_]));
  for (int r = 0; r < size_; ++r) {
    size_t m = static_cast<size_t>(sdispl[r]);
    grid::for_each(meet(f.owned(), owned_by(r, s)), [&](int i, int j, int k) { send[m++] = f(i, j, k); });
  }
  MPI_Alltoallv(send.data(), scount.data(), sdispl.data(), MPI_DOUBLE, recv.data(), rcount.data(), rdispl.data(),
                MPI_DOUBLE, native_->comm);
  for (int r = 0; r < size_; ++r) {
    size_t m = static_cast<size_t>(rdispl[r]);
    grid::for_each(meet(from.owned_by(r, s), to.owned()), [&](int i, int j, int k) { to(i, j, k) = recv[m++]; });
  }
  fill_halo(to);
}

}  // namespace ghostflip::decomposition
