//! The density grid: construction, trilinear sampling, bounds and statistics.

use cloudfit_volume::{DensityGrid, MAX_VOXELS, VolumeError, checked_voxel_count};
use glam::DVec3;

/// A grid whose voxel (i, j, k) holds the affine value 1 + 2i + 3j + 5k.
fn affine_grid(dims: [usize; 3]) -> DensityGrid {
    DensityGrid::from_fn(dims, |i, j, k| (1 + 2 * i + 3 * j + 5 * k) as f32).unwrap()
}

fn placed(grid: DensityGrid) -> DensityGrid {
    grid.with_transform(DVec3::new(-3.0, 10.0, 0.5), DVec3::new(0.5, 2.0, 0.25))
        .unwrap()
}

#[test]
fn sample_at_voxel_centres_is_the_voxel_value() {
    let grid = placed(affine_grid([4, 3, 5]));
    for i in 0..4 {
        for j in 0..3 {
            for k in 0..5 {
                let centre = grid.voxel_centre(i, j, k);
                assert_eq!(
                    grid.sample(centre),
                    grid.get(i, j, k),
                    "voxel ({i}, {j}, {k})"
                );
            }
        }
    }
}

#[test]
fn voxel_centres_and_bounds_follow_origin_and_per_axis_voxel_size() {
    let grid = placed(affine_grid([4, 3, 5]));
    assert_eq!(grid.voxel_centre(0, 0, 0), DVec3::new(-2.75, 11.0, 0.625));
    assert_eq!(grid.voxel_centre(3, 2, 4), DVec3::new(-1.25, 15.0, 1.625));
    let bounds = grid.world_bounds();
    assert_eq!(bounds.min, DVec3::new(-3.0, 10.0, 0.5));
    assert_eq!(bounds.max, DVec3::new(-1.0, 16.0, 1.75));
    let p = DVec3::new(-2.2, 13.3, 1.1);
    let back = grid.world_from_grid(grid.grid_from_world(p));
    assert!((back - p).length() < 1e-12);
}

#[test]
fn sample_between_centres_reproduces_an_affine_field() {
    // Trilinear interpolation is exact for affine functions wherever all eight centres exist.
    let grid = placed(affine_grid([4, 3, 5]));
    for &(gx, gy, gz) in &[
        (0.5, 0.5, 0.5),
        (1.0, 1.0, 1.0),
        (2.3, 1.7, 3.9),
        (3.5, 2.5, 4.5),
    ] {
        let expected = 1.0 + 2.0 * (gx - 0.5) + 3.0 * (gy - 0.5) + 5.0 * (gz - 0.5);
        let world = grid.world_from_grid(DVec3::new(gx, gy, gz));
        let got = f64::from(grid.sample(world));
        assert!(
            (got - expected).abs() < 1e-5,
            "at grid ({gx}, {gy}, {gz}): {got} vs {expected}"
        );
    }
}

#[test]
fn sample_halfway_between_two_centres_is_their_mean() {
    let grid = DensityGrid::from_fn([2, 1, 1], |i, _, _| if i == 0 { 2.0 } else { 6.0 }).unwrap();
    assert_eq!(grid.sample(DVec3::new(1.0, 0.5, 0.5)), 4.0);
    assert_eq!(grid.sample(DVec3::new(0.75, 0.5, 0.5)), 3.0);
}

#[test]
fn sample_on_faces_edges_and_corners_fades_toward_zero() {
    // Centres outside the grid count as 0: each face crossed halves the value.
    let grid = placed(DensityGrid::new([3, 3, 3], vec![1.0; 27]).unwrap());
    let at = |gx: f64, gy: f64, gz: f64| grid.sample(grid.world_from_grid(DVec3::new(gx, gy, gz)));
    assert_eq!(at(1.5, 1.5, 1.5), 1.0);
    assert_eq!(at(0.5, 1.5, 1.5), 1.0);
    assert_eq!(at(0.0, 1.5, 1.5), 0.5);
    assert_eq!(at(3.0, 1.5, 1.5), 0.5);
    assert_eq!(at(1.5, 3.0, 0.0), 0.25);
    assert_eq!(at(0.0, 0.0, 0.0), 0.125);
    assert_eq!(at(3.0, 3.0, 3.0), 0.125);
    assert_eq!(at(0.25, 1.5, 1.5), 0.75);
}

#[test]
fn sample_outside_the_box_is_zero() {
    let grid = placed(DensityGrid::new([3, 3, 3], vec![1.0; 27]).unwrap());
    let at = |gx: f64, gy: f64, gz: f64| grid.sample(grid.world_from_grid(DVec3::new(gx, gy, gz)));
    assert_eq!(at(-1e-9, 1.5, 1.5), 0.0);
    assert_eq!(at(1.5, 3.0 + 1e-9, 1.5), 0.0);
    assert_eq!(at(1.5, 1.5, -0.2), 0.0);
    assert_eq!(at(100.0, -100.0, 1.5), 0.0);
    assert_eq!(grid.sample(DVec3::NAN), 0.0);
    assert_eq!(grid.sample(DVec3::INFINITY), 0.0);
}

#[test]
fn nonempty_bounds_grow_the_nonempty_voxels_by_half_a_voxel() {
    let mut data = vec![0.0; 5 * 6 * 4];
    data[(2 * 6 + 3) * 4 + 1] = 1.0;
    let grid = placed(DensityGrid::new([5, 6, 4], data).unwrap());
    let voxels = grid.nonempty_voxels().unwrap();
    assert_eq!(voxels.min, [2, 3, 1]);
    assert_eq!(voxels.max_inclusive, [2, 3, 1]);
    assert_eq!(voxels.dims(), [1, 1, 1]);
    let bounds = grid.nonempty_bounds().unwrap();
    assert_eq!(bounds.min, grid.world_from_grid(DVec3::new(1.5, 2.5, 0.5)));
    assert_eq!(bounds.max, grid.world_from_grid(DVec3::new(3.5, 4.5, 2.5)));
    // Density is positive just inside and zero on and beyond the bounds.
    let centre = grid.voxel_centre(2, 3, 1);
    assert!(grid.sample(centre) > 0.0);
    for axis in 0..3 {
        for (corner, sign) in [(bounds.min, -1.0), (bounds.max, 1.0)] {
            let mut p = centre;
            p[axis] = corner[axis];
            assert_eq!(grid.sample(p), 0.0, "on the bound, axis {axis}");
            p[axis] -= sign * 1e-6;
            assert!(grid.sample(p) > 0.0, "just inside the bound, axis {axis}");
        }
    }
}

#[test]
fn nonempty_bounds_are_clamped_to_the_grid() {
    let mut data = vec![0.0; 3 * 3 * 3];
    data[0] = 1.0;
    data[26] = 1.0;
    let grid = placed(DensityGrid::new([3, 3, 3], data).unwrap());
    assert_eq!(grid.nonempty_bounds(), Some(grid.world_bounds()));
}

#[test]
fn an_empty_grid_has_no_nonempty_bounds() {
    let grid = DensityGrid::new([2, 2, 2], vec![0.0; 8]).unwrap();
    assert_eq!(grid.nonempty_voxels(), None);
    assert_eq!(grid.nonempty_bounds(), None);
}

#[test]
fn new_refuses_wrong_lengths_zero_axes_and_bad_densities() {
    assert!(matches!(
        DensityGrid::new([2, 2, 2], vec![0.0; 7]),
        Err(VolumeError::Shape(_))
    ));
    assert!(matches!(
        DensityGrid::new([0, 2, 2], vec![]),
        Err(VolumeError::Shape(_))
    ));
    let mut data = vec![0.5; 2 * 3 * 4];
    data[(3 + 2) * 4 + 3] = f32::NAN; // voxel (1, 2, 3)
    match DensityGrid::new([2, 3, 4], data) {
        Err(VolumeError::BadDensity { voxel, value }) => {
            assert_eq!(voxel, [1, 2, 3]);
            assert!(value.is_nan());
        }
        other => panic!("expected BadDensity, got {other:?}"),
    }
    // Several bad values past the first few thousand (the check goes by chunks): the first one
    // is named.
    let dims = [20, 30, 40];
    let mut data = vec![0.25; 20 * 30 * 40];
    data[(17 * 30 + 29) * 40 + 39] = -2.0;
    data[(9 * 30 + 4) * 40 + 7] = f32::INFINITY; // voxel (9, 4, 7), index 10967
    data[(9 * 30 + 4) * 40 + 8] = -1.0;
    match DensityGrid::new(dims, data) {
        Err(VolumeError::BadDensity { voxel, value }) => {
            assert_eq!(voxel, [9, 4, 7]);
            assert_eq!(value, f32::INFINITY);
        }
        other => panic!("expected BadDensity, got {other:?}"),
    }
    for bad in [
        -1.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::from_bits(0x8000_0001),
    ] {
        assert!(
            matches!(
                DensityGrid::new([1, 1, 1], vec![bad]),
                Err(VolumeError::BadDensity { .. })
            ),
            "{bad}"
        );
    }
}

#[test]
fn with_transform_refuses_unusable_placements() {
    let grid = || DensityGrid::new([1, 1, 1], vec![1.0]).unwrap();
    assert!(grid().with_transform(DVec3::NAN, DVec3::ONE).is_err());
    assert!(
        grid()
            .with_transform(DVec3::ZERO, DVec3::new(1.0, 0.0, 1.0))
            .is_err()
    );
    assert!(
        grid()
            .with_transform(DVec3::ZERO, DVec3::new(1.0, -1.0, 1.0))
            .is_err()
    );
    assert!(grid().with_transform(DVec3::ZERO, DVec3::INFINITY).is_err());
}

#[test]
fn checked_voxel_count_refuses_overflow_and_the_limit() {
    assert_eq!(checked_voxel_count([2, 3, 4]).unwrap(), 24);
    assert_eq!(
        checked_voxel_count([1 << 11, 1 << 10, 1 << 10]).unwrap(),
        MAX_VOXELS
    );
    assert!(checked_voxel_count([1 << 11, 1 << 10, (1 << 10) + 1]).is_err());
    assert!(checked_voxel_count([usize::MAX, usize::MAX, 2]).is_err());
    assert!(checked_voxel_count([5, 0, 5]).is_err());
}

#[test]
fn scale_densities_multiplies_and_refuses_bad_scales() {
    let mut grid = affine_grid([2, 2, 2]);
    grid.scale_densities(0.5).unwrap();
    assert_eq!(grid.get(1, 1, 1), 5.5);
    assert!(grid.scale_densities(-1.0).is_err());
    assert!(grid.scale_densities(f32::NAN).is_err());
    assert!(affine_grid([2, 2, 2]).scale_densities(f32::MAX).is_err());
}

#[test]
fn stats_summarise_the_values() {
    let grid = DensityGrid::new([1, 2, 2], vec![0.0, 1.0, 3.0, 0.0]).unwrap();
    let stats = grid.stats();
    assert_eq!(stats.min, 0.0);
    assert_eq!(stats.max, 3.0);
    assert_eq!(stats.sum, 4.0);
    assert_eq!(stats.mean, 1.0);
    assert_eq!(stats.empty_fraction, 0.5);
}
