"""Hard cases stay numerically stable: small runs of the cases a hostile but
fair user tries, each checked for what must hold whatever the scheme does:
exit 0, no NaN in stats.csv, the mass exact (to the sum's round-off, 1e-12
relative), every particle inside the domain at the last frame, and no energy
gain beyond what gravity supplies: KE + M g com_y never above its start by
more than 1% of M g L (the volume correction lifts compressed particles a
little: measured below 0.2% here; a scheme that gains energy per substep
passes 1% within a few substeps). Where there is an analytic answer, that
too: a ball in free fall follows y0 - g t^2 / 2, a drifting block in zero
gravity x0 + v t, a liquid at rest in zero gravity never moves. Uneven
decompositions (3, 5 and 7 ranks on 37^3: pieces of 12-13, 7-8 and 5-6 cells) agree with 1 rank to the
tolerance compare_ranks.py derives (2 s rtol on the kinetic energy)."""
import os

import h5py
import numpy as np

import gftest

args = gftest.parse_args()
work = os.path.join(args.work, "hard_cases")
base = os.path.join(args.scenes, "dam_break.toml")
c = gftest.Checks()
g = 9.81


def run(name, overrides, ranks=2, petsc=(), scene=base):
    out = gftest.fresh_dir(os.path.join(work, name))
    r = gftest.run(args, ranks, scene, list(overrides) + [f"output.folder={out}"], petsc, check=False)
    c.check(r.returncode == 0, f"{name}: exit 0 (got {r.returncode}) {r.stderr.strip()[-300:]!r}")
    if r.returncode != 0:
        return None, out
    rows = gftest.read_stats(out)
    bad = [k for row in rows for k, v in row.items() if v is not None and v.strip().lower() in ("nan", "-nan", "inf", "-inf")]
    c.check(not bad, f"{name}: no NaN or inf in stats.csv ({sorted(set(bad))[:5]})")
    m = [float(row["total_mass"]) for row in rows]
    c.check(max(abs(x - m[0]) for x in m) <= 1e-12 * m[0], f"{name}: mass exact ({min(m)!r} .. {max(m)!r})")
    last = sorted(f for f in os.listdir(out) if f.startswith("frame_") and f.endswith(".h5"))[-1]
    with h5py.File(os.path.join(out, last), "r") as f:
        x = f["particles/position"][:]
    c.check(bool(np.all((x >= 0) & (x <= 1.0))), f"{name}: every particle inside the domain at {last}")
    return rows, out


def energy_bounded(name, rows):
    mass = float(rows[0]["total_mass"])
    e = [float(r["kinetic_energy"]) + mass * g * float(r["com_y"]) for r in rows]
    scale = mass * g * 1.0
    gain = max(e) - e[0]
    print(f"figure: {name}: energy gain at most {gain / scale:+.2e} of M g L")
    c.check(gain <= 0.01 * scale, f"{name}: no energy gain beyond gravity's ({gain / scale:+.2e} of M g L <= 1e-2)")


small = ["domain.cells=[24,24,24]", "effects=[]"]
# CFL 5 (the largest allowed): the halo grows to 13 cells, so 32^3 on 2 ranks.
rows, _ = run("cfl5", ["domain.cells=[32,32,32]", "effects=[]", "time.cfl=5", "time.max_dt=1", "time.end=1.0"])
if rows:
    energy_bounded("cfl5", rows)
# Pure FLIP (no PIC damping at all).
rows, _ = run("pure_flip", small + ["flip.flip_ratio=1", "time.end=1.0"])
if rows:
    energy_bounded("pure_flip", rows)
# A box full of liquid: no free surface, a singular Neumann system.
rows, _ = run("full_box", small + ["fluid.block=[{min=[0.0,0.0,0.0],max=[1.0,1.0,1.0]}]", "time.end=0.3"])
if rows:
    top = max(float(r["max_speed"]) for r in rows)
    c.check(top < 1e-6, f"full_box: nothing moves (max speed {top:.2e} m/s < 1e-6)")
# A ball in free fall: every particle falls at g, the pressure has nothing to do.
os.makedirs(work, exist_ok=True)
ball = os.path.join(work, "ball.toml")
with open(ball, "w") as f:
    f.write('name = "ball"\neffects = []\n[domain]\nsize = [1.0, 1.0, 1.0]\ncells = [24, 24, 24]\n'
            "[[fluid.sphere]]\ncenter = [0.5, 0.7, 0.5]\nradius = 0.15\n")
# Without the volume correction, which moves positions where the seeded
# sphere's staircase reads 1.6-2.4% above rest density (4.3e-5 m of the
# centre of mass at 0.2 s).
# No pressure acts on a ball in free fall. Leapfrog (the default) lands on
# y0 - g t^2 / 2 for any substeps; symplectic Euler adds -g dt to the
# velocity, then moves by the new velocity, so y falls g t dt / 2 faster
# (first order in dt: 5.5 mm at 0.2 s with dt = 5.6 ms), which its run's
# substeps (equal within a frame), replayed, must reproduce. stats.csv gives
# the time to 9 digits: the frame times are off by up to 5e-10 s, so
# positions by up to v x 5e-10 s ~ 1e-9 m per frame, 6 frames: 1e-8 m.
for scheme in ("leapfrog", "symplectic_euler"):
    rows, _ = run(f"free_fall_{scheme}", ["time.end=0.2", "volume.correction=false", f'time.scheme="{scheme}"'],
                  scene=ball)
    if not rows:
        continue
    y0 = float(rows[0]["com_y"])
    y, v, t, replay, exact = y0, 0.0, 0.0, 0.0, 0.0
    for r in rows[1:]:
        s, t1 = int(r["substeps"]), float(r["time"])
        dt = (t1 - t) / s
        for _ in range(s):
            v -= g * dt
            y += v * dt
        t = t1
        replay = max(replay, abs(float(r["com_y"]) - y))
        exact = max(exact, abs(float(r["com_y"]) - (y0 - 0.5 * g * t * t)))
    print(f"figure: free_fall {scheme}: com_y against y0 - g t^2/2 {exact:.2e} m, "
          f"against symplectic Euler's replay {replay:.2e} m")
    worst = exact if scheme == "leapfrog" else replay
    c.check(worst < 1e-8, f"free_fall {scheme}: com_y follows the scheme's fall within 1e-8 m (worst {worst:.2e} m)")
# A block thrown at 50 m/s into a wall.
rows, _ = run("fast_block", small + ["fluid.block=[{min=[0.3,0.0,0.3],max=[0.5,0.2,0.7],velocity=[50.0,0.0,0.0]}]",
                                     "time.end=0.1"])
if rows:
    energy_bounded("fast_block", rows)
# A one-cell-thin layer at rest on the floor, and one dropped from mid-height.
dx = 1.0 / 24
rows, _ = run("thin_layer_rest", small + [f"fluid.block=[{{min=[0.0,0.0,0.0],max=[1.0,{dx},1.0]}}]", "time.end=0.5"])
if rows:
    # At rest as a viewer sees it: no particle could move a tenth of its
    # spacing d0 = dx/2 over the run at the largest speed of any frame.
    top, span = max(float(r["max_speed"]) for r in rows), float(rows[-1]["time"])
    c.check(top * span < 0.1 * dx / 2,
            f"thin_layer_rest: stays at rest (max speed {top:.2e} m/s x {span} s < 0.1 d0 = {0.05 * dx:.1e} m)")
rows, _ = run("thin_layer_drop", small + [f"fluid.block=[{{min=[0.0,0.5,0.0],max=[1.0,{0.5 + dx},1.0]}}]", "time.end=0.5"])
if rows:
    energy_bounded("thin_layer_drop", rows)
# Zero gravity: at rest nothing moves; a drifting block keeps its velocity.
rows, _ = run("zero_g_rest", small + ["physics.gravity=[0.0,0.0,0.0]", "time.end=0.3"])
if rows:
    top = max(float(r["max_speed"]) for r in rows)
    c.check(top == 0.0, f"zero_g_rest: nothing moves (max speed {top:.2e} m/s)")
rows, _ = run("zero_g_drift", small + ["physics.gravity=[0.0,0.0,0.0]", "time.end=0.2",
                                       "fluid.block=[{min=[0.25,0.25,0.25],max=[0.5,0.5,0.5],velocity=[1.0,0.0,0.0]}]"])
if rows:
    x0 = float(rows[0]["com_x"])
    worst = max(abs(float(r["com_x"]) - (x0 + float(r["time"]))) for r in rows)
    ke = [float(r["kinetic_energy"]) for r in rows]
    c.check(worst < 1e-6, f"zero_g_drift: com_x = x0 + v t within 1e-6 m (worst {worst:.2e} m)")
    c.check(abs(ke[-1] - ke[0]) <= 1e-6 * ke[0], f"zero_g_drift: kinetic energy kept ({ke[0]:.6g} -> {ke[-1]:.6g} J)")
# The stirring paddle at five turns per second (the scene's is one): tip
# speed 9.4 m/s, a substep bounded by the solid's speed (MovingSolidsStage).
# The paddle supplies energy, so instead of the energy bound: no particle
# inside the paddle where it stands at the last frame (deeper than 1e-3 dx,
# the advection's margin); the liquid's mean speed below the tip's (KE <=
# M tip^2 / 2: the paddle drives it, nothing else does); and, as a guard
# against blow-up, no particle faster than 5 tip speeds. The paddle starts
# at full speed from rest, and potential flow past a suddenly started
# sharp-edged plate is unbounded at its edges: measured 3.3 tip speeds in
# the frame after the start, 1.4 from 0.2 s on.
omega, tip = 5 * 2 * np.pi, 5 * 2 * np.pi * 0.3
stir = os.path.join(args.scenes, "stirring_box.toml")
rows, out = run("stirring_fast", ["domain.cells=[20,20,20]", "time.end=0.4", 'effects=["moving_solids"]',
                                  f"solid.box=[{{min=[0.2,0.0,0.475],max=[0.8,0.6,0.525],"
                                  f"angular_velocity=[0.0,{omega!r},0.0],pivot=[0.5,0.3,0.5]}}]"], scene=stir)
if rows:
    last = sorted(n for n in os.listdir(out) if n.startswith("frame_") and n.endswith(".h5"))[-1]
    with h5py.File(os.path.join(out, last), "r") as f:
        x, t = f["particles/position"][:], float(f.attrs["time"])
    a = -omega * t  # into the paddle's frame: Rodrigues about +y, x' = x cos a + z sin a, z' = z cos a - x sin a
    px, pz = x[:, 0] - 0.5, x[:, 2] - 0.5
    bx, bz = px * np.cos(a) + pz * np.sin(a) + 0.5, pz * np.cos(a) - px * np.sin(a) + 0.5
    margin = 1e-3 * 0.05
    inside = ((bx > 0.2 + margin) & (bx < 0.8 - margin) & (x[:, 1] < 0.6 - margin) & (bz > 0.475 + margin)
              & (bz < 0.525 - margin))
    c.check(int(inside.sum()) == 0, f"stirring_fast: no particle inside the paddle at t = {t:.3f} s ({int(inside.sum())})")
    vmax = max(float(r["max_speed"]) for r in rows)
    ke = max(float(r["kinetic_energy"]) for r in rows)
    ke_bound = 0.5 * float(rows[0]["total_mass"]) * tip**2
    print(f"figure: stirring_fast: max speed {vmax:.3g} m/s, KE at most {ke / ke_bound:.3f} of M tip^2 / 2 (tip {tip:.3g} m/s)")
    c.check(ke <= ke_bound, f"stirring_fast: KE {ke:.4g} J <= M tip^2 / 2 = {ke_bound:.4g} J")
    c.check(vmax <= 5 * tip, f"stirring_fast: max speed {vmax:.3g} m/s <= 5 tip speeds = {5 * tip:.3g} m/s")
# The thin-sheet splash with ghost mass (the paper's method), 2 s.
rows, _ = run("splash_ghost", ["domain.cells=[24,24,24]", "time.end=2.0"])
if rows:
    energy_bounded("splash_ghost", rows)
# Uneven decompositions against one rank.
tight = ["-pressure_ksp_rtol", "1e-10", "-volume_ksp_rtol", "1e-10"]
uneven = ["domain.cells=[37,37,37]", "effects=[]", "time.end=0.2"]
ref, _ = run("uneven_np1", uneven, ranks=1, petsc=tight)
for n in (3, 5, 7):
    rows, _ = run(f"uneven_np{n}", uneven, ranks=n, petsc=tight)
    if rows and ref:
        steps = 0
        for a, b in zip(ref, rows):
            steps += int(a["substeps"])
            ka, kb = float(a["kinetic_energy"]), float(b["kinetic_energy"])
            tol = 2 * steps * 1e-10 + 1e-14
            if ka > 0 and abs(ka - kb) > tol * ka:
                c.check(False, f"uneven np {n} frame {a['frame']}: KE rel diff {abs(ka - kb) / ka:.2e} > {tol:.1e}")
                break
        else:
            c.check(True, f"uneven np {n}: kinetic energy equals 1 rank's within 2 s rtol at every frame")
c.finish()
