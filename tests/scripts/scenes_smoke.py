"""Every scene of scenes/ at a small size (20^3 cells for the 1 m boxes, so
that the cliff's faces fall on grid faces) for 0.6 s on 2 ranks, with its own effects: exit 0,
all positions and velocities finite, total mass equal to frame 0's, no
particle inside a solid (a moving one where it is at the frame's time) or
outside the domain, every frame readable; and, for scenes without moving
solids, no energy from nowhere: kinetic energy at most
the initial kinetic energy plus the potential energy released (PE = -sum m g.x
with the stored mass), with 5% of the released energy for the noise of the
particle-grid transfers and a floor for the settling of the seed jitter:
0.5 M (0.01 sqrt(|g| L))^2, i.e. speeds of 1% of the gravity wave speed over
the box size L (the still tank's settling currents stay below 0.5% of it)."""
import glob
import os
import tomllib

import h5py
import numpy as np

import gftest



def time_of(path):
    with h5py.File(path, "r") as h:
        return float(h.attrs["time"])


def ramp_distance(t, ramp):
    """How far (in seconds at full speed) a solid with `ramp` has moved by t:
    the integral of the smoothstep start (src/solids/solids.hpp)."""
    if ramp <= 0:
        return t
    if t >= ramp:
        return t - 0.5 * ramp
    x = t / ramp
    return ramp * x**3 * (1 - 0.5 * x)


def body_frame(x, pivot, w, t):
    """Positions at time t in the frame of a solid turning at w about pivot."""
    wn = np.linalg.norm(w)
    if wn == 0:
        return x
    k, a = w / wn, -wn * t
    v = x - pivot
    return pivot + np.cos(a) * v + np.sin(a) * np.cross(k, v) + (1 - np.cos(a)) * np.outer(v @ k, k)


args = gftest.parse_args()
c = gftest.Checks()
for scene in sorted(glob.glob(os.path.join(args.scenes, "*.toml"))):
    name = os.path.splitext(os.path.basename(scene))[0]
    out = gftest.fresh_dir(os.path.join(args.work, "smoke_" + name))
    with open(scene, "rb") as f:
        size = tomllib.load(f)["domain"]["size"]
    # Cubic boxes at 20^3; other shapes (the validation tank) as they are.
    cells = ["domain.cells=[20,20,20]"] if len(set(size)) == 1 else []
    r = gftest.run(args, 2, scene, cells + ["time.end=0.6", "time.fps=10", f"output.folder={out}"], check=False,
                   timeout=600)
    c.check(r.returncode == 0, f"{name}: exit 0 (got {r.returncode}: {r.stderr.strip()[-300:]!r})")
    if r.returncode != 0:
        continue
    frames = sorted(glob.glob(os.path.join(out, "frame_*.h5")))
    c.check(len(frames) == 7, f"{name}: 7 frames written ({len(frames)})")
    e0 = m0 = None
    for path in frames:
        with h5py.File(path, "r") as h:
            x = h["particles/position"][:]
            v = h["particles/velocity"][:]
            m = h["particles/mass"][:]
            text = h.attrs["scene"]
            sc = tomllib.loads(text.decode() if isinstance(text, bytes) else text)
        f = os.path.basename(path)
        c.check(np.all(np.isfinite(x)) and np.all(np.isfinite(v)), f"{name} {f}: finite positions and velocities")
        g = np.array(sc.get("physics", {}).get("gravity", [0.0, -9.81, 0.0]))
        size = np.array(sc["domain"]["size"])
        ke = 0.5 * float(np.sum(m * np.sum(v * v, axis=1)))
        pe = -float(np.sum(m * (x @ g)))
        mass = float(np.sum(m))
        if e0 is None:
            e0, pe0, m0 = ke, pe, mass
        # Total mass: the same particles' masses summed in another order (and
        # the sheet stage's exact /3, *2/3 moves): 1e-12 relative.
        c.check(abs(mass - m0) <= 1e-12 * m0, f"{name} {f}: total mass {mass!r} = {m0!r}")
        released = max(pe0 - pe, 0.0)
        floor = 0.5 * m0 * (0.01 * np.sqrt(np.linalg.norm(g) * size.max())) ** 2
        moving = "moving_solids" in sc.get("effects", [])
        if not moving:  # a moving solid does work on the water
            c.check(ke <= e0 + 1.05 * released + floor,
                    f"{name} {f}: KE {ke:.4g} <= KE0 {e0:.4g} + released {released:.4g} + floor {floor:.2g}")
        c.check(bool(np.all((x >= 0) & (x <= size))), f"{name} {f}: inside the domain")
        inside = np.zeros(len(x), bool)
        t = time_of(path)
        for b in sc.get("solid", {}).get("box", []):
            lo, hi = np.array(b["min"]), np.array(b["max"])
            xb = x
            if moving:  # the box's own frame at time t (its placement at t = 0)
                v = np.array(b.get("velocity", [0.0, 0.0, 0.0]))
                w = np.array(b.get("angular_velocity", [0.0, 0.0, 0.0]))
                piv = np.array(b.get("pivot", list(0.5 * (lo + hi))))
                moved = ramp_distance(t, b.get("ramp", 0.0))
                xb = body_frame(x - v * moved, piv, w, moved)
            inside |= np.all((xb > lo) & (xb < hi), axis=1)
        for s in sc.get("solid", {}).get("sphere", []):
            moved = ramp_distance(t, s.get("ramp", 0.0))
            cen = np.array(s["center"]) + (np.array(s.get("velocity", [0.0, 0.0, 0.0])) * moved if moving else 0.0)
            inside |= np.linalg.norm(x - cen, axis=1) < s["radius"]
        c.check(not inside.any(), f"{name} {f}: no particle inside a solid ({int(inside.sum())})")
c.finish()
