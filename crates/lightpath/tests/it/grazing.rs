//! Grazing rays: rays that run exactly along a face of the grid's box, along an edge of it, along
//! voxel faces and edges inside it, through its corners, or just outside it.
//!
//! The reference is the convention of docs/CONVENTIONS.md section 2: the density is the trilinear interpolation of
//! the voxel centres with centres outside the grid counted as 0, and 0 strictly outside the box.
//! So on a face of the box a point has half the value interpolated from the outer layer of
//! centres (a quarter on an edge), and along an axis-aligned line the density is linear between
//! centre planes, fading to half the outer centre's value at each face. The depths of
//! [`line_density_depth`] (exact) and of the march (midpoint rule) are checked against closed
//! forms built on that, and against each other.

use cloudfit_lightpath::{
    CLOUD_DEPTH_THRESHOLD, Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewSamples,
    line_density_depth,
};
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;
use proptest::prelude::*;

/// The most voxels a random grid has (6 x 6 x 6).
const MAX_VOXELS: usize = 216;

/// How far "just outside" a face is, in voxels: 2^-20, exactly representable.
const JUST_OUTSIDE: f64 = 1.0 / 1_048_576.0;

/// Relative error allowed where a march or an exact integral should equal a closed form: each
/// sampled density is rounded to f32 (relative 2^-24); the sums have positive terms only.
const F32_ROUNDING: f64 = 2e-7;

/// Occupancy block edges of 1, 2 or 4 voxels: powers of two, so that block boundaries fall
/// exactly on voxel faces in floating point.
fn block() -> impl Strategy<Value = usize> {
    prop_oneof![Just(1usize), Just(2), Just(4)]
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// A density: exact zeros, ordinary values, and values spread log-uniformly over `[1e-6, 1e6]`.
fn density() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(0.0f32),
        0.0f32..2.0,
        (-6.0f64..=6.0).prop_map(|e| 10f64.powf(e) as f32),
    ]
}

/// A grid of 1x1x1 to 6x6x6 voxels with voxel edges of 0.5, 1 or 2 per axis and an integer
/// origin: powers of two, so that world and voxel coordinates convert exactly.
#[derive(Clone, Debug)]
struct GridInput {
    dims: [usize; 3],
    data: Vec<f32>,
    voxel_size: [usize; 3],
    origin: [i32; 3],
}

fn grid_input() -> impl Strategy<Value = GridInput> {
    (
        [1usize..=6, 1usize..=6, 1usize..=6],
        prop::collection::vec(density(), MAX_VOXELS),
        [0usize..3, 0usize..3, 0usize..3],
        [-3i32..=3, -3i32..=3, -3i32..=3],
    )
        .prop_map(|(dims, data, voxel_size, origin)| GridInput {
            dims,
            data,
            voxel_size,
            origin,
        })
}

impl GridInput {
    fn grid(&self) -> DensityGrid {
        let n = self.dims.iter().product::<usize>();
        let sizes = [0.5, 1.0, 2.0];
        DensityGrid::new(self.dims, self.data[..n].to_vec())
            .unwrap()
            .with_transform(
                DVec3::from(self.origin.map(f64::from)),
                DVec3::from(self.voxel_size.map(|i| sizes[i])),
            )
            .unwrap()
    }
}

/// Where a ray runs across one axis, in voxel coordinates (`0..n` spans the grid).
#[derive(Clone, Copy, Debug)]
enum Offset {
    /// On the box's low face, 0.
    LowFace,
    /// On the box's high face, n.
    HighFace,
    /// On a voxel face: an integer in `0..=n` (the box's faces included).
    VoxelFace(usize),
    /// Through a plane of voxel centres: a half-integer.
    CentrePlane(usize),
    /// Anywhere in `[0, n]`.
    Inside(f64),
    /// 2^-20 voxels below the low face.
    JustBelow,
    /// 2^-20 voxels above the high face.
    JustAbove,
}

fn offset() -> impl Strategy<Value = Offset> {
    // Mostly on or inside the box: both offsets of a line are inside it in 4 cases out of 5.
    prop_oneof![
        3 => Just(Offset::LowFace),
        3 => Just(Offset::HighFace),
        3 => (0usize..7).prop_map(Offset::VoxelFace),
        3 => (0usize..6).prop_map(Offset::CentrePlane),
        3 => (0.0f64..=1.0).prop_map(Offset::Inside),
        1 => Just(Offset::JustBelow),
        1 => Just(Offset::JustAbove),
    ]
}

impl Offset {
    /// The voxel coordinate on an axis of `n` voxels.
    fn resolve(self, n: usize) -> f64 {
        let n_f = n as f64;
        match self {
            Offset::LowFace => 0.0,
            Offset::HighFace => n_f,
            Offset::VoxelFace(i) => (i % (n + 1)) as f64,
            Offset::CentrePlane(i) => (i % n) as f64 + 0.5,
            Offset::Inside(u) => u * n_f,
            Offset::JustBelow => -JUST_OUTSIDE,
            Offset::JustAbove => n_f + JUST_OUTSIDE,
        }
    }
}

/// A unit direction toward the sun: along an axis (grazing the faces it is parallel to), along a
/// face diagonal, or anywhere.
fn sun_direction() -> impl Strategy<Value = DVec3> {
    let axis = (0usize..3, any::<bool>()).prop_map(|(axis, up)| {
        let mut v = DVec3::ZERO;
        v[axis] = if up { 1.0 } else { -1.0 };
        v
    });
    let face_diagonal = (0usize..3, any::<bool>(), any::<bool>()).prop_map(|(normal, a, b)| {
        let mut v = DVec3::splat(0.0);
        v[(normal + 1) % 3] = if a { 1.0 } else { -1.0 };
        v[(normal + 2) % 3] = if b { 1.0 } else { -1.0 };
        v.normalize()
    });
    let any_direction =
        [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0].prop_filter_map("non-zero", |[x, y, z]| {
            let v = DVec3::new(x, y, z);
            (v.length() > 1e-3).then(|| v.normalize())
        });
    prop_oneof![axis, face_diagonal, any_direction]
}

/// The weight of the centre `i + 0.5` at voxel coordinate `x` on an axis of `n` voxels: the hat
/// `max(0, 1 - |x - (i + 0.5)|)` inside `[0, n]`, 0 strictly outside.
fn hat(x: f64, n: usize, i: usize) -> f64 {
    if !(0.0..=n as f64).contains(&x) {
        return 0.0;
    }
    (1.0 - (x - (i as f64 + 0.5)).abs()).max(0.0)
}

/// The two axes other than `axis`, in cyclic order.
fn across(axis: usize) -> [usize; 2] {
    [(axis + 1) % 3, (axis + 2) % 3]
}

/// The closed-form density depth of the whole line parallel to `axis` at voxel coordinates
/// `transverse` on the two other axes (in [`across`] order).
///
/// Across the line the density is the hat-weighted sum of columns of centres. Along it a column
/// interpolates linearly between its centres and fades to half the outer centre at each face, so
/// each centre's hat has area 1 except the two outer ones, which lose the corner triangle of area
/// 1/8 beyond the face: a column integrates to `sum(c) - (c_first + c_last) / 8` voxel lengths.
fn axis_line_depth(grid: &DensityGrid, axis: usize, transverse: [f64; 2]) -> f64 {
    let dims = grid.dims();
    let [b, c] = across(axis);
    let n = dims[axis];
    let mut depth = 0.0;
    for ib in 0..dims[b] {
        let wb = hat(transverse[0], dims[b], ib);
        for ic in 0..dims[c] {
            let wc = hat(transverse[1], dims[c], ic);
            if wb * wc == 0.0 {
                continue;
            }
            let value = |k: usize| {
                let mut index = [0; 3];
                index[axis] = k;
                index[b] = ib;
                index[c] = ic;
                f64::from(grid.get(index[0], index[1], index[2]))
            };
            let column = (0..n).map(value).sum::<f64>() - (value(0) + value(n - 1)) / 8.0;
            depth += wb * wc * column;
        }
    }
    depth * grid.voxel_size()[axis]
}

/// The sum of the march's segment masses along `origin + t * direction`, `t` in `[0, length]`.
fn march_depth(
    medium: &Medium<'_>,
    origin: DVec3,
    direction: DVec3,
    length: f64,
    step: f64,
) -> f64 {
    let mut depth = 0.0;
    medium.march(origin, direction, 0.0, length, step, |segment| {
        depth += segment.mass;
    });
    depth
}

/// Largest difference between the midpoint-rule march with segments of at most `step` and the
/// exact depth, along a unit `direction` over `length`, for densities at most `max_density`.
///
/// Between crossings of centre planes the trilinear density is a cubic along the ray whose second
/// derivative is `d^T H d`, with a zero diagonal and `|H_ab| <= 2 max / (h_a h_b)`, so at most
/// `4 max / h_min^2`: the midpoint rule errs by at most `length step^2 |f''| / 24` there. At each
/// crossing of an axis-a centre plane the slope jumps by at most `2 max |d_a| / h_a`, which costs
/// at most `step^2 / 8` times that. The last term is the f32 rounding of the densities.
fn midpoint_bound(
    grid: &DensityGrid,
    direction: DVec3,
    length: f64,
    step: f64,
    max_density: f64,
) -> f64 {
    let h = grid.voxel_size();
    let smooth = length * step * step * 4.0 * max_density / (24.0 * h.min_element().powi(2));
    let kinks: f64 = (0..3)
        .map(|a| {
            let d = direction[a].abs();
            let crossings = d * length / h[a] + 1.0;
            crossings * 2.0 * max_density * d / h[a] * step * step / 8.0
        })
        .sum();
    smooth + kinks + F32_ROUNDING * max_density * length
}

fn max_density(grid: &DensityGrid) -> f64 {
    f64::from(grid.data().iter().copied().fold(0.0f32, f32::max))
}

fn close(actual: f64, expected: f64) -> bool {
    (actual - expected).abs() <= F32_ROUNDING * expected.abs()
}

/// An axis-aligned line of the grid: the world ray that starts 2 voxels before the box and the
/// length that takes it 2 voxels past it.
fn axis_ray(
    grid: &DensityGrid,
    axis: usize,
    forward: bool,
    transverse: [f64; 2],
) -> (DVec3, DVec3, f64) {
    let n = grid.dims()[axis] as f64;
    let [b, c] = across(axis);
    let mut start = DVec3::ZERO;
    start[axis] = if forward { -2.0 } else { n + 2.0 };
    start[b] = transverse[0];
    start[c] = transverse[1];
    let mut direction = DVec3::ZERO;
    direction[axis] = if forward { 1.0 } else { -1.0 };
    let length = (n + 4.0) * grid.voxel_size()[axis];
    (grid.world_from_grid(start), direction, length)
}

proptest! {
    #![proptest_config(config(128))]

    /// A line along an axis at integer, half-integer or any offsets, on the box's faces and
    /// edges, along voxel faces and edges inside, or 2^-20 voxels outside: the exact integral and
    /// the march (whose segments then start and end on centre planes and faces, where the
    /// density is linear in between, so the midpoint rule is exact) both give the closed form,
    /// and exactly 0 strictly outside.
    #[test]
    fn axis_aligned_lines_have_the_closed_form_depth(
        input in grid_input(),
        axis in 0usize..3,
        forward in any::<bool>(),
        offsets in [offset(), offset()],
        block in block(),
    ) {
        let grid = input.grid();
        let dims = grid.dims();
        let [b, c] = across(axis);
        let transverse = [offsets[0].resolve(dims[b]), offsets[1].resolve(dims[c])];
        let outside = transverse[0] < 0.0
            || transverse[0] > dims[b] as f64
            || transverse[1] < 0.0
            || transverse[1] > dims[c] as f64;
        let expected = axis_line_depth(&grid, axis, transverse);
        let (origin, direction, length) = axis_ray(&grid, axis, forward, transverse);

        let exact = line_density_depth(&grid, origin, direction, length);
        let occupancy = Occupancy::new(&grid, block);
        // The view march's default step, half the smallest voxel edge: it divides every voxel
        // edge's half, so segments stay aligned with the centre planes.
        let step = 0.5 * grid.voxel_size().min_element();
        let marched = march_depth(&Medium::new(&grid, None), origin, direction, length, step);
        let skipped =
            march_depth(&Medium::new(&grid, Some(&occupancy)), origin, direction, length, step);
        if outside {
            prop_assert_eq!(expected, 0.0);
            prop_assert_eq!(exact, 0.0);
            prop_assert_eq!(marched, 0.0);
            prop_assert_eq!(skipped, 0.0);
        } else {
            prop_assert!(close(exact, expected), "exact {} vs closed form {}", exact, expected);
            prop_assert!(close(marched, expected), "march {} vs closed form {}", marched, expected);
            prop_assert!(close(skipped, expected), "skipping march {} vs {}", skipped, expected);
        }
    }
}

proptest! {
    #![proptest_config(config(128))]

    /// A ray lying in a plane of a face of the box, in any direction within it: on the face it
    /// has exactly half the depth of the same ray moved half a voxel inward onto the outer
    /// centres (the centres beyond the face count as 0); 2^-20 voxels outside, exactly 0. For
    /// the exact integral and the march alike; and the march is within the midpoint rule's
    /// bound of the exact integral.
    #[test]
    fn a_ray_on_a_face_has_half_the_depth_of_the_ray_through_the_outer_centres(
        input in grid_input(),
        normal in 0usize..3,
        high in any::<bool>(),
        in_plane in [-1.0f64..1.0, -1.0f64..1.0],
        through in [0.0f64..=1.0, 0.0f64..=1.0],
        block in block(),
    ) {
        let grid = input.grid();
        let dims = grid.dims();
        let h = grid.voxel_size();
        let [b, c] = across(normal);
        prop_assume!(in_plane[0].abs() + in_plane[1].abs() > 1e-3);
        // The world direction within the plane: its normal component is exactly 0.
        let mut direction = DVec3::ZERO;
        direction[b] = in_plane[0];
        direction[c] = in_plane[1];
        let direction = direction.normalize();
        prop_assert_eq!(direction[normal], 0.0);
        let n = dims[normal] as f64;
        let at_normal = |coordinate: f64| {
            // Through a point of the face's rectangle, from beyond the box to beyond it.
            let mut point = DVec3::ZERO;
            point[normal] = coordinate;
            point[b] = through[0] * dims[b] as f64;
            point[c] = through[1] * dims[c] as f64;
            let reach = (grid.world_bounds().size()).length() + 1.0;
            let origin = grid.world_from_grid(point) - direction * reach;
            prop_assert_eq!(grid.grid_from_world(origin)[normal], coordinate);
            Ok((origin, 2.0 * reach))
        };
        let (face, centre, beyond) = if high {
            (n, n - 0.5, n + JUST_OUTSIDE)
        } else {
            (0.0, 0.5, -JUST_OUTSIDE)
        };
        let occupancy = Occupancy::new(&grid, block);
        let media = [Medium::new(&grid, None), Medium::new(&grid, Some(&occupancy))];
        let step = 0.5 * h.min_element();
        let depths = |coordinate: f64| -> Result<[f64; 3], TestCaseError> {
            let (origin, length) = at_normal(coordinate)?;
            Ok([
                line_density_depth(&grid, origin, direction, length),
                march_depth(&media[0], origin, direction, length, step),
                march_depth(&media[1], origin, direction, length, step),
            ])
        };
        let on_face = depths(face)?;
        let on_centres = depths(centre)?;
        let outside = depths(beyond)?;
        for (name, (on, through_centres)) in
            ["exact", "march", "skipping march"].iter().zip(on_face.iter().zip(&on_centres))
        {
            prop_assert!(
                (on - 0.5 * through_centres).abs() <= 1e-12 * through_centres,
                "{}: {} on the face, {} through the outer centres", name, on, through_centres
            );
        }
        prop_assert_eq!(outside, [0.0; 3]);
        let (_, length) = at_normal(centre)?;
        let bound = midpoint_bound(&grid, direction, length, step, max_density(&grid));
        for marched in &on_centres[1..] {
            prop_assert!(
                (marched - on_centres[0]).abs() <= bound,
                "march {} vs exact {} (bound {})", marched, on_centres[0], bound
            );
        }
    }
}

proptest! {
    #![proptest_config(config(96))]

    /// Diagonals through the corners of a homogeneous cube of n^3 voxels of edge h and density
    /// rho. Along the box diagonal each coordinate's profile is 1 inside the outer centres and
    /// fades linearly to 1/2 at the faces, and the density is rho times its cube:
    /// `tau = sqrt(3) h rho (n - 1 + 2 * 15/64)`. Along a diagonal of a face it is half of rho
    /// times the profile squared: `tau = sqrt(2) h rho / 2 (n - 1 + 2 * 7/24)`. Along an edge,
    /// `h rho / 4 (n - 1/4)`. A line that touches the box only at a corner has depth 0.
    #[test]
    fn corner_diagonals_have_their_closed_form_depth(
        n in 1usize..=6,
        rho in prop_oneof![0.0f32..2.0, (-6.0f64..=6.0).prop_map(|e| 10f64.powf(e) as f32)],
        size in 0usize..3,
        corner in 0usize..8,
        face_normal in 0usize..3,
    ) {
        let h = [0.5, 1.0, 2.0][size];
        let grid = DensityGrid::new([n; 3], vec![rho; n * n * n])
            .unwrap()
            .with_transform(DVec3::new(-1.0, 2.0, 0.0), DVec3::splat(h))
            .unwrap();
        let rho = f64::from(rho);
        let n_f = n as f64;
        // The corner in voxel coordinates, and the direction from it into the box.
        let from = DVec3::new(
            (corner & 1) as f64,
            ((corner >> 1) & 1) as f64,
            ((corner >> 2) & 1) as f64,
        ) * n_f;
        let inward = DVec3::ONE - 2.0 * from / n_f;
        let mut face_diagonal = inward;
        face_diagonal[face_normal] = 0.0;
        let mut edge = DVec3::ZERO;
        edge[face_normal] = inward[face_normal];
        // Outward at the corner on the face normal's axis: the line grazes the box at one point.
        let mut touching = inward;
        touching[face_normal] = -inward[face_normal];
        let cases = [
            (inward, 3.0f64.sqrt() * h * rho * (n_f - 1.0 + 15.0 / 32.0)),
            (face_diagonal, 2.0f64.sqrt() * h * rho / 2.0 * (n_f - 1.0 + 7.0 / 12.0)),
            (edge, h * rho / 4.0 * (n_f - 0.25)),
            (touching, 0.0),
        ];
        let occupancy = Occupancy::new(&grid, 2);
        let medium = Medium::new(&grid, Some(&occupancy));
        for (grid_direction, expected) in cases {
            let direction = grid_direction.normalize();
            // From the corner exactly (behind it the density is 0) to past the opposite one.
            let origin = grid.world_from_grid(from);
            let length = (n_f * 3.0f64.sqrt() + 1.0) * h;
            let exact = line_density_depth(&grid, origin, direction, length);
            let slack = F32_ROUNDING * expected + 1e-12 * rho * h;
            prop_assert!(
                (exact - expected).abs() <= slack,
                "along {}: exact {} vs closed form {}", grid_direction, exact, expected
            );
            for step in [0.5 * h, 0.125 * h] {
                let marched = march_depth(&medium, origin, direction, length, step);
                let bound = midpoint_bound(&grid, direction, length, step, rho);
                prop_assert!(
                    (marched - expected).abs() <= bound,
                    "along {} step {}: march {} vs {} (bound {})",
                    grid_direction, step, marched, expected, bound
                );
                if expected == 0.0 {
                    prop_assert_eq!(marched, 0.0);
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// A camera looking along an axis at a face, an edge or a voxel face: its centre pixel's ray
    /// is that axis-aligned line exactly, and the view samples' depth there is the closed form
    /// (cloud pixel exactly when that is above the threshold); every cloud pixel's depth, its
    /// neighbours grazing at small angles, is within the midpoint bound of the exact integral;
    /// every stored sun depth, for suns along axes and faces too, is finite and within
    /// `[0, max density * (box diagonal + near field)]`.
    #[test]
    fn view_depths_of_grazing_pixels_match_the_exact_integral(
        input in grid_input(),
        axis in 0usize..3,
        forward in any::<bool>(),
        offsets in [offset(), offset()],
        size in (0usize..3, 0usize..3),
        fov in 1.0f64..30.0,
        sun in sun_direction(),
    ) {
        let grid = input.grid();
        let dims = grid.dims();
        let [b, c] = across(axis);
        let transverse = [offsets[0].resolve(dims[b]), offsets[1].resolve(dims[c])];
        let expected = axis_line_depth(&grid, axis, transverse);
        let (position, direction, _) = axis_ray(&grid, axis, forward, transverse);
        let mut up = DVec3::ZERO;
        up[b] = 1.0;
        let (width, height) = (2 * size.0 + 1, 2 * size.1 + 1);
        let camera =
            Camera::new(position, position + direction, up, fov, width, height).unwrap();
        let centre = (height / 2) * width + width / 2;
        prop_assert_eq!(camera.ray_direction(width / 2, height / 2), direction);

        let occupancy = Occupancy::new(&grid, 2);
        let medium = Medium::new(&grid, Some(&occupancy));
        let sun_depth = SunDepth::new(&medium, sun, &SunDepthConfig::default()).unwrap();
        let samples =
            ViewSamples::new(&medium, &camera, &sun_depth, &ViewConfig::default()).unwrap();
        let step = ViewConfig::default().step * grid.voxel_size().min_element();
        let max = max_density(&grid);
        let bounds = grid.world_bounds();
        let near_field = SunDepthConfig::default().near_field * grid.voxel_size().min_element();
        // A sample's path depth: toward the sun plus toward the camera, each at most the
        // densest voxel over the box's diagonal.
        let sun_limit = max * (2.0 * bounds.size().length() + near_field) * (1.0 + 1e-6);

        let found = samples.cloud_pixels().iter().position(|&p| p as usize == centre);
        if expected > CLOUD_DEPTH_THRESHOLD * (1.0 + 1e-6) {
            let idx = found.expect("the centre pixel sees the cloud");
            let depth = samples.view_depths()[idx];
            prop_assert!(
                close(depth, expected),
                "view depth {} vs closed form {}", depth, expected
            );
        } else if expected < CLOUD_DEPTH_THRESHOLD * (1.0 - 1e-6) {
            prop_assert!(found.is_none(), "depth {} but a cloud pixel", expected);
        }
        for (idx, &pixel) in samples.cloud_pixels().iter().enumerate() {
            let (x, y) = (pixel as usize % width, pixel as usize / width);
            let ray = camera.ray_direction(x, y);
            let (_, t_exit) = bounds.clip_ray(position, ray).expect("a cloud pixel meets the box");
            let exact = line_density_depth(&grid, position, ray, t_exit);
            let depth = samples.view_depths()[idx];
            let bound = midpoint_bound(&grid, ray, t_exit, step, max);
            prop_assert!(
                (depth - exact).abs() <= bound,
                "pixel ({}, {}): view depth {} vs exact {} (bound {})", x, y, depth, exact, bound
            );
            for sample in samples.pixel_samples(idx) {
                let value = f64::from(sample.path_depth);
                prop_assert!(
                    value.is_finite() && value >= 0.0 && value <= sun_limit,
                    "path depth {} (limit {})", value, sun_limit
                );
                prop_assert!(sample.mass.is_finite() && sample.mass > 0.0);
            }
        }
    }
}
