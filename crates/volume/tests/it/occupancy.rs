//! The occupancy (macrocell) grid: block maxima and the DDA over occupied intervals.

use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn intervals(
    occupancy: &Occupancy,
    origin: DVec3,
    direction: DVec3,
    t0: f64,
    t1: f64,
) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    occupancy.occupied_intervals(origin, direction, t0, t1, |a, b| out.push((a, b)));
    out
}

#[test]
fn block_maxima_cover_the_neighbouring_voxel() {
    // One voxel at x = 2 with blocks of 2: it lies in block 1 and on the edge of block 0.
    let grid = DensityGrid::from_fn([6, 1, 1], |i, _, _| if i == 2 { 3.0 } else { 0.0 }).unwrap();
    let occupancy = Occupancy::new(&grid, 2);
    assert_eq!(occupancy.dims(), [3, 1, 1]);
    assert_eq!(occupancy.max_density(0, 0, 0), 3.0);
    assert_eq!(occupancy.max_density(1, 0, 0), 3.0);
    assert_eq!(occupancy.max_density(2, 0, 0), 0.0);
    assert!((occupancy.empty_fraction() - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn an_empty_grid_has_no_occupied_intervals() {
    let grid = DensityGrid::new([4, 4, 4], vec![0.0; 64]).unwrap();
    let occupancy = Occupancy::new(&grid, 2);
    let got = intervals(&occupancy, DVec3::new(-1.0, 2.0, 2.0), DVec3::X, 1.0, 5.0);
    assert!(got.is_empty(), "{got:?}");
}

#[test]
fn a_full_grid_is_one_interval() {
    let grid = DensityGrid::new([8, 8, 8], vec![1.0; 512]).unwrap();
    let occupancy = Occupancy::new(&grid, 3);
    let direction = DVec3::new(1.0, 0.3, -0.2);
    let origin = DVec3::new(-2.0, 1.0, 6.0);
    let (t0, t1) = grid.world_bounds().clip_ray(origin, direction).unwrap();
    assert_eq!(
        intervals(&occupancy, origin, direction, t0, t1),
        vec![(t0, t1)]
    );
}

#[test]
fn empty_blocks_between_two_clouds_are_skipped() {
    // Voxels 0 and 11 of a 12-voxel row, blocks of 2: only blocks 0 and 5 see them (a block's
    // maximum reaches one voxel past its edges, and neither voxel is next to another block), so
    // the ray skips x in [2, 10].
    let grid = DensityGrid::from_fn(
        [12, 1, 1],
        |i, _, _| if i == 0 || i == 11 { 1.0 } else { 0.0 },
    )
    .unwrap();
    let occupancy = Occupancy::new(&grid, 2);
    let got = intervals(&occupancy, DVec3::new(-1.0, 0.5, 0.5), DVec3::X, 1.0, 13.0);
    assert_eq!(got.len(), 2, "{got:?}");
    assert!(
        (got[0].0 - 1.0).abs() < 1e-9 && (got[0].1 - 3.0).abs() < 1e-9,
        "{got:?}"
    );
    assert!(
        (got[1].0 - 11.0).abs() < 1e-9 && (got[1].1 - 13.0).abs() < 1e-9,
        "{got:?}"
    );
}

/// A coordinate that is often on a voxel or block boundary, sometimes anywhere.
fn coordinate(rng: &mut ChaCha8Rng, n: usize) -> f64 {
    match rng.random_range(0..3) {
        0 => rng.random_range(0..=n) as f64,
        1 => rng.random_range(-2.0..n as f64 + 2.0),
        _ => rng.random_range(0.0..n as f64),
    }
}

/// A direction component: zero a third of the time, so axis-parallel rays are common.
fn direction_component(rng: &mut ChaCha8Rng) -> f64 {
    if rng.random_range(0..3) == 0 {
        0.0
    } else {
        rng.random_range(-1.0..1.0)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Soundness: wherever the density is positive along a ray, the ray is inside an interval
    /// the occupancy reports. Also: intervals are ordered, disjoint and inside the clip.
    #[test]
    fn occupied_intervals_cover_every_point_of_positive_density(
        seed in any::<u64>(),
        nx in 1usize..10, ny in 1usize..10, nz in 1usize..10,
        block in 1usize..5,
        fill in 0.0f64..0.15,
    ) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let grid = DensityGrid::from_fn([nx, ny, nz], |_, _, _| {
            if rng.random_bool(fill) { rng.random_range(0.01f32..2.0) } else { 0.0 }
        })
        .unwrap();
        let origin_world = DVec3::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0), 0.0);
        let voxel_size = DVec3::new(
            rng.random_range(0.1..3.0),
            rng.random_range(0.1..3.0),
            [0.5, 1.0, 1.7][rng.random_range(0..3)],
        );
        let grid = grid.with_transform(origin_world, voxel_size).unwrap();
        let occupancy = Occupancy::new(&grid, block);
        for _ in 0..20 {
            // A ray through a point near the grid, in grid coordinates, mapped to the world.
            let through = DVec3::new(coordinate(&mut rng, nx), coordinate(&mut rng, ny), coordinate(&mut rng, nz));
            let mut direction = DVec3::new(
                direction_component(&mut rng),
                direction_component(&mut rng),
                direction_component(&mut rng),
            );
            if direction == DVec3::ZERO {
                direction = DVec3::X;
            }
            let start = grid.world_from_grid(through) - direction * rng.random_range(0.0..30.0);
            let Some((t0, t1)) = grid.world_bounds().clip_ray(start, direction) else {
                continue;
            };
            let found = intervals(&occupancy, start, direction, t0, t1);
            let tolerance = 1e-9 * (1.0 + t1.abs());
            let mut previous_end = f64::NEG_INFINITY;
            for &(a, b) in &found {
                prop_assert!(a < b || (a - b).abs() <= tolerance, "empty interval {a}..{b} in {found:?}");
                prop_assert!(a >= previous_end - tolerance, "unordered {found:?}");
                prop_assert!(a >= t0 - tolerance && b <= t1 + tolerance, "{found:?} outside {t0}..{t1}");
                previous_end = b;
            }
            for n in 0..=400 {
                let t = t0 + (t1 - t0) * f64::from(n) / 400.0;
                let point = start + direction * t;
                if grid.sample(point) > 0.0 {
                    prop_assert!(
                        found.iter().any(|&(a, b)| t >= a - tolerance && t <= b + tolerance),
                        "density {} at t = {t} (grid {}) outside {found:?}; ray {start} + t {direction}, clip {t0}..{t1}",
                        grid.sample(point),
                        grid.grid_from_world(point),
                    );
                }
            }
        }
    }
}
