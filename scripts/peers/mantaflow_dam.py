# A dam break for mantaflow (github.com/tum-pbs/mantaflow), the peer that
# scripts/compare_mantaflow runs side by side with ghostflip. Run by
# mantaflow's own interpreter:
#   manta scripts/peers/mantaflow_dam.py KEY=VALUE ...
# Keys (SI units; the defaults are the reference dam break):
#   size=LX,LY,LZ    box in metres                  (1,1,1)
#   cells=NX,NY,NZ   cells inside the walls         (64,64,64)
#   block=X,Y,Z      water block from the origin    (0.25,0.5,1)
#   end=T            simulated seconds              (1)
#   fps=F            frames per second              (25)
#   cfl=C            cells per step at the fastest  (1.5, mantaflow's examples)
#   tol=E            pressure CG accuracy           (1e-3, mantaflow's default)
#   flip=R           FLIP ratio                     (0.97, mantaflow's examples)
#   max_dt=S         the longest step, in seconds   (the frame's length, as
#                    mantaflow's examples); the loop advects before it adds
#                    gravity, so from rest the first step (as long as this,
#                    the velocity being zero) moves nothing
#   randomness=R     seeding jitter, in cells        (0.05, mantaflow's examples);
#                    its random stream's seed is fixed, so another value is
#                    another sample of the same seeding
#   measure=DIR      write each frame's particles to DIR/frame_NNNN.txt
#                    (mantaflow's text format, positions in cells, with the
#                    time in DIR/times.txt) for scripts/compare_mantaflow
# The pipeline is mantaflow's FLIP as its examples run it: RK4 advection in
# the grid, trilinear P2G, the particle level set for the ghost-fluid free
# surface (second order), MIC-preconditioned CG, particle resampling between
# 1 and 2 times 2^3 per cell, FLIP/PIC blend. Walls are one cell of obstacle
# around the box (the faces between it and the box are the box's walls).
import sys
import time

from manta import *

args = dict(a.split("=", 1) for a in sys.argv[1:] if "=" in a)
def vec(key, default):
    return [float(v) for v in args.get(key, default).split(",")]
size = vec("size", "1,1,1")
cells = [int(v) for v in vec("cells", "64,64,64")]
block = vec("block", "0.25,0.5,1")
t_end = float(args.get("end", "1"))
fps = float(args.get("fps", "25"))
measure = args.get("measure")
dx = size[0] / cells[0]
for d in range(3):
    if abs(size[d] / cells[d] - dx) > 1e-9 * dx:
        raise SystemExit("mantaflow_dam.py: cells must be cubes (size / cells equal on every axis)")

gs = vec3(cells[0] + 2, cells[1] + 2, cells[2] + 2)
s = Solver(name="main", gridSize=gs, dim=3)
s.cfl = float(args.get("cfl", "1.5"))
s.frameLength = 1.0 / fps
s.timestepMin = 1e-6
s.timestepMax = float(args.get("max_dt", s.frameLength))
s.timestep = s.frameLength
gravity = -9.81 / dx  # cells / s^2: positions are in cells, time in seconds

flags = s.create(FlagGrid)
phi = s.create(LevelsetGrid)
vel = s.create(MACGrid)
vel_old = s.create(MACGrid)
pressure = s.create(RealGrid)
weight = s.create(VecGrid)
pp = s.create(BasicParticleSystem)
pvel = pp.create(PdataVec3)
pindex = s.create(ParticleIndexSystem)
gpi = s.create(IntGrid)

flags.initDomain(boundaryWidth=0)
water = s.create(Box, p0=vec3(1, 1, 1), p1=vec3(1 + block[0] / dx, 1 + block[1] / dx, 1 + block[2] / dx))
phi.copyFrom(water.computeLevelset())
flags.updateFromLevelset(phi)
sampleLevelsetWithParticles(phi=phi, flags=flags, parts=pp, discretization=2,
                            randomness=float(args.get("randomness", "0.05")))

out = open(measure + "/times.txt", "w") if measure else None
def record():
    pp.save("%s/frame_%04d.txt" % (measure, s.frame))
    out.write("%d %.9f %.9g\n" % (s.frame, s.timeTotal, dx))
    out.flush()

if out:
    record()
start = time.time()
steps = 0
frame = s.frame
while s.timeTotal < t_end - 1e-9:
    s.adaptTimestep(vel.getMaxAbs())
    pp.advectInGrid(flags=flags, vel=vel, integrationMode=IntRK4, deleteInObstacle=False)
    mapPartsToMAC(vel=vel, flags=flags, velOld=vel_old, parts=pp, partVel=pvel, weight=weight)
    extrapolateMACFromWeight(vel=vel, distance=2, weight=weight)
    markFluidCells(parts=pp, flags=flags)
    gridParticleIndex(parts=pp, flags=flags, indexSys=pindex, index=gpi)
    unionParticleLevelset(pp, pindex, flags, gpi, phi, 1.0)
    extrapolateLsSimple(phi=phi, distance=4, inside=True)
    addGravityNoScale(flags=flags, vel=vel, gravity=vec3(0, gravity, 0))
    setWallBcs(flags=flags, vel=vel)
    solvePressure(flags=flags, vel=vel, pressure=pressure, phi=phi, cgAccuracy=float(args.get("tol", "1e-3")))
    setWallBcs(flags=flags, vel=vel)
    pvel.setSource(vel, isMAC=True)
    adjustNumber(parts=pp, vel=vel, flags=flags, minParticles=8, maxParticles=16, phi=phi, radiusFactor=1.0)
    extrapolateMACSimple(flags=flags, vel=vel)
    flipVelocityUpdate(vel=vel, velOld=vel_old, flags=flags, parts=pp, partVel=pvel,
                       flipRatio=float(args.get("flip", "0.97")))
    s.step()
    steps += 1
    if out and s.frame != frame:
        record()
    frame = s.frame
print("mantaflow_dam: %d steps, %.3f s simulated, %.2f s wall, %d particles"
      % (steps, s.timeTotal, time.time() - start, pp.pySize()))
