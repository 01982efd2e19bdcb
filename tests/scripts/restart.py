"""Checkpoints and restarts (ghostflip --restart).

1. Same rank count: the sphere drop with the paper's method (thin sheets with
   insertion and removal, ghost mass, volume correction, surface), 24^3 on
   2 ranks, 0.8 s. A restart from the checkpoint after frame 5 gives the last
   frame bit for bit (every dataset of frame_00008.h5), the same stats.csv rows
   (wall time aside), the same XDMF and surface series. Nothing may be
   tolerated here: the same operations on the same bits give the same bits, so
   any difference is state the checkpoint lost (a stage's warm start, counter
   or Eq. 16 target).
2. Signals: SIGUSR1 to mpirun (forwarded to every rank) stops the same run
   mid-frame with exit 4, a checkpoint and its restart command; going on from
   it gives the same last frame bit for bit. SIGTERM to mpirun (mpirun sends
   it on and stops reading the ranks' output; the ranks then ignore SIGPIPE)
   writes the checkpoint and the message too, within the time mpirun gives
   before its SIGKILL (odls_base_sigkill_timeout, raised to 3 s here), and
   the run goes on from it.
3. Another rank count: the dam break with thin sheets and ghost mass, 24^3, written on 2 ranks
   and restarted on 1 and 3. The solves differ by the preconditioner's
   decomposition only, at rtol 1e-10 each (compare_ranks.py's bound): after s
   substeps the kinetic energy within 2 s rtol relative, the centre of mass
   within s rtol x 1 m; particle counts and substeps equal.
4. Bad checkpoints exit 2 with a message naming the file, and change nothing
   in the folder: missing, a folder without one, a frame file, truncated, a
   byte of particle data flipped (the checksum), a scene key overridden that
   the state depends on, a scene file given too. time.substep_cfl, which it
   does not depend on, may be overridden."""
import os
import shutil
import signal
import subprocess
import time

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
work = os.path.join(args.work, "restart")
c = gftest.Checks()
env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
sphere = os.path.join(args.scenes, "sphere_drop.toml")
dam = os.path.join(args.scenes, "dam_break.toml")
small = ["domain.cells=[24,24,24]", "time.end=0.8", "time.fps=10"]


def restart(ranks, target, overrides=(), petsc=(), check=True):
    cmd = [args.mpiexec, "-n", str(ranks), "--oversubscribe", args.ghostflip, "--restart", target] + list(overrides) + list(petsc)
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    if check:
        c.check(r.returncode == 0, f"restart {os.path.relpath(target, work)} on {ranks} ranks: exit 0 "
                f"(got {r.returncode}) {r.stderr.strip()[-300:]!r}")
    return r


def checkpoint_after(folder, frame):
    for n in sorted(os.listdir(folder)):
        if n.startswith("checkpoint_") and n.endswith(".h5"):
            with h5py.File(os.path.join(folder, n), "r") as f:
                if int(f.attrs["frame"]) == frame and int(f.attrs["frame_substeps"]) == 0:
                    return os.path.join(folder, n)
    return None


def datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, o: out.__setitem__(name, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


def same_frame(a, b, what):
    da, db = datasets(a), datasets(b)
    diff = [k for k in da if k not in db or da[k].shape != db[k].shape or not np.array_equal(da[k], db[k])]
    c.check(set(da) == set(db) and not diff, f"{what}: {os.path.basename(a)} bit for bit ({len(da)} datasets; differ: {diff[:5]})")


def rows_without_wall(folder):
    return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in gftest.read_stats(folder)]


def same_text(a, b, what):
    with open(a) as fa, open(b) as fb:
        c.check(fa.read() == fb.read(), f"{what}: {os.path.basename(a)} the same")


# --- 1. same rank count, bit for bit ---
ref = gftest.fresh_dir(os.path.join(work, "ref"))
gftest.run(args, 2, sphere, small + ["output.checkpoint_every=5", "output.checkpoint_keep=5", f"output.folder={ref}"])
ck = checkpoint_after(ref, 5)
c.check(ck is not None, "reference: a checkpoint after frame 5")
with h5py.File(ck, "r") as f:
    c.check(f.attrs["format"] == b"ghostflip checkpoint" or f.attrs["format"] == "ghostflip checkpoint", "format attribute")
    c.check(int(f.attrs["ranks"]) == 2 and "particles/attributes/ghost_mass" in f and "fields/volume.psi" in f
            and "carried" in f and "thin_sheets.next_id" in f["carried"].attrs,
            "it holds the particles' hidden attributes, the volume warm start and the stages' counters")
inserted = sum(int(float(r["inserted"])) for r in gftest.read_stats(ref)[6:])
c.check(inserted > 0, f"the frames after the checkpoint insert sheet particles ({inserted}): the sheet state is exercised")
same2 = os.path.join(work, "same2")
shutil.rmtree(same2, ignore_errors=True)
shutil.copytree(ref, same2)
restart(2, os.path.join(same2, os.path.basename(ck)))
same_frame(os.path.join(ref, "frame_00008.h5"), os.path.join(same2, "frame_00008.h5"), "restart on 2 ranks")
c.check(rows_without_wall(ref) == rows_without_wall(same2), "restart on 2 ranks: stats.csv rows the same (wall time aside)")
same_text(os.path.join(ref, "sphere_drop.xmf"), os.path.join(same2, "sphere_drop.xmf"), "restart on 2 ranks")
same_text(os.path.join(ref, "surface.pvd"), os.path.join(same2, "surface.pvd"), "restart on 2 ranks")

# --- 2. signals ---
def signalled(name, sig, mpirun_opts=(), overrides=()):
    out = gftest.fresh_dir(os.path.join(work, name))
    cmd = ([args.mpiexec, "-n", "2", "--oversubscribe"] + list(mpirun_opts) + [args.ghostflip, sphere] + small +
           list(overrides) + [f"output.folder={out}"])
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    seen = {}
    for line in p.stdout:
        for k in (2, 3):
            if line.startswith(f"frame    {k}/"):
                seen[k] = time.monotonic()
        if 3 in seen:
            break
    # Into frame 4, half a frame in: a mid-frame stop. Half of the last
    # frame's duration, not a fixed delay: on a fast machine a fixed 0.3 s
    # outlasted a whole frame and the stop fell on the frame's end.
    time.sleep(0.5 * (seen[3] - seen.get(2, seen[3] - 0.3)))
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=300)
    return p.returncode, stderr, out

rc, err, out = signalled("sigusr1", signal.SIGUSR1)
c.check(rc == 4, f"SIGUSR1: exit 4 (got {rc})")
c.check("stopped by SIGUSR1" in err and "--restart" in err, f"SIGUSR1: says so and how to go on ({err.strip()[-200:]!r})")
cks = [n for n in os.listdir(out) if n.startswith("checkpoint_") and n.endswith(".h5")]
c.check(len(cks) == 1 and not any(n.endswith(".tmp") for n in os.listdir(out)), f"SIGUSR1: one checkpoint, no .tmp ({cks})")
if cks:
    with h5py.File(os.path.join(out, cks[0]), "r") as f:
        c.check(int(f.attrs["frame_substeps"]) > 0, f"SIGUSR1: stopped mid-frame (frame {int(f.attrs['frame'])} + "
                f"{int(f.attrs['frame_substeps'])} substeps)")
    restart(2, out)  # the folder: its newest checkpoint
    same_frame(os.path.join(ref, "frame_00008.h5"), os.path.join(out, "frame_00008.h5"), "after SIGUSR1, restart")
    c.check(rows_without_wall(ref) == rows_without_wall(out), "after SIGUSR1, restart: stats.csv rows the same")

# mpirun (Open MPI 4.1) answers SIGTERM with SIGCONT to the ranks, SIGTERM
# odls_base_sigkill_timeout seconds later (1 by default, a sleep of whole
# seconds) and SIGKILL as long after that: the ranks have about 1 s for the
# substep and the checkpoint (measured: the checkpoint appears 1.06-1.19 s
# after the signal, mpirun exits at 2.02-2.04 s). Two ranks that poll for
# messages, sharing 2 cores with other jobs, can take longer, and the
# checkpoint was lost once under such load. Here they get 3 s, and the run
# lasts long enough (3 s simulated) to still be going when SIGTERM reaches
# the ranks 3 s late. (That a restart from a mid-frame stop gives the same
# bits is the SIGUSR1 run's check: the stop is the same code.)
rc, err, out = signalled("sigterm", signal.SIGTERM, ["--mca", "odls_base_sigkill_timeout", "3"], ["time.end=3"])
cks = [n for n in os.listdir(out) if n.startswith("checkpoint_") and n.endswith(".h5")]
c.check(rc != 0 and "stopped by SIGTERM" in err and len(cks) == 1 and not any(n.endswith(".tmp") for n in os.listdir(out)),
        f"SIGTERM: stops with a checkpoint, no .tmp (exit {rc}, {cks})")
if cks:
    with h5py.File(os.path.join(out, cks[0]), "r") as f:
        frame = int(f.attrs["frame"])
    restart(2, os.path.join(out, cks[0]), [f"time.end={(frame + 2) / 10}"])
    c.check(os.path.exists(os.path.join(out, f"frame_{frame + 2:05d}.h5")),
            f"after SIGTERM, restart: runs on to frame {frame + 2}")

# --- 3. other rank counts ---
rtol = 1e-10
petsc = ["-pressure_ksp_rtol", str(rtol), "-volume_ksp_rtol", str(rtol)]
dref = gftest.fresh_dir(os.path.join(work, "dam_ref"))
gftest.run(args, 2, dam, small[:1] + ["time.end=0.6", "time.fps=10", 'effects=["thin_sheets","ghost_mass"]', "output.checkpoint_every=3",
                                      f"output.folder={dref}"], petsc)
dck = checkpoint_after(dref, 3)
a_rows = gftest.read_stats(dref)
for n in (1, 3):
    d = os.path.join(work, f"dam_np{n}")
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(dref, d)
    r = restart(n, os.path.join(d, os.path.basename(dck)), petsc=petsc)
    b_rows = gftest.read_stats(d)
    c.check(len(b_rows) == len(a_rows), f"{n} ranks: every frame ({len(b_rows)} rows)")
    steps = 0
    for a, b in zip(a_rows[4:], b_rows[4:]):
        steps += int(a["substeps"])
        f = a["frame"]
        c.check(a["particles"] == b["particles"] and a["substeps"] == b["substeps"], f"{n} ranks, frame {f}: particles and substeps equal")
        ka, kb = float(a["kinetic_energy"]), float(b["kinetic_energy"])
        tol = 2 * steps * rtol + 1e-14
        c.check(abs(ka - kb) <= tol * ka, f"{n} ranks, frame {f}: KE rel diff {abs(ka - kb) / ka:.1e} <= {tol:.1e}")
        dx = max(abs(float(a[k]) - float(b[k])) for k in ("com_x", "com_y", "com_z"))
        c.check(dx <= steps * rtol + 1e-14, f"{n} ranks, frame {f}: com diff {dx:.1e} m <= {steps * rtol:.1e} m")
    with h5py.File(os.path.join(d, "frame_00006.h5"), "r") as f:
        c.check(set(np.unique(f["particles/rank"][:])) == set(range(n)), f"{n} ranks: the last frame's particles on all {n} ranks")

# --- 4. bad checkpoints ---
bad = os.path.join(work, "bad")
shutil.rmtree(bad, ignore_errors=True)
shutil.copytree(dref, bad)
good = os.path.join(bad, os.path.basename(dck))
listing = sorted(os.listdir(bad))
with open(os.path.join(bad, "stats.csv")) as f:
    stats_before = f.read()


def refused(what, target, overrides=(), extra=None, expect=None):
    if extra is None:
        r = restart(2, target, overrides, check=False)
    else:
        r = subprocess.run([args.mpiexec, "-n", "1", args.ghostflip] + extra, capture_output=True, text=True, env=env, timeout=120)
    msg = r.stderr.strip().splitlines()[0] if r.stderr.strip() else ""
    ok = r.returncode == 2 and msg.startswith("ghostflip: error:") and (expect is None or expect in msg)
    c.check(ok, f"{what}: exit 2 with a message (got {r.returncode}: {msg[:200]!r})")


refused("missing file", os.path.join(bad, "checkpoint_999999999.h5"), expect="no such checkpoint")
empty = gftest.fresh_dir(os.path.join(work, "empty"))
os.makedirs(empty)
refused("folder without checkpoints", empty, expect="no checkpoint_")
refused("a frame file", os.path.join(bad, "frame_00002.h5"), expect="not a ghostflip checkpoint")
data = open(good, "rb").read()
trunc = os.path.join(bad, "checkpoint_truncated.h5")
with open(trunc, "wb") as f:
    f.write(data[: len(data) // 2])
refused("truncated", trunc, expect=trunc)
with h5py.File(good, "r") as f:
    offset = f["particles/position"].id.get_offset()
flipped = os.path.join(bad, "checkpoint_flipped.h5")
b = bytearray(data)
b[offset + 1000] ^= 0x10
with open(flipped, "wb") as f:
    f.write(bytes(b))
refused("a flipped byte of particle data", flipped, expect="particles/position fails its checksum")
refused("a physics key overridden", good, ["flip.flip_ratio=0.5"], expect="cannot change on a restart")
refused("a scene file as well", good, extra=[dam, "--restart", good], expect="takes its scene from the checkpoint")
refused("--restart without a file", good, extra=["--restart"], expect="--restart needs")
os.remove(trunc)
os.remove(flipped)
with open(os.path.join(bad, "stats.csv")) as f:
    c.check(f.read() == stats_before and sorted(os.listdir(bad)) == listing, "the folder is untouched by the refused restarts")
# time.substep_cfl is the one physics key a restart may change (the state does
# not depend on it: a run stopped by "lower time.substep_cfl" goes on with a
# lower one).
r = restart(2, good, ["time.substep_cfl=1.5"])
c.check("(the fastest particle 1.5)" in r.stdout, f"the restart runs with time.substep_cfl 1.5: {r.stdout[:400]!r}")
c.finish()
