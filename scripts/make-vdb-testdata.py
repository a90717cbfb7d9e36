"""Writes the pyopenvdb-written test files of cloudfit-volume (testdata/vdb).

OpenVDB's Python writer always uses Blosc + active-mask compression; the `is_saved_as_half_float`
metadata makes it store half floats (the combination vdb-rs 0.6 aborts on). Run by
scripts/make-vdb-testdata.sh with Debian's /usr/bin/python3 (module `pyopenvdb`).
Usage: make-vdb-testdata.py OUT_DIR
"""

import sys

import pyopenvdb as vdb


def ball_value(x, y, z):
    """The density of voxel (x, y, z): k / 32 for k in 1..=17 (as in make-vdb-testdata.cpp)."""
    return (((x * 7 + y * 13 + z * 3) % 17) + 1) / 32.0


def blob_grid(half):
    """The test blob: 4 dx^2 + 9 dy^2 + 16 dz^2 <= 144 around (-8, -6, -5), fog volume."""
    grid = vdb.FloatGrid(0.0)
    grid.name = "density"
    grid.gridClass = vdb.GridClass.FOG_VOLUME
    grid.transform = vdb.createLinearTransform(voxelSize=1.0)
    accessor = grid.getAccessor()
    cx, cy, cz = -8, -6, -5
    for x in range(cx - 6, cx + 7):
        for y in range(cy - 4, cy + 5):
            for z in range(cz - 3, cz + 4):
                if 4 * (x - cx) ** 2 + 9 * (y - cy) ** 2 + 16 * (z - cz) ** 2 <= 144:
                    accessor.setValueOn((x, y, z), ball_value(x, y, z))
    if half:
        grid["is_saved_as_half_float"] = True
    return grid


def main():
    out = sys.argv[1]
    vdb.write(out + "/py_blosc.vdb", grids=[blob_grid(half=False)])
    vdb.write(out + "/py_half_blosc.vdb", grids=[blob_grid(half=True)])


if __name__ == "__main__":
    main()
