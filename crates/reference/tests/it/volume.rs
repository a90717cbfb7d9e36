//! The lattice on its own: trilinear density, box truncation, exact depths, the quadrature rule.

use cloudfit_reference::{GaussLegendre, MAX_GAUSS_ORDER, ReferenceVolume};
use cloudfit_volume::DensityGrid;
use glam::DVec3;

use crate::{check_close, random_grid};

const ORIGIN: DVec3 = DVec3::new(-1.0, 2.0, 3.0);
const VOXEL: DVec3 = DVec3::new(0.5, 1.0, 2.0);

/// The density at `world` written out independently: the sum over the centres of the grid of
/// their value times the tent weights `prod (1 - |offset|)` of the point's lattice offset.
fn tent_density(grid: &DensityGrid, world: DVec3) -> f64 {
    let [nx, ny, nz] = grid.dims();
    let box_max = ORIGIN + VOXEL * DVec3::new(nx as f64, ny as f64, nz as f64);
    if world.cmplt(ORIGIN).any() || world.cmpgt(box_max).any() {
        return 0.0;
    }
    let lattice = (world - ORIGIN) / VOXEL - 0.5;
    let mut sum = 0.0;
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let offset = (lattice - DVec3::new(i as f64, j as f64, k as f64)).abs();
                let weight = (1.0 - offset).max(DVec3::ZERO);
                let value = f64::from(grid.data()[(i * ny + j) * nz + k]);
                sum += value * weight.x * weight.y * weight.z;
            }
        }
    }
    sum
}

#[test]
fn density_is_the_trilinear_of_the_centres_with_a_zero_ring() {
    let grid = random_grid([4, 3, 5], 1, ORIGIN, VOXEL);
    let volume = ReferenceVolume::new(&grid).unwrap();
    let centre = |i: usize, j: usize, k: usize| {
        ORIGIN + VOXEL * (DVec3::new(i as f64, j as f64, k as f64) + 0.5)
    };
    // At a centre: the voxel's value.
    assert_eq!(
        volume.density(centre(2, 1, 3)),
        f64::from(grid.data()[(2 * 3 + 1) * 5 + 3])
    );
    // On the face x = min, level with an edge centre: half its value; just outside: nothing.
    for (j, k) in [(0, 0), (1, 2), (2, 4), (1, 3)] {
        let face = centre(0, j, k) - DVec3::new(0.5 * VOXEL.x, 0.0, 0.0);
        let edge_value = f64::from(grid.data()[j * 5 + k]);
        check_close(volume.density(face), 0.5 * edge_value, 1e-15, "face");
        assert_eq!(volume.density(face - DVec3::new(1e-9, 0.0, 0.0)), 0.0);
    }
    // Anywhere else (inside, near faces and corners, outside): the tent sum.
    for n in 0..2000 {
        let f = |m: u64| ((n as u64 * m) % 1009) as f64 / 1009.0;
        let unit = DVec3::new(f(7), f(13), f(29)) * 1.1 - 0.05;
        let world = ORIGIN + unit * VOXEL * DVec3::new(4.0, 3.0, 5.0);
        check_close(
            volume.density(world),
            tent_density(&grid, world),
            1e-13,
            "point",
        );
    }
}

#[test]
fn depth_along_an_axis_of_a_constant_grid_is_n_minus_a_quarter_voxels() {
    // On each axis the density ramps from half its value at the face to all of it at the edge
    // centre, half a voxel in: 3/8 of a voxel's worth at each end, n - 1 in between.
    let dims = [5, 6, 7];
    let grid = DensityGrid::new(dims, vec![0.8; 5 * 6 * 7])
        .unwrap()
        .with_transform(ORIGIN, VOXEL)
        .unwrap();
    let volume = ReferenceVolume::new(&grid).unwrap();
    let inside = ORIGIN + VOXEL * DVec3::new(2.3, 3.1, 3.6);
    for axis in 0..3 {
        let n = dims[axis] as f64;
        let expected = f64::from(0.8f32) * (n - 0.25) * VOXEL[axis];
        for sign in [1.0, -1.0] {
            let mut direction = DVec3::ZERO;
            direction[axis] = sign;
            let from_outside = inside - direction * 100.0;
            let depth = volume.depth_to_exit(from_outside, direction);
            check_close(depth, expected, 1e-14, &format!("axis {axis}, sign {sign}"));
        }
    }
}

#[test]
fn sun_depth_of_a_linear_ramp_is_its_closed_form() {
    // rho_j = a + b j on the centres of y: linear between the first and last centre, the top
    // half voxel a ramp from the last centre's value to half of it.
    let dims = [4, 9, 5];
    let (a, b) = (0.2, 0.1);
    let grid = DensityGrid::from_fn(dims, |_, j, _| (a + b * j as f64) as f32)
        .unwrap()
        .with_transform(ORIGIN, VOXEL)
        .unwrap();
    let volume = ReferenceVolume::new(&grid).unwrap();
    let top = f64::from((a + b * 8.0) as f32);
    for y0 in [0.0, 0.4, 2.5, 7.0, 8.0] {
        let start = ORIGIN + VOXEL * DVec3::new(2.0, y0 + 0.5, 2.7);
        // Densities are stored as f32: integrate the stored values' line exactly.
        let value = |j: f64| f64::from((a + b * j) as f32);
        let slope = (top - value(0.0)) / 8.0;
        let linear = (8.0 - y0) * (value(0.0) + slope * 0.5 * (8.0 + y0));
        let expected = VOXEL.y * (linear + 0.375 * top);
        let depth = volume.depth_to_exit(start, DVec3::Y);
        check_close(depth, expected, 1e-6, &format!("from y {y0}"));
    }
}

#[test]
fn depth_along_an_oblique_ray_matches_a_fine_midpoint_sum() {
    let grid = random_grid([6, 5, 7], 2, ORIGIN, VOXEL);
    let volume = ReferenceVolume::new(&grid).unwrap();
    let start = ORIGIN + VOXEL * DVec3::new(-2.0, 1.2, 0.7);
    let direction = DVec3::new(0.9, 0.35, 0.6).normalize();
    // The box truncates the density: sum over the stretch inside the box only.
    let box_max = ORIGIN + VOXEL * DVec3::new(6.0, 5.0, 7.0);
    let to_min = (ORIGIN - start) / direction;
    let to_max = (box_max - start) / direction;
    let t_in = to_min.min(to_max).max_element();
    let t_out = to_min.max(to_max).min_element();
    assert!(t_out > t_in);
    let steps = 200_000;
    let dt = (t_out - t_in) / steps as f64;
    let midpoint: f64 = (0..steps)
        .map(|n| tent_density(&grid, start + direction * (t_in + (n as f64 + 0.5) * dt)))
        .sum::<f64>()
        * dt;
    assert!(
        midpoint > 1.0,
        "the ray crosses the cloud: depth {midpoint}"
    );
    check_close(
        volume.depth_to_exit(start, direction),
        midpoint,
        1e-6,
        "depth",
    );
}

#[test]
fn gauss_legendre_rules_are_exact_to_their_degree() {
    for order in 1..=MAX_GAUSS_ORDER {
        let rule = GaussLegendre::new(order);
        assert_eq!(rule.nodes.len(), order);
        for degree in 0..2 * order {
            let sum: f64 = rule
                .nodes
                .iter()
                .zip(&rule.weights)
                .map(|(x, w)| w * x.powi(degree as i32))
                .sum();
            check_close(
                sum,
                1.0 / (degree + 1) as f64,
                1e-13,
                &format!("order {order}"),
            );
        }
    }
}
