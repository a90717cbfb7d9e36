#!/usr/bin/env bash
# Feeds the cloudfit CLI hostile inputs and prints a markdown table of what it did with each:
# exit code, the first lines of stderr, wall time and peak memory.
#
# Usage: scripts/robustness.sh [path/to/cloudfit] > table.md
# Needs python3 (standard library only) to build the bad files and GNU time at /usr/bin/time.
# Every file is built in a fresh temporary directory that is removed at the end.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${1:-$ROOT/target/release/cloudfit}"
BIN="$(realpath "$BIN")"
CUMULUS="$ROOT/testdata/cumulus"
VDB="$ROOT/testdata/vdb"
# Seconds before a run counts as a hang (it is killed at HARD_LIMIT).
HANG_S=10
HARD_LIMIT=60
# Peak resident memory above which a run is flagged.
MEM_LIMIT_KB=$((1024 * 1024))

T="$(mktemp -d)"
trap 'rm -rf "$T"' EXIT
cd "$T"
cp "$CUMULUS"/{scene.json,truth.json,photo.png,mask.png,volume.npy} .

# ---- Build the bad files -------------------------------------------------------------------
python3 - "$VDB" <<'PY'
import json, struct, sys, zlib, shutil

vdb_dir = sys.argv[1]
good = open("volume.npy", "rb").read()

def npy(shape, values=None, descr="<f4", fortran=False, raw_header=None):
    if raw_header is None:
        raw_header = "{'descr': '%s', 'fortran_order': %s, 'shape': %s, }" % (
            descr, fortran, tuple(shape))
    header = raw_header.encode("latin1")
    pad = 64 - (10 + len(header) + 1) % 64
    header += b" " * pad + b"\n"
    out = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header
    if values is not None:
        out += struct.pack("<%df" % len(values), *values)
    return out

def write(name, data):
    open(name, "wb").write(data)

def flip(data, offset, bit=0x10):
    b = bytearray(data)
    b[offset] ^= bit
    return bytes(b)

# .npy
write("trunc_header.npy", good[:40])
write("trunc_data.npy", good[: len(good) // 2])
write("flip_magic.npy", flip(good, 1))
write("flip_header_len.npy", flip(good, 9, 0x01))
write("flip_shape.npy", good.replace(b"'shape': (", b"'shape': ((", 1))
write("flip_data_exponent.npy", flip(good, len(good) - 1, 0x7F))
write("wrong_magic.npy", b"NOTNUMPY" + good[8:])
write("huge_dims.npy", npy((100000, 100000, 100000), [1.0] * 8))
write("huge_dims_overflow.npy", npy((2**62, 2**62, 4), [1.0] * 8))
write("zero_dims.npy", npy((0, 4, 4), []))
write("two_dims.npy", npy((4, 4), [1.0] * 16))
write("nan.npy", npy((2, 2, 2), [1.0] * 7 + [float("nan")]))
write("inf.npy", npy((2, 2, 2), [1.0] * 7 + [float("inf")]))
write("negative.npy", npy((2, 2, 2), [1.0] * 7 + [-1.0]))
write("all_zero.npy", npy((2, 2, 2), [0.0] * 8))
write("int_dtype.npy", npy((2, 2, 2), [0.0] * 8, descr="<i4"))
write("big_endian.npy", npy((2, 2, 2), None, descr=">f4") + struct.pack(">8f", *[1.0] * 8))
write("fortran.npy", npy((2, 2, 2), [1.0] * 8, fortran=True))
write("garbage_header.npy", npy(None, [1.0] * 8, raw_header="{'descr': <f4, shape: ((("))
write("empty.npy", b"")

# .vol (Mitsuba)
def vol(res, values, magic=b"VOL\x03", encoding=1, channels=1, bbox=(0, 0, 0, 1, 1, 1)):
    head = magic + struct.pack("<iiiii", encoding, res[0], res[1], res[2], channels)
    return head + struct.pack("<6f", *bbox) + struct.pack("<%df" % len(values), *values)

good_vol = vol((4, 4, 4), [0.5] * 64)
write("good.vol", good_vol)
write("trunc_header.vol", good_vol[:30])
write("trunc_data.vol", good_vol[:100])
write("flip_res.vol", flip(good_vol, 10, 0x40))
write("wrong_magic.vol", vol((4, 4, 4), [0.5] * 64, magic=b"LOV\x03"))
write("wrong_version.vol", vol((4, 4, 4), [0.5] * 64, magic=b"VOL\x02"))
write("huge_dims.vol", vol((100000, 100000, 100000), [0.5] * 8))
write("negative_dims.vol", vol((-4, 4, 4), [0.5] * 64))
write("zero_dims.vol", vol((0, 4, 4), []))
write("nan.vol", vol((2, 2, 2), [0.5] * 7 + [float("nan")]))
write("negative.vol", vol((2, 2, 2), [0.5] * 7 + [-0.5]))
write("three_channels.vol", vol((2, 2, 2), [0.5] * 24, channels=3))
write("nan_bbox.vol", vol((2, 2, 2), [0.5] * 8, bbox=(0, 0, 0, float("nan"), 1, 1)))
write("flat_bbox.vol", vol((2, 2, 2), [0.5] * 8, bbox=(0, 0, 0, 0, 1, 1)))

# .vdb (OpenVDB)
vdb = open(vdb_dir + "/zip.vdb", "rb").read()
write("good.vdb", vdb)
write("trunc_header.vdb", vdb[:20])
write("trunc_half.vdb", vdb[: len(vdb) // 2])
write("trunc_last.vdb", vdb[:-1])
write("wrong_magic.vdb", b"\x00" * 8 + vdb[8:])
write("flip_version.vdb", flip(vdb, 8, 0x40))
for off in (64, 200, len(vdb) // 3, len(vdb) // 2, len(vdb) - 100):
    write("flip_at_%d.vdb" % off, flip(vdb, off, 0xFF))
shutil.copy(vdb_dir + "/level_set.vdb", "level_set.vdb")
shutil.copy(vdb_dir + "/vector_only.vdb", "vector_only.vdb")
shutil.copy(vdb_dir + "/empty.vdb", "empty.vdb")
# Found by fuzz_vdb: 12 KB whose active box (about 767 x 511 x 895 voxels) is densified.
shutil.copy(vdb_dir + "/../../fuzz/regressions/vdb_large_active_box.vdb", "large_active_box.vdb")
# Found by fuzz_vdb with -ignore_ooms: 20 KB that densify to about 4.7 GB.
shutil.copy(vdb_dir + "/../../fuzz/regressions/vdb_larger_active_box.vdb", "larger_active_box.vdb")

# Scenes and params
scene = json.load(open("scene.json"))
scene["volume"]["path"] = "volume.npy"

def scene_variant(name, edit):
    s = json.loads(json.dumps(scene))
    edit(s)
    json.dump(s, open(name, "w"))

scene_variant("scene_unknown_top.json", lambda s: s.update(wind=[1, 2, 3]))
scene_variant("scene_unknown_camera.json", lambda s: s["camera"].update(zoom=2))
scene_variant("scene_missing_camera.json", lambda s: s.pop("camera"))
scene_variant("scene_missing_sun_dir.json", lambda s: s["sun"].pop("direction"))
scene_variant("scene_width_string.json", lambda s: s["camera"].update(width="160"))
scene_variant("scene_width_float.json", lambda s: s["camera"].update(width=160.5))
scene_variant("scene_width_zero.json", lambda s: s["camera"].update(width=0))
scene_variant("scene_width_huge.json", lambda s: s["camera"].update(width=10**9, height=10**9))
scene_variant("scene_fov_180.json", lambda s: s["camera"].update(fov_y_deg=180))
scene_variant("scene_up_parallel.json", lambda s: s["camera"].update(up=[0, 0, 1]))
scene_variant("scene_sun_zero.json", lambda s: s["sun"].update(direction=[0, 0, 0]))
scene_variant("scene_sun_negative_color.json", lambda s: s["sun"].update(color=[-1, 1, 1]))
scene_variant("scene_density_scale_negative.json", lambda s: s["volume"].update(density_scale=-1))
scene_variant("scene_density_scale_infinity.json", lambda s: s["volume"].update(density_scale=1e308 * 10))
scene_variant("scene_density_scale_1e38.json", lambda s: s["volume"].update(density_scale=1e38))
scene_variant("scene_volume_near_f32_max.json", lambda s: s["volume"].update(path="flip_data_exponent.npy"))
scene_variant("scene_volume_missing.json", lambda s: s["volume"].update(path="nowhere.npy"))
scene_variant("scene_volume_nan.json", lambda s: s["volume"].update(path="nan.npy"))
scene_variant("scene_volume_huge.json", lambda s: s["volume"].update(path="huge_dims.npy"))
scene_variant("scene_volume_zero.json", lambda s: s["volume"].update(path="all_zero.npy"))
scene_variant("scene_volume_self.json", lambda s: s["volume"].update(path="scene_volume_self.json"))
scene_variant("scene_sky_photo.json", lambda s: s.update(sky="photo"))
scene_variant("scene_distance_negative.json", lambda s: s["atmosphere"].update(distance=-1))
open("scene_not_json.json", "w").write('{"volume": {"path": "volume.npy",')
open("scene_deep.json", "w").write("[" * 100000 + "]" * 100000)
open("scene_empty.json", "w").write("")
open("scene_bom.json", "w", encoding="utf-8-sig").write(json.dumps(scene))
# Python's "utf-16" writes a byte order mark, as Windows Notepad's "Unicode" does.
open("scene_utf16.json", "w", encoding="utf-16").write(json.dumps(scene))
open("scene_latin1.json", "wb").write(b'{"volume": "\xff\xfe"}')
# The JSON text 1e999 (inf after parsing) cannot come from json.dump; write it by hand.
open("scene_sun_color_inf.json", "w").write(
    json.dumps(scene).replace('"color": [1.0', '"color": [1e999', 1))

params = json.load(open("truth.json"))

def params_variant(name, edit):
    p = dict(params)
    edit(p)
    json.dump(p, open(name, "w"))

params_variant("params_unknown.json", lambda p: p.update(phase=0.8))
params_variant("params_missing.json", lambda p: p.pop("albedo"))
params_variant("params_string.json", lambda p: p.update(extinction="0.5"))
params_variant("params_negative.json", lambda p: p.update(extinction=-0.5))
params_variant("params_air_two.json", lambda p: p.update(air_extinction=[1, 2]))
params_variant("params_null.json", lambda p: p.update(ambient=None))
params_variant("params_huge.json", lambda p: p.update(extinction=1e300, albedo=1e300))
open("params_inf.json", "w").write(
    '{"extinction": 1e999, "albedo": 0.5, "ambient": 0.2, "air_extinction": [1, 1, 1]}')
open("params_array.json", "w").write("[1, 2, 3]")
open("params_bom.json", "w", encoding="utf-8-sig").write(json.dumps(params))
open("params_latin1.json", "wb").write(b'{"extinction": 0.5, "albedo": "\xe9"}')

# PNG images written by hand (zlib, filter 0).
def png(name, width, height, channels, pixel):
    color_type = {1: 0, 3: 2}[channels]
    rows = b"".join(b"\x00" + bytes(pixel(x, y) for x in range(width) for _ in range(channels))
                    for y in range(height))
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, color_type, 0, 0, 0)
    open(name, "wb").write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
                           + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))

png("mask_black.png", 160, 120, 1, lambda x, y: 0)
png("mask_white.png", 160, 120, 1, lambda x, y: 255)
png("mask_small.png", 80, 60, 1, lambda x, y: 255)
png("photo_square.png", 120, 120, 3, lambda x, y: (x * 2 + y) % 256)
png("photo_black.png", 160, 120, 3, lambda x, y: 0)
png("photo_huge_header.png", 1, 1, 3, lambda x, y: 0)
# A 100000 x 100000 PNG header in front of a tiny IDAT.
data = bytearray(open("photo_huge_header.png", "rb").read())
data[16:24] = struct.pack(">II", 100000, 100000)
crc = zlib.crc32(bytes(data[12:29]))
data[29:33] = struct.pack(">I", crc)
open("photo_huge_header.png", "wb").write(bytes(data))
photo = open("photo.png", "rb").read()
write("photo_trunc.png", photo[: len(photo) // 2])
write("mask_garbage.png", b"this is not a png at all")
write("mask_empty.png", b"")
shutil.copy("scene.json", "scene_copy.json")
PY

for f in photo.png mask.png scene_copy.json truth.json volume.npy; do cp "$f" "$f.orig"; done

# ---- Run the cases ---------------------------------------------------------------------------
OPEN=()

# run_case LABEL ARGS...: runs the CLI with ARGS and prints one table row.
run_case() {
    local label="$1"
    shift
    local rc=0
    /usr/bin/time -f "%e %M" -o time.txt timeout "$HARD_LIMIT" "$BIN" "$@" >stdout.txt 2>stderr.txt || rc=$?
    local wall mem
    read -r wall mem < <(tail -n 1 time.txt)
    local message
    # The error lines when there are any (estimate prints its progress on stderr first).
    if grep -q -e '^error' -e 'panicked' stderr.txt; then
        grep -A 3 -e '^error' -e 'panicked' stderr.txt >shown.txt
    else
        cp stderr.txt shown.txt
    fi
    message="$(head -c 400 shown.txt | tr '\n' ' ' | sed -e 's/|/\\|/g' -e 's/[[:space:]]*$//')"
    if [ "$rc" -eq 0 ]; then
        # A success: the last line of stdout says what was made.
        message="(ok; stdout ends: $(tail -n 1 stdout.txt | head -c 200 | sed -e 's/|/\\|/g'))"
    fi
    if [ -z "$message" ]; then
        message="(no stderr; stdout: $(head -c 120 stdout.txt | tr '\n' ' ' | sed -e 's/|/\\|/g'))"
    fi
    local verdict="error"
    [ "$rc" -eq 0 ] && verdict="ok"
    if [ "$rc" -eq 101 ] || grep -q "panicked" stderr.txt; then
        verdict="**PANIC**"
        OPEN+=("$label: panic (exit $rc)")
    fi
    if [ "$rc" -eq 124 ] || awk -v w="$wall" -v h="$HANG_S" 'BEGIN { exit !(w > h) }'; then
        verdict="**SLOW/HANG**"
        OPEN+=("$label: ${wall} s (exit $rc)")
    fi
    if [ "$mem" -gt "$MEM_LIMIT_KB" ]; then
        if [[ "$verdict" == \*\** ]]; then verdict="$verdict **MEMORY**"; else verdict="**MEMORY**"; fi
        OPEN+=("$label: peak ${mem} KB")
    fi
    if [ -n "${GUARD:-}" ]; then
        if cmp -s "$GUARD" "$GUARD.orig"; then
            verdict="$verdict (input intact)"
        else
            verdict="**INPUT OVERWRITTEN**"
            OPEN+=("$label: $GUARD was changed")
            cp "$GUARD.orig" "$GUARD"
        fi
    fi
    local shown="${*//$T\//}"
    printf '| %s | `%s` | %s | %s | %s | %s s | %s MB |\n' \
        "$label" "$shown" "$rc" "$verdict" "$message" "$wall" "$((mem / 1024))"
}

echo "| Input | Command | Exit | Verdict | stderr (first 400 bytes) | Wall | Peak RSS |"
echo "|---|---|---|---|---|---|---|"

run_case "valid .npy (baseline)" info volume.npy
for f in trunc_header trunc_data flip_magic flip_header_len flip_shape flip_data_exponent \
    wrong_magic huge_dims huge_dims_overflow zero_dims two_dims nan inf negative all_zero \
    int_dtype big_endian fortran garbage_header empty; do
    run_case ".npy $f" info "$f.npy"
done
run_case "valid .vol (baseline)" info good.vol
for f in trunc_header trunc_data flip_res wrong_magic wrong_version huge_dims negative_dims \
    zero_dims nan negative three_channels nan_bbox flat_bbox; do
    run_case ".vol $f" info "$f.vol"
done
run_case "valid .vdb (baseline)" info good.vdb
for f in trunc_header trunc_half trunc_last wrong_magic flip_version flip_at_*; do
    f="${f%.vdb}"
    run_case ".vdb $f" info "$f.vdb"
done
run_case ".vdb level set" info level_set.vdb
run_case ".vdb vector grid only" info vector_only.vdb
run_case ".vdb no grids" info empty.vdb
run_case ".vdb 12 KB, large active box (fuzz_vdb)" info large_active_box.vdb
run_case ".vdb 20 KB, larger active box (fuzz_vdb)" info larger_active_box.vdb
run_case "volume file missing" info nowhere.npy
run_case "volume is a directory" info .
run_case "unknown extension" info scene.json

run_case "render valid (baseline)" render --scene scene.json --params truth.json --out out.png
for s in unknown_top unknown_camera missing_camera missing_sun_dir width_string width_float \
    width_zero width_huge fov_180 up_parallel sun_zero sun_negative_color sun_color_inf \
    density_scale_negative density_scale_infinity density_scale_1e38 volume_near_f32_max volume_missing volume_nan volume_huge \
    volume_zero volume_self distance_negative not_json deep empty bom utf16 latin1; do
    run_case "scene $s" render --scene "scene_$s.json" --params truth.json --out out.png
done
for p in unknown missing string negative air_two null huge inf array bom latin1; do
    run_case "params $p" render --scene scene.json --params "params_$p.json" --out out.png
done
run_case "render --params is a scene file" render --scene scene.json --params scene.json --out out.png
run_case "render --scene is a params file" render --scene truth.json --params truth.json --out out.png
run_case "render --scene is a directory" render --scene . --params truth.json --out out.png
run_case "render sky=photo without --photo" render --scene scene_sky_photo.json --params truth.json --out out.png
run_case "render sky=photo, photo missing" render --scene scene_sky_photo.json --params truth.json --photo nowhere.png --out out.png
run_case "render sky=photo, photo of another aspect" render --scene scene_sky_photo.json --params truth.json --photo photo_square.png --out out.png
GUARD=mask.png run_case "render --out = --mask" render --scene scene_sky_photo.json --params truth.json --photo photo.png --mask mask.png --out mask.png
GUARD=photo.png run_case "render --out = --photo" render --scene scene_sky_photo.json --params truth.json --photo photo.png --out photo.png
GUARD=truth.json run_case "render --out = --params (.json)" render --scene scene.json --params truth.json --out truth.json
run_case "render --out unknown extension" render --scene scene.json --params truth.json --out out.tiff
run_case "render --out in missing dir" render --scene scene.json --params truth.json --out no/such/dir/out.png
run_case "render --out is a directory" render --scene scene.json --params truth.json --out .

run_case "estimate valid (baseline)" estimate --scene scene.json --photo photo.png --mask mask.png --out est_ok
run_case "estimate photo of another aspect" estimate --scene scene.json --photo photo_square.png --out est_aspect
run_case "estimate all-black mask" estimate --scene scene.json --photo photo.png --mask mask_black.png --out est_black
run_case "estimate all-white mask" estimate --scene scene.json --photo photo.png --mask mask_white.png --out est_white
run_case "estimate mask of another size" estimate --scene scene.json --photo photo.png --mask mask_small.png --out est_small
run_case "estimate mask not a PNG" estimate --scene scene.json --photo photo.png --mask mask_garbage.png --out est_garbage
run_case "estimate empty mask file" estimate --scene scene.json --photo photo.png --mask mask_empty.png --out est_empty
run_case "estimate photo missing" estimate --scene scene.json --photo nowhere.png --out est_nowhere
run_case "estimate all-black photo" estimate --scene scene.json --photo photo_black.png --out est_black_photo
run_case "estimate truncated photo" estimate --scene scene.json --photo photo_trunc.png --out est_trunc
run_case "estimate PNG header 100000x100000" estimate --scene scene.json --photo photo_huge_header.png --out est_huge
GUARD=photo.png run_case "estimate --out = --photo" estimate --scene scene.json --photo photo.png --mask mask.png --out photo.png
GUARD=mask.png run_case "estimate --out = --mask" estimate --scene scene.json --photo photo.png --mask mask.png --out mask.png
GUARD=scene_copy.json run_case "estimate --out = --scene" estimate --scene scene_copy.json --photo photo.png --mask mask.png --out scene_copy.json
GUARD=volume.npy run_case "estimate --out = the scene's volume" estimate --scene scene.json --photo photo.png --mask mask.png --out volume.npy
run_case "estimate --population 0" estimate --scene scene.json --photo photo.png --mask mask.png --population 0 --out est_pop0
run_case "estimate --generations 0" estimate --scene scene.json --photo photo.png --mask mask.png --generations 0 --out est_gen0
run_case "estimate --max-size 0" estimate --scene scene.json --photo photo.png --mask mask.png --max-size 0 --out est_max0

echo
if [ "${#OPEN[@]}" -eq 0 ]; then
    echo "Open problems: none (no panic, no run over ${HANG_S} s, none over $((MEM_LIMIT_KB / 1024)) MB)."
else
    echo "Open problems:"
    for line in "${OPEN[@]}"; do
        echo "- $line"
    done
fi
