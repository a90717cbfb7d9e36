//! Ray clipping against axis-aligned boxes.

use cloudfit_volume::Aabb;
use glam::DVec3;

fn unit_box() -> Aabb {
    Aabb::new(DVec3::ZERO, DVec3::ONE)
}

#[track_caller]
fn check(origin: [f64; 3], direction: [f64; 3], expected: Option<(f64, f64)>) {
    let got = unit_box().clip_ray(DVec3::from(origin), DVec3::from(direction));
    match (got, expected) {
        (None, None) => {}
        (Some((a, b)), Some((ea, eb))) => {
            assert!(
                (a - ea).abs() < 1e-12 && (b - eb).abs() < 1e-12,
                "{got:?} vs {expected:?}"
            );
        }
        _ => panic!("{got:?} vs {expected:?}"),
    }
}

#[test]
fn axis_parallel_rays_enter_and_leave_at_the_faces() {
    check([-1.0, 0.5, 0.5], [1.0, 0.0, 0.0], Some((1.0, 2.0)));
    check([2.0, 0.5, 0.5], [-1.0, 0.0, 0.0], Some((1.0, 2.0)));
    check([0.5, -3.0, 0.25], [0.0, 1.0, 0.0], Some((3.0, 4.0)));
    check([0.5, 0.5, 5.0], [0.0, 0.0, -2.0], Some((2.0, 2.5)));
}

#[test]
fn a_ray_from_inside_starts_at_zero() {
    check([0.5, 0.5, 0.5], [1.0, 0.0, 0.0], Some((0.0, 0.5)));
    check([0.25, 0.5, 0.5], [-1.0, 0.0, 0.0], Some((0.0, 0.25)));
}

#[test]
fn oblique_rays_and_unnormalised_directions() {
    // Through (0, 0, 0.5) and (1, 1, 0.5) on the box's diagonal.
    check([-1.0, -1.0, 0.5], [1.0, 1.0, 0.0], Some((1.0, 2.0)));
    check([-1.0, -1.0, 0.5], [2.0, 2.0, 0.0], Some((0.5, 1.0)));
    // Enters through x = 0 at y = 0.5 and leaves through y = 1 at x = 0.5.
    check([-0.5, 0.0, 0.5], [1.0, 1.0, 0.0], Some((0.5, 1.0)));
}

#[test]
fn rays_along_a_face_are_inside() {
    // The faces belong to the box (as for `contains`, and the density there is not 0).
    check([-1.0, 0.0, 0.5], [1.0, 0.0, 0.0], Some((1.0, 2.0)));
    check([-1.0, 1.0, 1.0], [1.0, 0.0, 0.0], Some((1.0, 2.0)));
    check([0.0, 0.5, 3.0], [0.0, 0.0, -1.0], Some((2.0, 3.0)));
}

#[test]
fn misses_and_grazes_give_none() {
    // Parallel to a slab, outside it.
    check([-1.0, 1.5, 0.5], [1.0, 0.0, 0.0], None);
    check([-1.0, 0.5, -1e-9], [1.0, 0.0, 0.0], None);
    // The box is behind the origin.
    check([2.0, 0.5, 0.5], [1.0, 0.0, 0.0], None);
    // Passes beside the box.
    check([-1.0, 0.0, 0.5], [1.0, 2.0, 0.0], None);
    // Touches only the edge x = 1, y = 0.
    check([0.0, -1.0, 0.5], [1.0, 1.0, 0.0], None);
    // Touches only the corner (1, 1, 1).
    check([2.0, 2.0, 0.0], [-1.0, -1.0, 1.0], None);
}

#[test]
fn contains_includes_the_faces() {
    let b = unit_box();
    assert!(b.contains(DVec3::ZERO));
    assert!(b.contains(DVec3::ONE));
    assert!(!b.contains(DVec3::new(0.5, 1.0 + 1e-12, 0.5)));
    assert_eq!(b.size(), DVec3::ONE);
}

#[test]
fn corners_are_the_eight_and_indexed_by_axis_bits() {
    let aabb = Aabb::new(DVec3::new(-1.0, 2.0, 3.0), DVec3::new(4.0, 5.0, 9.0));
    let corners = aabb.corners();
    assert_eq!(corners[0], aabb.min);
    assert_eq!(corners[7], aabb.max);
    assert_eq!(corners[1], DVec3::new(4.0, 2.0, 3.0));
    assert_eq!(corners[2], DVec3::new(-1.0, 5.0, 3.0));
    assert_eq!(corners[4], DVec3::new(-1.0, 2.0, 9.0));
    for (i, a) in corners.iter().enumerate() {
        assert!(aabb.contains(*a));
        assert!(
            corners[i + 1..].iter().all(|b| b != a),
            "corner {i} repeats"
        );
    }
}
