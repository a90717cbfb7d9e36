//! Gauss-Legendre quadrature rules, computed rather than tabulated.

/// The highest Gauss-Legendre order [`crate::ReferenceConfig::gauss_order`] accepts.
pub const MAX_GAUSS_ORDER: usize = 32;

/// A Gauss-Legendre rule of some order `n` on the unit interval `[0, 1]`: `integral_0^1 f ~
/// sum_q weights[q] f(nodes[q])`, exact for polynomials of degree up to `2n - 1`.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussLegendre {
    /// Nodes in `(0, 1)`, ascending.
    pub nodes: Vec<f64>,
    /// Positive weights summing to 1.
    pub weights: Vec<f64>,
}

impl GaussLegendre {
    /// The rule of `order` nodes (1 to [`MAX_GAUSS_ORDER`]; the caller checks the range): the
    /// roots of the Legendre polynomial `P_n` found by Newton's method from Tricomi's
    /// approximation, each refined to the last bit.
    pub fn new(order: usize) -> Self {
        let n = order.clamp(1, MAX_GAUSS_ORDER);
        let mut nodes = vec![0.0; n];
        let mut weights = vec![0.0; n];
        let nf = n as f64;
        for root in 0..n.div_ceil(2) {
            // Initial guess of the root-th largest root of P_n on [-1, 1].
            let mut x = (std::f64::consts::PI * (root as f64 + 0.75) / (nf + 0.5)).cos();
            for _ in 0..100 {
                let (value, slope) = legendre(n, x);
                let step = value / slope;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            let (_, derivative) = legendre(n, x);
            // Weight on [-1, 1]: 2 / ((1 - x^2) P_n'(x)^2); halved for [0, 1].
            let weight = 1.0 / ((1.0 - x * x) * derivative * derivative);
            nodes[root] = 0.5 * (1.0 - x);
            nodes[n - 1 - root] = 0.5 * (1.0 + x);
            weights[root] = weight;
            weights[n - 1 - root] = weight;
        }
        Self { nodes, weights }
    }
}

/// `(P_n(x), P_n'(x))` by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut previous, mut current) = (1.0, x);
    for k in 2..=n {
        let kf = k as f64;
        let next = ((2.0 * kf - 1.0) * x * current - (kf - 1.0) * previous) / kf;
        previous = current;
        current = next;
    }
    if n == 0 {
        return (1.0, 0.0);
    }
    let derivative = n as f64 * (x * current - previous) / (x * x - 1.0);
    (current, derivative)
}
