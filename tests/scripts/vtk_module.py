"""VTK is the VTK module's alone (src/core/module.hpp): the executable names
no VTK library, so a run without the surface effect never maps one; the
module beside it does, and a surface run loads it. Without the module a
plain run still runs, and a surface run stops with exit status 2, a message
naming the module, and nothing written. Installed by cmake --install, the
executable finds the module in lib/ghostflip/."""
import os
import shutil
import subprocess

import gftest

args = gftest.parse_args()
c = gftest.Checks()
work = gftest.fresh_dir(os.path.join(args.work, "vtk_module"))


def needed(path):
    out = subprocess.run(["readelf", "-d", path], capture_output=True, text=True, check=True).stdout
    return [l.split("[")[1].rstrip("]") for l in out.splitlines() if "(NEEDED)" in l]


module = os.path.join(os.path.dirname(os.path.realpath(args.ghostflip)), "ghostflip_vtk.so")
exe_vtk = [n for n in needed(args.ghostflip) if "vtk" in n.lower()]
c.check(not exe_vtk, f"the executable needs no VTK library {exe_vtk if exe_vtk else ''}")
c.check(os.path.exists(module), f"the module {module} is built beside the executable")
mod_vtk = [n for n in needed(module) if "vtk" in n.lower()] if os.path.exists(module) else []
c.check(any("IOXML" in n for n in mod_vtk) and any("FiltersCore" in n for n in mod_vtk),
        f"the module needs VTK's IOXML and FiltersCore ({len(mod_vtk)} VTK libraries)")

# The executable alone in a folder (a copy: the module is looked up beside
# /proc/self/exe, which a symbolic link would resolve to the build).
lone = os.path.join(work, "bin")
os.makedirs(lone)
shutil.copy2(args.ghostflip, lone)
alone = type(args)(**vars(args))
alone.ghostflip = os.path.join(lone, os.path.basename(args.ghostflip))
scene = os.path.join(args.scenes, "dam_break.toml")
small = ["domain.cells=[16,16,16]", "time.end=0.02"]

out = os.path.join(work, "plain")
r = gftest.run(alone, 1, scene, small + ["effects=[]", f"output.folder={out}"], check=False)
c.check(r.returncode == 0, f"without the module a run without surface runs (exit {r.returncode}: {r.stderr[-300:]!r})")
c.check(os.path.exists(os.path.join(out, "stats.csv")), "and writes its output")

out = os.path.join(work, "surface_missing")
r = gftest.run(alone, 2, scene, small + ['effects=["surface"]', f"output.folder={out}"], check=False)
c.check(r.returncode == 2, f"without the module a surface run exits 2 (got {r.returncode})")
c.check("ghostflip_vtk.so" in r.stderr and 'effect "surface"' in r.stderr,
        f"the message names the module and the effect: {r.stderr.strip()[:240]!r}")
c.check(r.stderr.count("needs the module") == 1, "the message is printed once")
c.check(not os.path.exists(out) or not os.listdir(out), "nothing written")

# One rank with the module, one without (a node missing the file): every
# rank stops with exit 2, none waits for the other.
out = os.path.join(work, "surface_one_rank_missing")
with_module = os.path.join(work, "bin_with")
os.makedirs(with_module)
shutil.copy2(args.ghostflip, with_module)
shutil.copy2(module, with_module)
common = [scene] + small + ['effects=["surface"]', f"output.folder={out}"]
cmd = [args.mpiexec, "--oversubscribe", "-n", "1", os.path.join(with_module, os.path.basename(args.ghostflip))] + common
cmd += [":", "-n", "1", alone.ghostflip] + common
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
try:
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    c.check(r.returncode == 2, f"one rank without the module: exit 2 (got {r.returncode}: {r.stderr.strip()[:240]!r})")
    c.check("ghostflip_vtk.so" in r.stderr, "and the message names the module")
except subprocess.TimeoutExpired:
    c.check(False, "one rank without the module: the run stops (it hung for 120 s)")
c.check(not os.path.exists(out) or not os.listdir(out), "nothing written")

out = os.path.join(work, "surface")
r = gftest.run(args, 2, scene, small + ['effects=["surface"]', f"output.folder={out}"], check=False)
c.check(r.returncode == 0, f"with the module a surface run runs (exit {r.returncode}: {r.stderr[-300:]!r})")
pieces = sorted(os.listdir(os.path.join(out, "surface"))) if os.path.isdir(os.path.join(out, "surface")) else []
c.check(len(pieces) >= 2 and all(os.path.getsize(os.path.join(out, "surface", p)) > 0 for p in pieces),
        f"and writes every rank's mesh pieces ({len(pieces)} files)")

# Installed (cmake --install): bin/ghostflip finds lib/ghostflip/ghostflip_vtk.so.
prefix = os.path.join(work, "prefix")
build = os.path.dirname(os.path.realpath(args.ghostflip))
r = subprocess.run(["cmake", "--install", build, "--prefix", prefix], capture_output=True, text=True)
c.check(r.returncode == 0 and os.path.exists(os.path.join(prefix, "lib", "ghostflip", "ghostflip_vtk.so")),
        f"cmake --install puts the module in lib/ghostflip ({r.stderr[-200:]!r})")
installed = type(args)(**vars(args))
installed.ghostflip = os.path.join(prefix, "bin", os.path.basename(args.ghostflip))
out = os.path.join(work, "surface_installed")
r = gftest.run(installed, 1, scene, small + ['effects=["surface"]', f"output.folder={out}"], check=False)
c.check(r.returncode == 0 and os.path.isdir(os.path.join(out, "surface")),
        f"the installed executable runs a surface run (exit {r.returncode}: {r.stderr[-300:]!r})")
c.finish()
