"""The OpenVDB frames (output.vdb = true), read back with OpenVDB's own
readers: the C++ library (tests/io/vdb_probe.cpp) for the points grid and
python3-openvdb for the level set. The sphere drop with the paper's method
and the surface on 2 ranks, checked against the run's HDF5 frames (h5py) and
stats.csv: every particle by id, the narrow band's voxels one for one, and
the level set's zero crossing on the surface mesh's vertices."""
import heapq
import math
import os
import subprocess

import h5py
import numpy as np
import pyopenvdb as vdb
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
from vtkmodules.util.numpy_support import vtk_to_numpy

import gftest

args = gftest.parse_args(lambda p: p.add_argument("--probe", required=True))
work = os.path.join(args.work, "vdb_output")
c = gftest.Checks()
F32 = 2.0 ** -24  # float32's unit roundoff: the points grid and the level set are float32


def godunov(m, h):
    """The first-order upwind Eikonal update from the nearest known
    neighbour per axis (sorted m), and the float32 rounding bound of the
    writer's evaluation of it (the inputs are float32 already). Counting
    roundings of u: the square root's argument q gathers at most 6
    (three-term) or 4 (two-term) relative to the size of its terms, which the
    root divides by 2 sqrt(q); the sums, the root and the division add one
    each; h itself is rounded once (2 u h covers it through any branch)."""
    d, tol = m[0] + h, F32 * (m[0] + h)
    if d > m[1]:
        q = 2 * h ** 2 - (m[0] - m[1]) ** 2
        d = 0.5 * (m[0] + m[1] + math.sqrt(q))
        tol = 0.5 * F32 * (4 * (2 * h ** 2 + (m[0] - m[1]) ** 2) / (2 * math.sqrt(q)) + 2 * (m[0] + m[1] + math.sqrt(q)))
        if d > m[2]:
            s3 = m[0] + m[1] + m[2]
            q = max(s3 * s3 - 3 * (m[0] ** 2 + m[1] ** 2 + m[2] ** 2 - h ** 2), 1e-300)
            d = (s3 + math.sqrt(q)) / 3
            tol = F32 * (6 * (s3 * s3 + 3 * (m[0] ** 2 + m[1] ** 2 + m[2] ** 2 + h ** 2)) / (2 * math.sqrt(q))
                         + 3 * (s3 + math.sqrt(q))) / 3
    return d, tol + 2 * F32 * h


def probe(path):
    """vdb_probe's lines and the points it dumped, as a numpy record array."""
    dump = path + ".points"
    r = subprocess.run([args.probe, path, dump], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"vdb_probe {path} failed: {r.stderr}")
    grids, attributes, meta, count = {}, {}, {}, None
    for line in r.stdout.splitlines():
        w = line.split()
        if w[0] == "grid":
            grids[w[1]] = {"type": w[2], "class": " ".join(w[3:-2]), "voxel": float(w[-2]), "active": int(w[-1])}
        elif w[0] == "points":
            count = int(w[1])
        elif w[0] == "attribute":
            attributes[w[1]] = w[2]
        elif w[0] == "meta":
            meta[w[1]] = w[2]
    rec = np.dtype([("id", "<i8"), ("P", "<f4", 3), ("v", "<f4", 3), ("mass", "<f4"), ("ghost_mass", "<f4"),
                    ("thin", "<f4")])
    pts = np.fromfile(dump, dtype=rec)
    os.unlink(dump)
    return grids, attributes, meta, count, pts


# --- the paper's method with the surface, 2 ranks
out = gftest.fresh_dir(os.path.join(work, "sphere_drop"))
r = gftest.run(args, 2, os.path.join(args.scenes, "sphere_drop.toml"),
               ["domain.cells=[24,24,24]", "time.end=0.3", "output.vdb=true", "surface.write_level_set=true",
                'effects=["thin_sheets","ghost_mass","surface"]', f"output.folder={out}"])
rows = gftest.read_stats(out)
dx = 1.0 / 24
c.check(len(rows) == 10, f"10 frames written ({len(rows)})")
manifest = open(os.path.join(out, "ghostflip-manifest.txt")).read().split()
c.check(not [f for f in os.listdir(out) if f.endswith(".tmp")], "no temporary file left")
for row in rows:
    f = int(row["frame"])
    name = "frame_%05d.vdb" % f
    path = os.path.join(out, name)
    c.check(os.path.exists(path) and name in manifest, f"frame {f}: {name} written and in the manifest")
    grids, attributes, meta, count, pts = probe(path)
    c.check(set(grids) == {"points", "surface"}, f"frame {f}: grids {sorted(grids)} are points and surface")
    c.check("ptdataidx" in grids["points"]["type"] and grids["points"]["voxel"] == dx,
            f"frame {f}: a points grid, voxel size dx = {dx:.6g} ({grids['points']})")
    c.check(grids["surface"]["class"] == "level set" and grids["surface"]["type"] == "Tree_float_5_4_3",
            f"frame {f}: surface is a float level set ({grids['surface']})")
    c.check(count == int(row["particles"]) == len(pts), f"frame {f}: {count} points, stats.csv {row['particles']}")
    c.check({"P", "v", "mass", "id", "ghost_mass", "thin"} <= set(attributes),
            f"frame {f}: attributes {sorted(attributes)}")
    c.check(meta.get("frame") == str(f) and abs(float(meta.get("time", "nan")) - float(row["time"])) <= 1e-8,
            f"frame {f}: file metadata frame and time ({meta})")
    with h5py.File(os.path.join(out, "frame_%05d.h5" % f), "r") as h:
        ids = h["particles/id"][:]
        order = np.argsort(ids)
        x, v, m = h["particles/position"][:][order], h["particles/velocity"][:][order], h["particles/mass"][:][order]
        gm, thin = h["particles/ghost_mass"][:][order], h["particles/thin"][:][order]
        phi = h["surface/phi"][:]
        h_ls = float(h["surface"].attrs["spacing"])
    pts = pts[np.argsort(pts["id"])]
    c.check(np.array_equal(pts["id"], np.sort(ids)), f"frame {f}: the same particle ids")
    # Position: rounded to float32 by the writer (u|x|), its voxel-relative
    # offset stored as float32 (u dx/2), the probe's world float32 (u|x|).
    tol_x = F32 * (2 * np.abs(x) + dx / 2) * (1 + 1e-6)
    c.check(bool(np.all(np.abs(pts["P"] - x) <= tol_x)),
            f"frame {f}: positions within float32 rounding (max {np.max(np.abs(pts['P'] - x)):.2e} m)")
    c.check(np.array_equal(pts["v"], v.astype(np.float32)), f"frame {f}: velocities are the float32 of the frame's")
    c.check(np.array_equal(pts["mass"], m.astype(np.float32)) and np.array_equal(pts["ghost_mass"], gm.astype(np.float32)),
            f"frame {f}: mass and ghost mass are the float32 of the frame's")
    c.check(np.array_equal(pts["thin"], (thin != 0).astype(np.float32)),
            f"frame {f}: thin flags ({int(np.sum(pts['thin']))} thin)")

    # The level set, by python3-openvdb, against the frame's /surface/phi.
    g = vdb.read(path, "surface")
    band = np.float32(vdb.LEVEL_SET_HALF_WIDTH * h_ls)
    c.check(g.gridClass == vdb.GridClass.LEVEL_SET and g.transform.voxelSize()[0] == h_ls
            and g.background == band, f"frame {f}: level set class, voxel {h_ls:.6g} m, background {band:.4g} m")
    dense = np.zeros(phi.shape[::-1], dtype=np.float32)  # (x, y, z), as copyToArray fills it
    g.copyToArray(dense, ijk=(0, 0, 0))
    dense = dense.transpose(2, 1, 0)  # (z, y, x) as the HDF5 lattice
    active = np.zeros(phi.shape, dtype=bool)
    for item in g.citerOnValues():
        lo, hi = item["min"], item["max"]
        active[lo[2]:hi[2] + 1, lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] = True
    neg = phi < 0
    iface = np.zeros_like(neg)  # a face neighbour of the other sign
    for ax in range(3):
        n = neg.shape[ax]
        d = np.take(neg, range(1, n), axis=ax) != np.take(neg, range(0, n - 1), axis=ax)
        lo_, hi_ = [slice(None)] * 3, [slice(None)] * 3
        lo_[ax], hi_[ax] = slice(1, None), slice(0, n - 1)
        iface[tuple(lo_)] |= d
        iface[tuple(hi_)] |= d
    kept = np.clip(phi.astype(np.float32), -band, band)
    # The liquid's nodes on the walls that are not interface nodes are seeds
    # at -h/2, each with +h/2 one node beyond the wall: the level set closes
    # half a node outside the domain.
    wall = np.zeros_like(neg)
    for ax in range(3):
        for end in (0, -1):
            idx = [slice(None)] * 3
            idx[ax] = end
            wall[tuple(idx)] = True
    wall_seed = wall & neg & ~iface
    c.check(bool(np.all(dense[wall_seed] == np.float32(-0.5 * h_ls))),
            f"frame {f}: the {int(np.sum(wall_seed))} liquid nodes on the walls off the interface are -h/2")
    acc = g.getConstAccessor()
    caps_ok, caps = True, 0
    for z, y, x in zip(*np.nonzero(wall & neg)):
        for ax, (pos, n_ax) in enumerate(zip((x, y, z), phi.shape[::-1])):
            for end, beyond in ((0, -1), (n_ax - 1, n_ax)):
                if pos == end:
                    q = [x, y, z]
                    q[ax] = beyond
                    value, on = acc.probeValue(tuple(int(v) for v in q))
                    caps_ok = caps_ok and on and value == np.float32(0.5 * h_ls)
                    caps += 1
    c.check(caps > 0 and caps_ok, f"frame {f}: {caps} cap voxels beyond the wetted walls hold +h/2")
    c.check(np.array_equal(dense[iface], kept[iface]),
            f"frame {f}: the {int(np.sum(iface))} interface nodes keep the frame's phi (clamped to the band)")
    c.check(bool(np.all(active[iface] == (np.abs(kept[iface]) < band))), f"frame {f}: interface nodes active")
    c.check(bool(np.all(np.abs(dense[active]) < band)) and np.array_equal(dense[active] < 0, neg[active]),
            f"frame {f}: active values inside the band, with the frame's sign")
    c.check(np.array_equal(dense[~active], np.where(neg[~active], -band, band)),
            f"frame {f}: the rest -band inside and +band outside (the signed flood fill)")
    # The band holds distances: each active node off the seeds is the
    # first-order upwind Eikonal update (godunov) from its active neighbours
    # nearer the interface, to the update's float32 rounding.
    av = np.abs(np.where(active, dense, np.inf)).astype(np.float64)
    padded = np.pad(av, 1, constant_values=np.inf)
    worst, checked = 0.0, 0
    for z, y, x in zip(*np.nonzero(active & ~iface & ~wall_seed)):
        me = av[z, y, x]
        pairs = [(padded[z, y + 1, x + 1], padded[z + 2, y + 1, x + 1]),
                 (padded[z + 1, y, x + 1], padded[z + 1, y + 2, x + 1]),
                 (padded[z + 1, y + 1, x], padded[z + 1, y + 1, x + 2])]
        # The marching used the neighbours known when it last updated the
        # node: those below it, and, where the update's rounding left the
        # node just below a neighbour accepted before it, that one too.
        errs = []
        for limit in (me, me + 8 * F32 * (band + h_ls)):
            m = sorted(min([v for v in p_ if v < limit] + [np.inf]) for p_ in pairs)
            d, tol = godunov(m, h_ls)
            errs.append(abs(d - me) / tol)
        worst, checked = max(worst, min(errs)), checked + 1
    c.check(checked > 0 and worst <= 1,
            f"frame {f}: {checked} band nodes are Eikonal updates of their neighbours (worst error {worst:.2f} of its bound)")
    def grow(mask, box):
        """mask and its face neighbours, or with box its 26 (no wrap across the lattice's ends)"""
        out = mask.copy()
        for ax in range(3):
            src = out if box else mask
            n = mask.shape[ax]
            lo_, hi_ = [slice(None)] * 3, [slice(None)] * 3
            lo_[ax], hi_[ax] = slice(1, None), slice(0, n - 1)
            add_lo, add_hi = src[tuple(hi_)].copy(), src[tuple(lo_)].copy()
            out[tuple(lo_)] |= add_lo
            out[tuple(hi_)] |= add_hi
        return out
    # Each accepted update adds at least h / sqrt(3) (three equal neighbours),
    # so a value below the band 3h is less than 3 sqrt(3) < 6 steps per axis away.
    near = grow(iface & (np.abs(kept) < band - h_ls), False) & ~iface
    reach = iface | wall_seed
    for _ in range(5):
        reach = grow(reach, True)
    c.check(bool(np.all(active[near])) and not bool(np.any(active & ~reach)),
            f"frame {f}: a narrow band ({int(np.sum(near & ~active))} of the interface's neighbours inactive, "
            f"{int(np.sum(active & ~reach))} active voxels far from it)")
    # The voxel count, from a fast marching of this script's own (float64,
    # from the interface and wall seeds the frame's phi gives): the lattice's
    # active voxels are the seeds within the band and every node it reaches
    # below the band, to the nodes whose distance lies within rounding of the
    # band's edge (float32 against float64: 64 u band covers the roundings of
    # the few updates from a seed to the edge).
    seeds = {}
    for z, y, x in zip(*np.nonzero(iface)):
        seeds[(z, y, x)] = float(abs(kept[z, y, x]))
    for z, y, x in zip(*np.nonzero(wall_seed)):
        seeds[(z, y, x)] = 0.5 * h_ls
    known, dist, trial = dict(seeds), {}, []

    def offer(k):
        z, y, x = k
        for n in ((z - 1, y, x), (z + 1, y, x), (z, y - 1, x), (z, y + 1, x), (z, y, x - 1), (z, y, x + 1)):
            if n in known or not all(0 <= n[a] < phi.shape[a] for a in range(3)):
                continue
            m = sorted(min(known.get((n[0] - (a == 0) * s_, n[1] - (a == 1) * s_, n[2] - (a == 2) * s_), np.inf)
                           for s_ in (-1, 1)) for a in range(3))
            d_n = godunov(m, h_ls)[0]
            if d_n < dist.get(n, np.inf):
                dist[n] = d_n
                heapq.heappush(trial, (d_n, n))
    for k in seeds:
        offer(k)
    while trial:
        d, k = heapq.heappop(trial)
        if k in known or d > dist[k]:
            continue
        if d >= band:
            break
        known[k] = d
        offer(k)
    edge = 64 * F32 * band
    predicted = sum(1 for k, d in known.items() if d < band - edge)  # the seeds at band are inactive
    unsure = sum(1 for k, d in known.items() if band - edge <= d < band + edge) + \
        sum(1 for k, d in dist.items() if k not in known and d < band + edge)
    got = int(np.sum(active))
    c.check(predicted <= got <= predicted + unsure,
            f"frame {f}: {got} active voxels in the lattice, {predicted} predicted (+{unsure} at the band's edge)")

    # The zero crossing on the mesh: flying edges puts each vertex where phi,
    # linear along a lattice edge, is zero; trilinear interpolation equals
    # that on the edge. What is left: phi's float32 rounding (u 3h at each
    # end) and the vertex's float32 coordinates (u L off the edge, times the
    # interpolant's gradient, at most 2 band / h = 6 per axis).
    verts = []
    for piece in sorted(os.listdir(os.path.join(out, "surface"))):
        if piece.startswith("surface_%05d_" % f):
            rd = vtkXMLPolyDataReader()
            rd.SetFileName(os.path.join(out, "surface", piece))
            rd.Update()
            if rd.GetOutput().GetNumberOfPoints():
                verts.append(vtk_to_numpy(rd.GetOutput().GetPoints().GetData()).astype(np.float64))
    verts = np.concatenate(verts)
    q = verts / h_ls
    i0 = np.clip(np.floor(q).astype(int), 0, np.array(phi.shape[::-1]) - 2)
    t = q - i0
    val = np.zeros(len(q))
    for dz in (0, 1):
        for dy in (0, 1):
            for dxi in (0, 1):
                w = (t[:, 0] if dxi else 1 - t[:, 0]) * (t[:, 1] if dy else 1 - t[:, 1]) * (t[:, 2] if dz else 1 - t[:, 2])
                val += w * dense[i0[:, 2] + dz, i0[:, 1] + dy, i0[:, 0] + dxi]
    tol = F32 * (2 * 3 * h_ls + 6 * math.sqrt(3) * float(np.max(np.abs(verts))))
    c.check(len(verts) > 1000 and float(np.max(np.abs(val))) <= tol,
            f"frame {f}: the level set is zero on the {len(verts)} mesh vertices (max |phi| "
            f"{float(np.max(np.abs(val))):.2e} <= {tol:.1e} m)")

# --- no surface, no sheets: the points only, with their core attributes; 1 rank
out = gftest.fresh_dir(os.path.join(work, "dam_break"))
gftest.run(args, 1, os.path.join(args.scenes, "dam_break.toml"),
           ["domain.cells=[16,16,16]", "time.end=0.05", "effects=[]", "output.vdb=true", f"output.folder={out}"])
rows = gftest.read_stats(out)
grids, attributes, meta, count, pts = probe(os.path.join(out, "frame_%05d.vdb" % int(rows[-1]["frame"])))
c.check(set(grids) == {"points"} and count == int(rows[-1]["particles"]),
        f"plain FLIP: only the points grid ({sorted(grids)}), {count} points")
c.check(set(attributes) == {"P", "v", "mass", "id"}, f"plain FLIP: attributes {sorted(attributes)}")
c.check(abs(float(np.sum(pts["mass"].astype(np.float64))) - float(rows[-1]["total_mass"]))
        <= F32 * float(rows[-1]["total_mass"]), "plain FLIP: the points' mass sums to stats.csv's total_mass")

# --- refused: it is written with the frames
bad = gftest.fresh_dir(os.path.join(work, "no_frames"))
r = gftest.run(args, 1, os.path.join(args.scenes, "dam_break.toml"),
               ["output.vdb=true", "output.frames=false", f"output.folder={bad}"], check=False)
c.check(r.returncode == 2 and "key 'output.vdb'" in r.stderr, f"output.vdb without frames: exit 2 naming the key ({r.returncode})")
c.finish()
