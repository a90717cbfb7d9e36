//! Axis-aligned boxes and ray-box clipping.

use glam::DVec3;

/// An axis-aligned box in world space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: DVec3,
    /// Maximum corner.
    pub max: DVec3,
}

impl Aabb {
    /// The box between two corners (`min <= max` on every axis).
    pub fn new(min: DVec3, max: DVec3) -> Self {
        Self { min, max }
    }

    /// Edge lengths.
    pub fn size(&self) -> DVec3 {
        self.max - self.min
    }

    /// The eight corners; bit 0 of the index picks `max.x` over `min.x`, bit 1 y, bit 2 z.
    pub fn corners(&self) -> [DVec3; 8] {
        std::array::from_fn(|index| {
            let pick = |bit: usize, axis: usize| {
                if index & bit == 0 {
                    self.min[axis]
                } else {
                    self.max[axis]
                }
            };
            DVec3::new(pick(1, 0), pick(2, 1), pick(4, 2))
        })
    }

    /// Whether `point` lies inside or on the box.
    pub fn contains(&self, point: DVec3) -> bool {
        point.cmpge(self.min).all() && point.cmple(self.max).all()
    }

    /// The parameter interval `[t_enter, t_exit]` over which `origin + t * direction` lies inside
    /// the box, clipped to `t >= 0`; `None` when the ray misses the box or only touches it.
    ///
    /// `direction` need not be normalised; a zero component is handled (the slab test then
    /// checks the origin's coordinate against the slab).
    pub fn clip_ray(&self, origin: DVec3, direction: DVec3) -> Option<(f64, f64)> {
        let mut t_enter = 0.0f64;
        let mut t_exit = f64::INFINITY;
        for axis in 0..3 {
            let o = origin[axis];
            let d = direction[axis];
            let (lo, hi) = (self.min[axis], self.max[axis]);
            if d == 0.0 {
                // A ray parallel to the slab is inside it for all t or for none.
                if o < lo || o > hi {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d;
            let (mut t0, mut t1) = ((lo - o) * inv, (hi - o) * inv);
            if t0 > t1 {
                std::mem::swap(&mut t0, &mut t1);
            }
            t_enter = t_enter.max(t0);
            t_exit = t_exit.min(t1);
            if t_enter >= t_exit {
                return None;
            }
        }
        Some((t_enter, t_exit))
    }
}
