#!/usr/bin/env python3
"""Side-by-side bench of `cloudfit render` against Mitsuba 3's volumetric path tracer.

Not part of CI. It writes one procedural cloud (Gaussian blobs, thresholded) as a cloudfit
scene, renders it with cloudfit at one ray a pixel and at 4 x 4 rays a pixel (box filtered down:
the comparison image), renders the same single-scattering problem with Mitsuba 3 (`volpath`,
max_depth 2) at several sample counts, and prints one table: Mitsuba's seconds and relative RMSE
against cloudfit per sample count, cloudfit's seconds, and how much longer Mitsuba would take
(fitting error = c / sqrt(seconds)) to reach 1 % and 1e-4 relative RMSE than cloudfit's 4 x 4
render takes.

    pip install mitsuba numpy
    cargo build --release -p cloudfit
    python3 scripts/mitsuba_bench.py [--out DIR] [--spp 4,16,64,256] [--cloudfit PATH]

The mapping (docs/CONVENTIONS.md sections 2, 3, 4 and 9): cloudfit's radiance per channel is
I_l * integral rho e^(-kappa tau) beta e^(-kappa tau_s) dt with the isotropic phase folded into
I_l, so Mitsuba gets sigma_t = kappa * rho, a constant single-scattering albedo beta / kappa
(so sigma_s = beta * rho), an isotropic phase function and a directional emitter of irradiance
4 pi I_l shining along -sun. Black sky, no air, no ambient term.
"""

import argparse
import json
import math
import subprocess
import time
from pathlib import Path

import mitsuba as mi
import numpy as np

mi.set_variant("scalar_rgb")  # llvm_ad_rgb aborts in LLVM codegen (fminimum) here

SHAPE = (64, 32, 48)  # (nx, ny, nz), voxel size 1, origin 0
EXTINCTION = 0.8
ALBEDO = 0.6
SUN_DIRECTION = [0.4, 0.8, -0.45]  # from the cloud toward the sun
SUN_COLOR = [1.0, 0.95, 0.9]
CAMERA = {"position": [32.0, 24.0, -75.0], "look_at": [32.0, 16.0, 24.0], "up": [0.0, 1.0, 0.0],
          "fov_y_deg": 40.0, "width": 320, "height": 240}
SUPERSAMPLING = 4


def make_volume(seed=3):
    """A few overlapping Gaussian blobs, thresholded and clipped to densities in [0, 1]."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = SHAPE
    x, y, z = np.meshgrid(np.arange(nx) + 0.5, np.arange(ny) + 0.5, np.arange(nz) + 0.5,
                          indexing="ij")
    field = np.zeros(SHAPE)
    for _ in range(7):
        centre = rng.uniform([14, 9, 12], [nx - 14, ny - 11, nz - 12])
        radius = rng.uniform(5, 9)
        r2 = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2
        field += np.exp(-r2 / (2 * radius ** 2))
    return np.clip((field - 0.3) / 0.5, 0.0, 1.0).astype(np.float32)


def write_scene(out, volume):
    """volume.npy, params.json and the two scene files (1 x 1 and 4 x 4 rays a pixel)."""
    np.save(out / "volume.npy", volume)
    params = {"extinction": EXTINCTION, "albedo": ALBEDO, "ambient": 0.0,
              "air_extinction": [0.0, 0.0, 0.0]}
    (out / "params.json").write_text(json.dumps(params, indent=2))
    scenes = {}
    for factor in (1, SUPERSAMPLING):
        camera = dict(CAMERA, width=CAMERA["width"] * factor, height=CAMERA["height"] * factor)
        scene = {"volume": {"path": "volume.npy", "voxel_size": 1.0, "origin": [0, 0, 0],
                            "density_scale": 1.0},
                 "camera": camera,
                 "sun": {"direction": SUN_DIRECTION, "color": SUN_COLOR},
                 "sky": {"color": [0.0, 0.0, 0.0]},
                 "atmosphere": {"distance": 0.0}}
        scenes[factor] = out / f"scene_{factor}x{factor}.json"
        scenes[factor].write_text(json.dumps(scene, indent=2))
    return scenes


def read_exr(path):
    return np.array(mi.Bitmap(str(path)), dtype=np.float64)[..., :3]


def render_cloudfit(exe, out, scene, factor):
    """One `cloudfit render`; returns (image box-filtered to the base size, wall seconds)."""
    exr = out / f"cloudfit_{factor}x{factor}.exr"
    start = time.perf_counter()
    subprocess.run([str(exe), "render", "--scene", str(scene), "--params",
                    str(out / "params.json"), "--out", str(exr)], check=True)
    seconds = time.perf_counter() - start
    image = read_exr(exr)
    h, w = image.shape[0] // factor, image.shape[1] // factor
    return image.reshape(h, factor, w, factor, 3).mean(axis=(1, 3)), seconds


def mitsuba_scene(volume):
    """The same problem for Mitsuba 3.

    Mitsuba's `gridvolume` maps its data (shape (z, y, x, channels), x fastest) onto the unit
    cube with values at the cell centres: checked on a 4-cell grid [0, 1, 2, 3] along x, which
    evaluates to 0 at x <= 0.125, 0.5 at 0.25, 1 at 0.375, 1.5 at 0.5 and 3 at x >= 0.875
    (trilinear between centres (i + 0.5) / n, clamped to the edge value beyond them). That is
    cloudfit's placement, so the grid padded with one voxel of zeros on every side, mapped onto
    [o - h, o + h (n + 1)], has its centres on cloudfit's and its clamp-to-edge lookup gives 0
    where cloudfit's outside centres count as 0.
    """
    padded = np.pad(volume, 1)
    size = np.array(padded.shape, dtype=float)  # voxel size 1, so also the extent
    lo = np.array([-1.0, -1.0, -1.0])
    grid_to_world = mi.ScalarTransform4f().translate(lo.tolist()).scale(size.tolist())
    box_to_world = mi.ScalarTransform4f().translate((lo + size / 2).tolist()).scale(
        (size / 2).tolist())
    data = mi.TensorXf(np.ascontiguousarray(padded.transpose(2, 1, 0))[..., None])
    sun = np.array(SUN_DIRECTION) / np.linalg.norm(SUN_DIRECTION)
    to_sensor = mi.ScalarTransform4f().look_at(origin=CAMERA["position"],
                                               target=CAMERA["look_at"], up=CAMERA["up"])
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": 2, "rr_depth": 1000},
        "sensor": {"type": "perspective", "fov": CAMERA["fov_y_deg"], "fov_axis": "y",
                   "to_world": to_sensor,
                   "sampler": {"type": "independent"},
                   "film": {"type": "hdrfilm", "width": CAMERA["width"],
                            "height": CAMERA["height"], "pixel_format": "rgb",
                            "rfilter": {"type": "box"}}},
        "sun": {"type": "directional", "direction": (-sun).tolist(),
                "irradiance": {"type": "rgb", "value": [4 * math.pi * c for c in SUN_COLOR]}},
        "cloud": {"type": "cube", "to_world": box_to_world, "bsdf": {"type": "null"},
                  "interior": {"type": "heterogeneous", "scale": EXTINCTION,
                               "albedo": ALBEDO / EXTINCTION,
                               "phase": {"type": "isotropic"},
                               "sigma_t": {"type": "gridvolume", "data": data,
                                           "to_world": grid_to_world,
                                           "filter_type": "trilinear"}}},
    })


def render_mitsuba(scene, spp):
    """Mitsuba's image at spp samples a pixel and its wall seconds."""
    start = time.perf_counter()
    image = np.array(mi.render(scene, spp=spp), dtype=np.float64)
    return image, time.perf_counter() - start


def relative_rmse(image, reference):
    mask = reference.sum(axis=2) > 0
    a, b = image[mask], reference[mask]
    return math.sqrt(np.sum((a - b) ** 2) / np.sum(b ** 2))


def check_orientation(image, reference):
    """Warn if Mitsuba's image matches cloudfit's better mirrored or flipped than as it is."""
    errors = {"as is": relative_rmse(image, reference),
              "mirrored": relative_rmse(image[:, ::-1], reference),
              "flipped": relative_rmse(image[::-1], reference)}
    best = min(errors, key=errors.get)
    print("orientation check (rel RMSE):", ", ".join(f"{k} {v:.3g}" for k, v in errors.items()))
    if best != "as is":
        print(f"WARNING: Mitsuba's image matches cloudfit's best {best}")


def check_bias(image, reference):
    """The ratio of the image sums over cloudfit's cloud pixels, per channel: the noise
    averages out there, so a ratio away from 1 is a convention mismatch."""
    mask = reference.sum(axis=2) > 0
    ratio = image[mask].sum(axis=0) / reference[mask].sum(axis=0)
    print("Mitsuba / cloudfit summed over the cloud (r, g, b):",
          " ".join(f"{r:.5f}" for r in ratio))
    if np.max(np.abs(ratio - 1)) > 0.01:
        print("WARNING: the sums differ by more than 1 %: the conventions disagree")


def convergence_slope(spps, errors):
    slope = np.polyfit(np.log(spps), np.log(errors), 1)[0]
    print(f"error ~ spp^{slope:.2f} (expected -0.5)")
    if slope > -0.35:
        print("WARNING: the error plateaus: the two renderers' conventions disagree")


def report(rows, cloudfit_seconds, single_error):
    """The table, the fit error = c / sqrt(seconds) and the time ratios."""
    seconds = np.array([r[1] for r in rows])
    errors = np.array([r[2] for r in rows])
    c = math.exp(np.mean(np.log(errors) + 0.5 * np.log(seconds)))
    print("\n| renderer | spp | seconds | rel RMSE vs cloudfit 4x4 |")
    print("|---|---|---|---|")
    for spp, s, e in rows:
        print(f"| Mitsuba 3 volpath | {spp} | {s:.2f} | {e:.3e} |")
    print(f"| cloudfit 1x1 | 1 | {cloudfit_seconds[1]:.2f} | {single_error:.3e} |")
    print(f"| cloudfit 4x4 (box filtered) | 16 | {cloudfit_seconds[SUPERSAMPLING]:.2f} "
          "| (reference) |")
    print(f"\nfit: rel RMSE = {c:.3g} / sqrt(seconds)")
    for target in (1e-2, 1e-4):
        needed = (c / target) ** 2
        print(f"Mitsuba to reach {target:g}: {needed:.3g} s extrapolated, "
              f"{needed / cloudfit_seconds[SUPERSAMPLING]:.3g} x cloudfit 4x4's time")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="target/mitsuba-bench", type=Path)
    parser.add_argument("--spp", default="4,16,64,256")
    parser.add_argument("--cloudfit", default="target/release/cloudfit", type=Path)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    spps = [int(s) for s in args.spp.split(",")]

    volume = make_volume()
    scenes = write_scene(args.out, volume)
    exe = args.cloudfit.resolve()
    single, single_seconds = render_cloudfit(exe, args.out, scenes[1], 1)
    reference, reference_seconds = render_cloudfit(exe, args.out, scenes[SUPERSAMPLING],
                                                   SUPERSAMPLING)
    cloudfit_seconds = {1: single_seconds, SUPERSAMPLING: reference_seconds}
    single_error = relative_rmse(single, reference)
    np.save(args.out / "cloudfit_reference.npy", reference.astype(np.float32))

    scene = mitsuba_scene(volume)
    rows = []
    for spp in spps:
        image, seconds = render_mitsuba(scene, spp)
        rows.append((spp, seconds, relative_rmse(image, reference)))
        np.save(args.out / f"mitsuba_{spp}spp.npy", image.astype(np.float32))
        print(f"Mitsuba {spp} spp: {seconds:.2f} s, rel RMSE {rows[-1][2]:.3e}", flush=True)
    check_orientation(image, reference)
    check_bias(image, reference)
    convergence_slope(spps, [r[2] for r in rows])
    report(rows, cloudfit_seconds, single_error)


if __name__ == "__main__":
    main()
