"""Every bad scene or override stops before the run with exit status 2, a
message naming the file and the key, no crash and nothing in the output folder."""
import os

import gftest

args = gftest.parse_args()
work = os.path.join(args.work, "bad_scenes")
os.makedirs(work, exist_ok=True)
base = os.path.join(args.scenes, "dam_break.toml")
c = gftest.Checks()

def case(name, scene, overrides, expect_in, petsc=()):
    out = gftest.fresh_dir(os.path.join(work, name))
    r = gftest.run(args, 1, scene, list(overrides) + [f"output.folder={out}"], petsc, check=False)
    msg = r.stderr
    c.check(r.returncode == 2, f"{name}: exit status 2 (got {r.returncode})")
    for e in expect_in:
        c.check(e in msg, f"{name}: message names {e!r}: {msg.strip()[:200]!r}")
    c.check("PETSC ERROR" not in msg and "Segmentation" not in msg and "MPI_ABORT" not in msg, f"{name}: no crash")
    c.check(not os.path.exists(out) or not os.listdir(out), f"{name}: no output written")

def scene_file(name, text):
    path = os.path.join(work, name + ".toml")
    with open(path, "w") as f:
        f.write(text)
    return path

case("unknown_key", base, ["time.speed=2"], ["dam_break.toml", "unknown key 'time.speed'"])
case("wrong_type", base, ["time.cfl=\"fast\""], ["key 'time.cfl'", "expected a number"])
case("out_of_range", base, ["flip.flip_ratio=1.5"], ["key 'flip.flip_ratio'", "[0, 1]"])
case("bad_kernel", base, ["flip.kernel=cubic"], ["key 'flip.kernel'", "\"sharp\""])
case("non_cubic_cells", base, ["domain.cells=[40,20,40]"], ["key 'domain.cells'", "cubic"])
case("block_outside", base, ["fluid.block=[{min=[0.0,0.0,0.0],max=[1.5,0.5,1.0]}]"], ["key 'fluid.block[0]'", "inside the domain"])
case("bad_override", base, ["time.end"], ["unexpected argument 'time.end'", "key=value"])
case("override_not_a_table", base, ["time.end.x=1"], ["override 'time.end.x=1'", "not a table"])
case("missing_file", os.path.join(work, "does_not_exist.toml"), [], ["does_not_exist.toml", "cannot open"])
case("invalid_toml", scene_file("invalid", "name = \"x\"\n[domain\n"), [], ["invalid.toml", "not valid TOML"])
case("missing_domain", scene_file("nodomain", "name = \"x\"\n[[fluid.block]]\nmin=[0,0,0]\nmax=[1,1,1]\n"), [], ["key 'domain'"])
# A fluid block entirely inside a solid box gives no particle and no liquid cell.
case("zero_liquid", base, ["solid.box=[{min=[0.0,0.0,0.0],max=[0.5,0.75,1.0]}]"], ["key 'fluid'", "zero liquid cells"])
case("unknown_effect", base, ['effects=["foam"]'], ["key 'effects'", "\"thin_sheets\""])
case("sheets_without_effect", base, ["effects=[]", "sheets.alpha2=0.3"], ["key 'sheets'", "thin_sheets"])
case("moving_without_effect", base, ['solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],angular_velocity=[0.0,1.0,0.0]}]'],
     ["key 'solid.box[0]'", "moving_solids"])
case("moving_effect_nothing_moves", base, ['effects=["moving_solids"]'], ["key 'effects'", "no solid that moves"])
case("keyframes_out_of_order", base, ['effects=["moving_solids"]',
     'solid.box=[{min=[0.5,0.0,0.4],max=[0.6,0.3,0.6],keyframes=[{time=1.0},{time=0.5,angle=10.0}]}]'],
     ["key 'solid.box[0].keyframes[1].time'", "later than the keyframe before"])
case("unknown_profile", base, ["profile=huge"], ["key 'profile'", "[profiles.huge]"])
case("volume_shift_range", base, ["volume.max_shift=0"], ["key 'volume.max_shift'", "(0, 1]"])
case("volume_every_type", base, ["volume.every=1.5"], ["key 'volume.every'", "an integer"])
case("surface_table_without_effect", base, ["effects=[]", "surface.factor=2"], ["key 'surface'", "effects = [\"surface\""])
case("surface_factor_range", base, ['effects=["surface"]', "surface.factor=0"], ["key 'surface.factor'", "[1, 8]"])
case("ghost_without_sheets", base, ['effects=["ghost_mass"]'], ["key 'effects'", "\"ghost_mass\" needs effect \"thin_sheets\""])
case("sheet_alpha_range", base, ['effects=["thin_sheets"]', "sheets.alpha7=0.9"], ["key 'sheets.alpha7'"])
case("bad_option_value", base, [], ["option -pressure_theta_min", "(0, 1]"], ["-pressure_theta_min", "2"])
c.finish()
