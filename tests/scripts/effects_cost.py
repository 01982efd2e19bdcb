"""A stage the scene does not name costs nothing: the 24^3 dam break for 0.1 s
on 1 rank without effects and with effects = ["thin_sheets", "ghost_mass",
"surface"]. Without them, -log_view has no sheet, ghost-mass or surface
event, the frames no such field, the folder no surface file, and the peak
resident memory per particle (from /usr/bin/time) is lower; with them all are
there (and the sheet stage's covariance, kept for the surface, stays out of
the frames)."""
import glob
import os
import subprocess

import h5py

import gftest

args = gftest.parse_args()
c = gftest.Checks()
scene = os.path.join(args.scenes, "dam_break.toml")
result = {}
for label, effects in (("plain", "[]"), ("effects", '["thin_sheets","ghost_mass","surface"]')):
    out = gftest.fresh_dir(os.path.join(args.work, "effects_cost_" + label))
    log = os.path.join(out + ".log_view")
    mem = os.path.join(out + ".rss")
    cmd = ["/usr/bin/time", "-f", "%M", "-o", mem, args.ghostflip, scene, f"effects={effects}",
           "domain.cells=[24,24,24]", "time.end=0.1", f"output.folder={out}", "-log_view", f":{log}"]
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    c.check(r.returncode == 0, f"{label}: exit 0 ({r.stderr.strip()[-200:]!r})")
    if r.returncode != 0:
        continue
    events = {l.split()[0] for l in open(log) if l.startswith("gf")}
    with h5py.File(sorted(glob.glob(os.path.join(out, "frame_*.h5")))[-1], "r") as h:
        fields = set(h["particles"].keys())
        n = h["particles/id"].shape[0]
    rss = int(open(mem).read().split()[-1]) * 1024
    c.check(os.path.exists(os.path.join(out, "surface.pvd")) == (label == "effects"),
            f"{label}: surface.pvd {'written' if label == 'effects' else 'absent'}")
    c.check(not any(f.startswith("covariance") for f in fields), f"{label}: no covariance fields in the frames")
    result[label] = (events, fields, rss / n)
if len(result) == 2:
    (ev0, f0, b0), (ev1, f1, b1) = result["plain"], result["effects"]
    stage_events = {"gfSheetCovariance", "gfSheetCandidates", "gfSheetRemoval", "gfGhostMass", "gfSurfaceLevelSet",
                    "gfSurfaceMesh", "gfSurfaceWrite"}
    stage_fields = {"thin", "sigma_ratio", "inserted", "source_a", "source_b", "share_a", "ghost_mass"}
    c.check(not (ev0 & stage_events), f"plain: no stage events in -log_view ({sorted(ev0 & stage_events)})")
    c.check(stage_events <= ev1, f"effects: the stage events are logged ({sorted(stage_events - ev1)} missing)")
    c.check(not (f0 & stage_fields), f"plain: no stage fields in the frames ({sorted(f0 & stage_fields)})")
    c.check(stage_fields <= f1, f"effects: the stage fields are written ({sorted(stage_fields - f1)} missing)")
    c.check(b0 < b1, f"peak memory per particle lower without the stages: {b0:.0f} B < {b1:.0f} B")
    print(f"peak RSS per particle: {b0:.0f} B without, {b1:.0f} B with the stages")
c.finish()
