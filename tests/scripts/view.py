"""Looking at a run (docs/output.md, "Looking at a run"): a small sphere drop
with the surface and the pressure grid on 2 ranks writes <name>.pvsm, and
(a) ParaView loads it with the run's sources reading the run's files, the
particles at the last time step as many as stats.csv counts, speed = |velocity|
colouring them and a surface with points; (b) scripts/view --png renders a
picture of the expected size that is not one flat colour; (c) --movie renders
one PNG per frame (and an MP4 where ffmpeg is); (d) a folder that is not a
run's output exits 2 naming it; (e) the run's last line names the folder and
the command that shows it, and a run without frames names stats.csv only and
writes no state."""
import glob
import importlib.machinery
import importlib.util
import json
import os
import shutil
import struct
import subprocess
import zlib

import numpy as np

import gftest

args = gftest.parse_args()
root = os.path.dirname(args.scenes)
view = os.path.join(root, "scripts", "view")
loader = importlib.machinery.SourceFileLoader("render_scene", os.path.join(root, "scripts", "render_scene"))
spec = importlib.util.spec_from_loader("render_scene", loader)
render_scene = importlib.util.module_from_spec(spec)
loader.exec_module(render_scene)
c = gftest.Checks()


def read_png(path):
    """The pixels of an 8-bit RGB or RGBA PNG (what VTK writes), as an
    (h, w, channels) array: enough of the format to need no imaging package."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and colour in (2, 6) and interlace == 0, f"{path}: an unexpected PNG kind"
            ch = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, w * ch + 1)
    out = np.zeros((h, w * ch), dtype=np.int32)
    for y in range(h):  # undo each row's filter (PNG spec, section 9)
        f, line = raw[y, 0], raw[y, 1:].astype(np.int32)
        up = out[y - 1] if y else np.zeros(w * ch, dtype=np.int32)
        if f == 0:
            out[y] = line
        elif f == 2:
            out[y] = (line + up) % 256
        else:
            row = np.zeros(w * ch, dtype=np.int32)
            for x in range(w * ch):
                left = row[x - ch] if x >= ch else 0
                ul = up[x - ch] if x >= ch else 0
                if f == 1:
                    p = left
                elif f == 3:
                    p = (left + up[x]) // 2
                else:  # Paeth
                    pa, pb, pc = abs(up[x] - ul), abs(left - ul), abs(left + up[x] - 2 * ul)
                    p = left if pa <= pb and pa <= pc else (up[x] if pb <= pc else ul)
                row[x] = (line[x] + p) % 256
            out[y] = row
    return out.reshape(h, w, ch)[:, :, :3]


def not_flat(c, path, what, size=(1280, 720)):
    """A picture of `size` of which a fair share differs from the background,
    with the particles' speed colours in it: strongly coloured pixels left
    of the legend (the background, the outline and the translucent surface
    are greyish; the particles hidden, under 0.1% of them are coloured)."""
    img = read_png(path)
    c.check(img.shape[1] == size[0] and img.shape[0] == size[1], f"{what}: {img.shape[1]}x{img.shape[0]} pixels")
    background = img[0, -1]  # the upper right corner: the view's background, no label there
    differ = float(np.mean(np.any(img != background, axis=2)))
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    c.check(differ >= 0.02 and colours >= 50,
            f"{what}: {differ:.1%} of the pixels differ from the background, {colours} colours")
    body = img[:, :int(0.85 * img.shape[1])]
    coloured = float(np.mean(body.max(axis=2) - body.min(axis=2) > 100))
    c.check(coloured >= 0.01, f"{what}: {coloured:.1%} of the pixels left of the legend are speed colours")


# The run: 16^3, 0.2 s at 30 frames/s (frames 0-6), the surface and the pressure.
out = gftest.fresh_dir(os.path.join(args.work, "view_sphere_drop"))
scene = os.path.join(args.scenes, "sphere_drop.toml")
r = gftest.run(args, 2, scene, ["domain.cells=[16,16,16]", "time.end=0.2", 'effects=["surface"]',
                                'output.grid=["pressure"]', f"output.folder={out}"])
rows = gftest.read_stats(out)
frames = len(rows)
pvsm = os.path.join(out, "sphere_drop.pvsm")
c.check(os.path.exists(pvsm), f"the run wrote {pvsm}")
c.check("sphere_drop.pvsm" in open(os.path.join(out, "ghostflip-manifest.txt")).read().split(),
        "the manifest lists the state (a rerun removes it)")

# (e) The last line says where the output is and how to see it.
last = r.stdout.strip().splitlines()[-1]
c.check(last == f"  output: {out} (frames 0-{frames - 1}, stats.csv); see it: scripts/view {out}  "
        f"(or: paraview --state {pvsm})", f"the last line names the folder and the command: {last!r}")
bare = gftest.fresh_dir(os.path.join(args.work, "view_no_frames"))
r2 = gftest.run(args, 1, scene, ["domain.cells=[16,16,16]", "time.end=0.05", "output.frames=false",
                                 f"output.folder={bare}"])
last2 = r2.stdout.strip().splitlines()[-1]
c.check(last2 == f"  output: {bare} (stats.csv; no frames: output.frames = false)",
        f"without frames, the last line names stats.csv only: {last2!r}")
c.check(not glob.glob(os.path.join(bare, "*.pvsm")), "without frames, no state")

# (a) ParaView loads the state: the sources, their files, the count, the colouring.
probe = f"""
import json
from paraview.simple import *
LoadState({pvsm!r})
res = {{'sources': {{k[0]: s.GetXMLName() for k, s in GetSources().items()}}}}
tk = GetTimeKeeper(); times = list(tk.TimestepValues)
t = times[-1]
res['times'] = times
GetAnimationScene().AnimationTime = t
p = FindSource('particles'); sp = FindSource('speed'); su = FindSource('liquid surface'); g = FindSource('grid')
res['particles_file'] = list(p.FileNames)
res['surface_file'] = str(su.FileName) if su else None
res['grid_file'] = list(g.FileNames) if g else None
res['function'] = str(sp.Function)
sp.UpdatePipeline(t)
info = sp.GetDataInformation()
res['points'] = info.GetNumberOfPoints()
res['speed_range'] = list(sp.PointData['speed'].GetRange()) if 'speed' in sp.PointData.keys() else None
res['velocity_norm'] = list(sp.PointData['velocity'].GetRange(-1))
su.UpdatePipeline(t); res['surface_points'] = su.GetDataInformation().GetNumberOfPoints()
g.UpdatePipeline(t); res['grid_arrays'] = list(g.CellData.keys())
v = GetRenderViews()[0]
d = GetDisplayProperties(sp, v)
res['colour'] = list(d.ColorArrayName); res['representation'] = d.SMProxy.GetProperty('Representation').GetElement(0); res['shown'] = int(d.Visibility)
res['lut'] = d.LookupTable is not None and d.LookupTable.SMProxy == GetColorTransferFunction('speed').SMProxy
res['surface_shown'] = int(GetDisplayProperties(su, v).Visibility)
json.dump(res, open({os.path.join(args.work, 'view_probe.json')!r}, 'w'))
"""
result = os.path.join(args.work, "view_probe.json")
if os.path.exists(result):
    os.unlink(result)
try:
    render_scene.run_pvbatch(probe, result)
    res = json.load(open(result))
except SystemExit as e:  # the state does not load, or a source is missing
    c.check(False, f"ParaView loads the state and its sources: {str(e)[-1500:]}")
    c.finish()
print("probe:", {k: v for k, v in res.items() if k != "times"})
src = res["sources"]
c.check(src.get("particles") == "XdmfReader" and src.get("speed") == "Calculator" and
        src.get("liquid surface") == "PVDReader" and src.get("grid") == "XdmfReader",
        f"the state's sources: {sorted(src.items())}")
c.check(res["particles_file"] == [os.path.join(out, "sphere_drop.xmf")], f"particles read {res['particles_file']}")
c.check(res["surface_file"] == os.path.join(out, "surface.pvd"), f"surface read {res['surface_file']}")
c.check(res["grid_file"] == [os.path.join(out, "sphere_drop_grid.xmf")] and "pressure" in res["grid_arrays"],
        f"grid read {res['grid_file']} with {res['grid_arrays']}")
c.check(len(res["times"]) == frames and abs(res["times"][-1] - float(rows[-1]["time"])) < 1e-9,
        f"the time series: {len(res['times'])} times to {res['times'][-1]:.4g} s, as stats.csv's {frames} frames")
c.check(res["points"] == int(rows[-1]["particles"]),
        f"particles at the last time step: {res['points']} (stats.csv: {rows[-1]['particles']})")
top = float(rows[-1]["max_speed"])
c.check(res["function"] == "mag(velocity)" and res["speed_range"] is not None and
        abs(res["speed_range"][1] - top) <= 1e-6 * top and abs(res["velocity_norm"][1] - top) <= 1e-6 * top,
        f"speed = |velocity|: its largest {res['speed_range'] and res['speed_range'][1]} is stats.csv's max_speed {top}")
c.check(res["surface_points"] > 0, f"the surface has {res['surface_points']} points")
c.check(res["colour"] == ["POINTS", "speed"] and res["lut"] and res["representation"] == "Points" and res["shown"],
        f"the particles are shown as points coloured by speed: {res['colour']}, {res['representation']}")
c.check(res["surface_shown"] == 1, "the surface is shown")

# (b) One frame offscreen.
png = os.path.join(args.work, "view_last.png")
if os.path.exists(png):
    os.unlink(png)
r = subprocess.run([view, out, "--png", png], capture_output=True, text=True)
c.check(r.returncode == 0 and os.path.exists(png), f"scripts/view --png exits {r.returncode}: {r.stdout.strip()!r} "
        f"{r.stderr.strip()[-400:]!r}")
if os.path.exists(png):
    not_flat(c, png, "the --png picture")

# (c) Every frame, and the MP4 where ffmpeg is.
movie = os.path.join(out, "movie")
r = subprocess.run([view, out, "--movie"], capture_output=True, text=True)
pngs = sorted(glob.glob(os.path.join(movie, "frame_*.png")))
c.check(r.returncode == 0 and len(pngs) == frames,
        f"scripts/view --movie exits {r.returncode} with {len(pngs)} PNGs for {frames} frames: {r.stdout.strip()!r} "
        f"{r.stderr.strip()[-400:]!r}")
if pngs:
    not_flat(c, pngs[0], "the movie's first frame")
mp4 = os.path.join(out, "sphere_drop.mp4")
if shutil.which("ffmpeg"):
    ok = os.path.exists(mp4) and os.path.getsize(mp4) > 1000
    if ok and shutil.which("ffprobe"):
        p = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                            "stream=nb_read_frames,width,height", "-of", "csv=p=0", mp4], capture_output=True, text=True)
        c.check(p.stdout.strip() == f"1280,720,{frames}", f"the MP4: width, height, frames {p.stdout.strip()}")
    c.check(ok and mp4 in r.stdout, f"scripts/view --movie wrote and named {mp4}")
else:
    print("SKIP the MP4: ffmpeg is not installed (the movie is the PNG frames only)")
    c.check("ffmpeg not found" in r.stdout, "without ffmpeg, scripts/view says the movie is PNG frames only")

# (d) Folders that are not a run's output: exit 2, naming the folder.
empty = gftest.fresh_dir(os.path.join(args.work, "view_not_a_run"))
os.makedirs(empty)
for folder in (empty, bare, os.path.join(args.work, "view_no_such_folder")):
    r = subprocess.run([view, folder, "--png"], capture_output=True, text=True)
    c.check(r.returncode == 2 and folder in r.stderr,
            f"scripts/view {os.path.basename(folder)} exits {r.returncode}: {r.stderr.strip()!r}")
c.finish()
