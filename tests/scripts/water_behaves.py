"""Water that behaves like water (docs/volume.md, docs/sheets.md "Walls"):
the 40^3 dam break (the issue's size, the default scene's) for 2 s with the
paper's effects and without them (effects = ["surface"]), on 2 ranks.

- No film on the ceiling: particles within one cell of it at 2 s at most
  1.5 times those of the plain run (plus one 8-cell patch, 64 particles, so
  that two nearly dry ceilings do not fail on a handful). Before the walls
  supported the sheet stage: 5,050 against 102 (32^3). At 32^3 the count
  at one instant depends on the slosh's phase: the ghost mass keeps more
  water aloft for about 0.3 s longer (mass above y = 0.5 m at 2 s: 0.75 kg
  against 0.43 kg; ceiling 133 against 27 at 2 s, 30 against 14 at 2.5 s;
  nothing inserted near the walls), so the check runs at 40^3, where the
  target is stated (measured 201 against 239).
- The sheet stage's growth is what free sheets need: at most 10% more
  particles than seeded (before: +57%).
- Volume kept: the surface mesh's volume within 10% of mass / density at
  every frame of both runs (before: -19% .. +34%).
- The still tank (hydrostatic, 24^3, 1 s) with the surface: its volume within
  0.5% (a flat seeded surface at the calibrated radius: measured 0.04%) and
  no closed air pocket in its mesh, counted by ParaView independently of
  the stage's own count."""
import glob
import os

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
c = gftest.Checks()
scene = os.path.join(args.scenes, "dam_break.toml")
n = 40
dx = 1.0 / n
results = {}
for label, effects in (("paper", None), ("plain", 'effects=["surface"]')):
    out = gftest.fresh_dir(os.path.join(args.work, "water_" + label))
    over = [f"output.folder={out}", f"domain.cells=[{n},{n},{n}]", "time.end=2", "time.fps=10"]
    if effects:
        over.append(effects)
    gftest.run(args, 2, scene, over)
    rows = gftest.read_stats(out)
    last = sorted(glob.glob(os.path.join(out, "frame_*.h5")))[-1]
    with h5py.File(last, "r") as h:
        x = h["particles/position"][:]
    results[label] = {
        "ceiling": int((x[:, 1] > 1 - dx).sum()),
        "particles": int(rows[-1]["particles"]),
        "seeded": int(rows[0]["particles"]),
        "volume": [float(r["surface_volume"]) / (float(r["total_mass"]) / 1000.0) - 1 for r in rows],
    }
p, q = results["paper"], results["plain"]
c.check(p["ceiling"] <= 1.5 * q["ceiling"] + 64,
        f"ceiling at 2 s: {p['ceiling']} particles with the paper's effects, {q['ceiling']} without (<= 1.5x + 64)")
c.check(p["particles"] <= 1.1 * p["seeded"], f"particles {p['particles']} <= 1.1 x seeded {p['seeded']}")
for label, r in results.items():
    worst = max(r["volume"], key=abs)
    c.check(abs(worst) <= 0.10, f"{label}: surface volume within 10% of mass/density at every frame (worst {worst:+.3f})")

# The still tank, and its closed voids counted by ParaView.
out = gftest.fresh_dir(os.path.join(args.work, "water_tank"))
gftest.run(args, 2, os.path.join(args.scenes, "hydrostatic.toml"),
           [f"output.folder={out}", 'effects=["surface"]', "time.end=1", "time.fps=2"])
rows = gftest.read_stats(out)
for r in rows:
    err = float(r["surface_volume"]) / (float(r["total_mass"]) / 1000.0) - 1
    c.check(abs(err) <= 0.005, f"tank t={float(r['time']):.1f}: volume error {err:+.4f} within 0.5%")
probe = """
import sys
import numpy as np
from paraview.simple import PVDReader, MergeBlocks, Connectivity, ExtractSurface, Clean, servermanager
from vtkmodules.util.numpy_support import vtk_to_numpy
r = PVDReader(FileName=sys.argv[1])
r.UpdatePipelineInformation()
c = Connectivity(Input=Clean(Input=ExtractSurface(Input=MergeBlocks(Input=r))))
c.ExtractionMode = 'Extract All Regions'
c.ColorRegions = 1
s = ExtractSurface(Input=c)
s.UpdatePipeline(r.TimestepValues[-1])
d = servermanager.Fetch(s)
pts = vtk_to_numpy(d.GetPoints().GetData())
reg = vtk_to_numpy(d.GetCellData().GetArray('RegionId'))
tri = vtk_to_numpy(d.GetPolys().GetData()).reshape(-1, 4)[:, 1:]
vol = np.einsum('ij,ij->i', pts[tri[:, 0]], np.cross(pts[tri[:, 1]], pts[tri[:, 2]])) / 6
voids = 0
for rid in np.unique(reg):
    t = tri[reg == rid]
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, k = np.unique(e, axis=0, return_counts=True)
    voids += bool(np.all(k == 2)) and vol[reg == rid].sum() < 0
print('VOIDS', voids, 'REGIONS', np.unique(reg).size)
"""
lines = [l for l in gftest.pvbatch(args, "void_probe.py", probe, [os.path.abspath(os.path.join(out, "surface.pvd"))])
         .splitlines() if l.startswith("VOIDS")]
c.check(bool(lines) and lines[-1].split()[1] == "0", f"tank: no closed air pocket in the mesh ({lines[-1] if lines else 'no probe output'})")
c.finish()
