"""The surface stage end to end: the water ball falling into the pool, with
effects = ["surface"] and the level set written, on 1 and 4 ranks.

- Every frame has a .pvtp naming one piece per rank, each piece exists and is
  a VTK poly data file; surface.pvd lists every frame with its time.
- The level set lands in the HDF5 frame: /surface/phi on the (n f + 1)^3
  nodes, negative on about as many nodes as the volume says.
- Total area and volume agree between 1 and 4 ranks within 1e-3 relative
  (the requirement). What they can differ by: the particles differ by the
  pressure solver's rtol (1e-10 here) per substep, and the level set sums by
  round-off of their order; a vertex moves continuously with its node values,
  so the measures differ by far less (printed)."""
import os
import re

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
cells, factor = 24, 2
out = {}
for n in (1, 4):
    out[n] = gftest.fresh_dir(os.path.join(args.work, f"surface_np_{n}"))
    gftest.run(args, n, os.path.join(args.scenes, "sphere_drop.toml"),
               [f"output.folder={out[n]}", f"domain.cells=[{cells},{cells},{cells}]", "time.end=0.3", "time.fps=20",
                'effects=["surface"]', f"surface.factor={factor}", "surface.write_level_set=true"],
               ["-pressure_ksp_rtol", "1e-10"])
c = gftest.Checks()
rows = {n: gftest.read_stats(out[n]) for n in out}
c.check(len(rows[1]) == 7, f"7 stats rows (frames 0..6), got {len(rows[1])}")

for n, folder in out.items():
    pvd = open(os.path.join(folder, "surface.pvd")).read()
    first = open(os.path.join(folder, "stats.csv")).readline()
    piece = open(os.path.join(folder, "surface", "surface_00000_0.vtp"), "rb").read(4096)
    c.check(first.startswith("# sphere_drop: pipeline: [") and "per frame: surface (factor" in first and
            "<!-- pipeline: [" in pvd and b'Name="pipeline"' in piece,
            f"np {n}: the pipeline is in stats.csv, surface.pvd and the pieces' field data")
    files = re.findall(r'file="([^"]+)"', pvd)
    c.check(len(files) == len(rows[n]), f"np {n}: surface.pvd lists {len(files)} frames")
    for f in files:
        pieces = re.findall(r'Source="([^"]+)"', open(os.path.join(folder, f)).read())
        ok = len(pieces) == n and all(
            open(os.path.join(folder, p), "rb").read(64).find(b'type="PolyData"') > 0 for p in pieces)
        if not ok or f == files[-1]:
            c.check(ok, f"np {n}: {f} names {len(pieces)} pieces, each a PolyData file")

for n in out:
    with h5py.File(os.path.join(out[n], "frame_00000.h5"), "r") as h:
        phi = h["surface/phi"][...]
        h_s = h["surface"].attrs["spacing"]
    m = cells * factor + 1
    c.check(phi.shape == (m, m, m), f"np {n}: level set of shape {phi.shape} == {(m, m, m)}")
    inside = np.count_nonzero(phi < 0) * h_s ** 3
    v0 = float(rows[n][0]["surface_volume"])
    # Node counting against the mesh volume: one layer of nodes (area * h)
    # at most separates the two.
    area = float(rows[n][0]["surface_area"])
    c.check(abs(inside - v0) <= area * h_s, f"np {n}: nodes inside {inside:.5f} m^3 ~ mesh volume {v0:.5f} m^3")

worst = 0.0
for a, b in zip(rows[1], rows[4]):
    for k in ("surface_area", "surface_volume"):
        x, y = float(a[k]), float(b[k])
        rel = abs(x - y) / abs(x)
        worst = max(worst, rel)
        c.check(rel <= 1e-3, f"frame {a['frame']}: {k} {x:.6g} (1 rank) vs {y:.6g} (4 ranks), rel {rel:.1e} <= 1e-3")
print(f"largest relative difference of area or volume, 1 vs 4 ranks: {worst:.2e}")

# ParaView opens the series and the last frame has the
# triangles stats.csv counts (4 pieces assembled).
probe = """
import sys
from paraview.simple import PVDReader, MergeBlocks, servermanager
r = PVDReader(FileName=sys.argv[1])
r.UpdatePipelineInformation()
m = MergeBlocks(Input=r)
m.UpdatePipeline(float(sys.argv[2]))
print('CELLS', servermanager.Fetch(m).GetNumberOfCells())
"""
last = rows[4][-1]
pv_out = gftest.pvbatch(args, "pv_surface_probe.py", probe,
                        [os.path.abspath(os.path.join(out[4], "surface.pvd")), last["time"]])
cells = [l for l in pv_out.splitlines() if l.startswith("CELLS")]
c.check(bool(cells) and int(cells[-1].split()[1]) == int(float(last["surface_triangles"])),
        f"ParaView reads the last surface frame: {cells[-1] if cells else 'no CELLS line'} "
        f"(stats: {last['surface_triangles']})")
c.finish()
