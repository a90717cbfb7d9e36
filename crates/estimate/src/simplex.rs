//! Nelder-Mead, the derivative-free minimiser of the refinement (3 parameters) and of the pixel
//! fit and the sun search (2 each).

/// A vertex: a point and the objective's value there.
pub(crate) type Vertex<const N: usize> = ([f64; N], f64);

/// The starting simplex around the evaluated vertex `start` in the unit box: one vertex `step`
/// along each axis that `movable` allows (backwards where forwards would leave the box), the
/// others left at the start; evaluated by `f` in axis order.
pub(crate) fn axis_simplex<const N: usize>(
    start: Vertex<N>,
    step: f64,
    movable: [bool; N],
    f: &mut dyn FnMut(&[f64; N]) -> f64,
) -> Vec<Vertex<N>> {
    let mut simplex = Vec::with_capacity(N + 1);
    simplex.push(start);
    for axis in 0..N {
        let mut x = start.0;
        if movable[axis] {
            x[axis] = if x[axis] + step <= 1.0 {
                x[axis] + step
            } else {
                x[axis] - step
            };
        }
        simplex.push((x, f(&x)));
    }
    simplex
}

/// Runs Nelder-Mead on `simplex` (`N + 1` evaluated vertices), in place, until the simplex is
/// smaller than `tolerance` (the largest coordinate difference from the best vertex) or
/// `keep_going(iteration, best value)` says no; the simplex is left sorted, best first.
/// Reflection, expansion and contraction points pass through `project` (a box, say); shrunk
/// vertices do not need to (they lie between vertices already inside).
pub(crate) fn minimise<const N: usize>(
    simplex: &mut [Vertex<N>],
    f: &mut dyn FnMut(&[f64; N]) -> f64,
    project: &dyn Fn([f64; N]) -> [f64; N],
    tolerance: f64,
    keep_going: &mut dyn FnMut(usize, f64) -> bool,
) {
    debug_assert_eq!(simplex.len(), N + 1);
    let mut iteration = 0;
    loop {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let diameter = simplex[1..]
            .iter()
            .map(|(x, _)| {
                (0..N)
                    .map(|a| (x[a] - simplex[0].0[a]).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if diameter < tolerance {
            break;
        }
        iteration += 1;
        if !keep_going(iteration, simplex[0].1) {
            break;
        }
        let centroid: [f64; N] =
            std::array::from_fn(|a| simplex[..N].iter().map(|(x, _)| x[a]).sum::<f64>() / N as f64);
        let worst = simplex[N];
        let along = |t: f64| {
            project(std::array::from_fn(|a| {
                centroid[a] + t * (worst.0[a] - centroid[a])
            }))
        };
        let reflected = along(-1.0);
        let fr = f(&reflected);
        if fr < simplex[0].1 {
            let expanded = along(-2.0);
            let fe = f(&expanded);
            simplex[N] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[N - 1].1 {
            simplex[N] = (reflected, fr);
        } else {
            let contracted = if fr < worst.1 {
                along(-0.5)
            } else {
                along(0.5)
            };
            let fc = f(&contracted);
            if fc < worst.1.min(fr) {
                simplex[N] = (contracted, fc);
            } else {
                // Shrink toward the best vertex.
                let best = simplex[0].0;
                for vertex in simplex.iter_mut().skip(1) {
                    let x: [f64; N] =
                        std::array::from_fn(|a| best[a] + 0.5 * (vertex.0[a] - best[a]));
                    *vertex = (x, f(&x));
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_a_tilted_valley() {
        // A narrow, rotated quadratic valley with its minimum at (0.3, -0.7, 1.1).
        let target = [0.3, -0.7, 1.1];
        let mut calls = 0;
        let mut f = |x: &[f64; 3]| {
            calls += 1;
            let (u, v, w) = (x[0] - target[0], x[1] - target[1], x[2] - target[2]);
            (u + v).powi(2) + 50.0 * (u - v).powi(2) + 3.0 * w * w
        };
        let start = [0.0; 3];
        let mut simplex: Vec<Vertex<3>> = (0..4)
            .map(|i| {
                let mut x = start;
                if i > 0 {
                    x[i - 1] += 0.5;
                }
                (x, f(&x))
            })
            .collect();
        minimise(&mut simplex, &mut f, &|x| x, 1e-9, &mut |_, _| true);
        for (found, want) in simplex[0].0.iter().zip(target) {
            assert!((found - want).abs() < 1e-6, "{:?}", simplex[0]);
        }
        assert!(simplex.windows(2).all(|w| w[0].1 <= w[1].1));
        assert!(calls < 2000, "{calls} calls");
    }

    #[test]
    fn keeps_to_the_projection_and_stops_when_told() {
        // The minimum lies outside the box [0, 1]^2: the search ends on its edge.
        let mut f = |x: &[f64; 2]| (x[0] - 2.0).powi(2) + (x[1] - 0.5).powi(2);
        let mut simplex: Vec<Vertex<2>> = [[0.2, 0.2], [0.4, 0.2], [0.2, 0.4]]
            .into_iter()
            .map(|x| (x, f(&x)))
            .collect();
        let clamp = |x: [f64; 2]| x.map(|v| v.clamp(0.0, 1.0));
        minimise(&mut simplex, &mut f, &clamp, 1e-10, &mut |_, _| true);
        assert!((simplex[0].0[0] - 1.0).abs() < 1e-6, "{:?}", simplex[0]);
        assert!((simplex[0].0[1] - 0.5).abs() < 1e-4, "{:?}", simplex[0]);
        // Told to stop at once, it only sorts.
        let mut again: Vec<Vertex<2>> =
            vec![([0.0, 0.0], 3.0), ([1.0, 0.0], 1.0), ([0.0, 1.0], 2.0)];
        let mut iterations = 0;
        minimise(&mut again, &mut f, &clamp, 1e-10, &mut |i, _| {
            iterations = i;
            false
        });
        assert_eq!(iterations, 1);
        assert_eq!(again[0], ([1.0, 0.0], 1.0));
    }
}
