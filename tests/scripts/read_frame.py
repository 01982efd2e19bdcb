"""Reads the frames of the 2-rank dam break with h5py (independent of the
writer) and checks them against the run's stats.csv; parses the XDMF series;
where ParaView's Python is installed, opens the series as ParaView would."""
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
out = os.path.join(args.work, "dam_break_np_2")
rows = gftest.read_stats(out)
c = gftest.Checks()
for r in rows:
    path = os.path.join(out, "frame_%05d.h5" % int(r["frame"]))
    with h5py.File(path, "r") as h:
        x = h["particles/position"][:]
        v = h["particles/velocity"][:]
        m = h["particles/mass"][:]
        ids = h["particles/id"][:]
        rank = h["particles/rank"][:]
        f = r["frame"]
        c.check(x.shape == (int(r["particles"]), 3), f"frame {f}: {x.shape[0]} particles as in stats")
        c.check(abs(h.attrs["time"] - float(r["time"])) <= 1e-8, f"frame {f}: time attribute {h.attrs['time']}")
        c.check("dam_break" in h.attrs["scene"].decode() if isinstance(h.attrs["scene"], bytes) else "dam_break" in h.attrs["scene"],
                f"frame {f}: resolved scene stored")
        mass = float(np.sum(m))
        c.check(abs(mass - float(r["total_mass"])) <= 1e-12 * mass, f"frame {f}: total mass {mass}")
        ke = float(0.5 * np.sum(m * np.sum(v * v, axis=1)))
        ke_s = float(r["kinetic_energy"])
        c.check(abs(ke - ke_s) <= 1e-12 * max(ke_s, 1e-300) + 1e-300, f"frame {f}: kinetic energy {ke:.12g} vs {ke_s:.12g}")
        com = np.sum(m[:, None] * x, axis=0) / mass
        c.check(np.allclose(com, [float(r["com_x"]), float(r["com_y"]), float(r["com_z"])], rtol=0, atol=1e-12),
                f"frame {f}: centre of mass {com}")
        c.check(len(np.unique(ids)) == len(ids), f"frame {f}: ids unique")
        pipe = h.attrs["pipeline"]
        pipe = pipe.decode() if isinstance(pipe, bytes) else pipe
        c.check("P2G" in pipe and "thin sheets" not in pipe and "ghost mass" not in pipe,
                f"frame {f}: pipeline stored, without the stages the scene does not name: {pipe[:80]!r}")
        c.check(not any(k in h["particles"] for k in ("thin", "sigma_ratio", "inserted", "ghost_mass")),
                f"frame {f}: no sheet or ghost-mass fields without those effects")
        c.check(set(np.unique(rank)) <= {0, 1}, f"frame {f}: owning ranks in 0..1")
        c.check(bool(np.all((x >= 0) & (x < 1.0))), f"frame {f}: every particle inside the domain")
        if "grid" in h:
            c.check(h["grid/pressure"].shape == (24, 24, 24), f"frame {f}: grid pressure (nz, ny, nx)")
            c.check(int(np.sum(h["grid/liquid"][:])) > 0, f"frame {f}: liquid cells flagged")

xmf = os.path.join(out, "dam_break.xmf")
tree = ET.parse(xmf)
info = [e.get("Value", "") for e in tree.iter("Information") if e.get("Name") == "pipeline"]
c.check(len(info) == 1 and "P2G" in info[0], f"XDMF: the pipeline line is stored ({info[:1]!r})")
grids = tree.getroot().findall("./Domain/Grid/Grid")
c.check(len(grids) == len(rows), f"XDMF lists {len(grids)} frames")
for g in grids:
    n = int(g.find("Topology").get("NumberOfElements"))
    ref = g.find("Geometry/DataItem").text.strip()
    fname, dset = ref.split(":")
    with h5py.File(os.path.join(out, fname), "r") as h:
        c.check(h[dset].shape[0] == n, f"XDMF {fname}: {n} points, dataset {dset} matches")

# ParaView opens the series and reads the last frame's particles.
probe = """
import sys
from paraview.simple import XDMFReader, servermanager
r = XDMFReader(FileNames=[sys.argv[1]])
r.UpdatePipeline(float(sys.argv[2]))
d = servermanager.Fetch(r)
print('POINTS', d.GetNumberOfPoints())
"""
last = rows[-1]
out = gftest.pvbatch(args, "pv_probe.py", probe, [os.path.abspath(xmf), last["time"]])
pts = [l for l in out.splitlines() if l.startswith("POINTS")]
c.check(bool(pts) and int(pts[-1].split()[1]) == int(last["particles"]),
        f"ParaView reads the last frame: {pts[-1] if pts else 'no POINTS line'}")
c.finish()
