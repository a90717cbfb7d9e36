//! Binary morphology on row-major masks: connected components, speck removal, hole filling and
//! dilation.

/// Which neighbours connect two pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Connectivity {
    /// Left, right, up, down.
    Four,
    /// The four, and the diagonals.
    Eight,
}

/// Connected components of the true pixels: a label per pixel (0 for false pixels, else
/// `1..=n`) and each component's size (`sizes[label - 1]`).
pub(crate) fn components(
    mask: &[bool],
    width: usize,
    height: usize,
    connectivity: Connectivity,
) -> (Vec<u32>, Vec<usize>) {
    let mut labels = vec![0_u32; mask.len()];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || labels[start] != 0 {
            continue;
        }
        sizes.push(0_usize);
        let label = sizes.len() as u32;
        labels[start] = label;
        stack.push(start);
        let mut size = 0;
        while let Some(p) = stack.pop() {
            size += 1;
            let (x, y) = (p % width, p / width);
            let mut visit = |q: usize| {
                if mask[q] && labels[q] == 0 {
                    labels[q] = label;
                    stack.push(q);
                }
            };
            let (left, right, up, down) = (x > 0, x + 1 < width, y > 0, y + 1 < height);
            if left {
                visit(p - 1);
            }
            if right {
                visit(p + 1);
            }
            if up {
                visit(p - width);
            }
            if down {
                visit(p + width);
            }
            if connectivity == Connectivity::Eight {
                if left && up {
                    visit(p - width - 1);
                }
                if right && up {
                    visit(p - width + 1);
                }
                if left && down {
                    visit(p + width - 1);
                }
                if right && down {
                    visit(p + width + 1);
                }
            }
        }
        sizes[label as usize - 1] = size;
    }
    (labels, sizes)
}

/// The 8-connected components of `mask` smaller than `min_size` pixels: a label per pixel
/// (0 outside them, else `1..=count`).
pub(crate) struct SmallComponents {
    pub labels: Vec<u32>,
    pub count: usize,
}

pub(crate) fn small_components(
    mask: &[bool],
    width: usize,
    height: usize,
    min_size: usize,
) -> SmallComponents {
    let (mut labels, sizes) = components(mask, width, height, Connectivity::Eight);
    // Renumber the small components 1..=count and clear the others.
    let mut renumbered = vec![0_u32; sizes.len()];
    let mut count = 0;
    for (new, &size) in renumbered.iter_mut().zip(&sizes) {
        if size < min_size {
            count += 1;
            *new = count as u32;
        }
    }
    for label in labels.iter_mut() {
        if *label != 0 {
            *label = renumbered[*label as usize - 1];
        }
    }
    SmallComponents { labels, count }
}

/// The holes of `enclosing`: 4-connected components of `candidate` pixels smaller than `max_size`
/// that touch neither the image border nor any pixel that is neither `candidate` nor `enclosing`.
/// Returns a mask of the hole pixels.
pub(crate) fn small_holes(
    candidate: &[bool],
    enclosing: &[bool],
    width: usize,
    height: usize,
    max_size: usize,
) -> Vec<bool> {
    let mut holes = vec![false; candidate.len()];
    if max_size == 0 {
        return holes;
    }
    let (labels, sizes) = components(candidate, width, height, Connectivity::Four);
    // A component is open when it reaches the border or touches a pixel of a third kind.
    let mut open = vec![false; sizes.len()];
    for y in 0..height {
        for x in 0..width {
            let p = y * width + x;
            let label = labels[p];
            if label == 0 {
                continue;
            }
            let index = label as usize - 1;
            if open[index] {
                continue;
            }
            let on_border = x == 0 || y == 0 || x + 1 == width || y + 1 == height;
            let third = |q: usize| !candidate[q] && !enclosing[q];
            if on_border || third(p - 1) || third(p + 1) || third(p - width) || third(p + width) {
                open[index] = true;
            }
        }
    }
    for (hole, &label) in holes.iter_mut().zip(&labels) {
        if label != 0 {
            let index = label as usize - 1;
            *hole = !open[index] && sizes[index] < max_size;
        }
    }
    holes
}

/// Grows `mask` by `radius` pixels (8-neighbour steps, so a square), only into `allowed` pixels.
pub(crate) fn dilate(
    mask: &mut [bool],
    allowed: &[bool],
    width: usize,
    height: usize,
    radius: usize,
) {
    let mut grown = mask.to_vec();
    for _ in 0..radius {
        for y in 0..height {
            let (y_lo, y_hi) = (y.saturating_sub(1), (y + 1).min(height - 1));
            for x in 0..width {
                let p = y * width + x;
                if mask[p] || !allowed[p] {
                    continue;
                }
                let (x_lo, x_hi) = (x.saturating_sub(1), (x + 1).min(width - 1));
                let near = (y_lo..=y_hi).any(|ny| (x_lo..=x_hi).any(|nx| mask[ny * width + nx]));
                if near {
                    grown[p] = true;
                }
            }
        }
        mask.copy_from_slice(&grown);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(rows: &[&str]) -> (Vec<bool>, usize, usize) {
        let width = rows[0].len();
        let mask = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| b == b'#'))
            .collect();
        (mask, width, rows.len())
    }

    #[test]
    fn small_components_are_found_and_big_ones_left() {
        let (mask, w, h) = parse(&["#....#", "...##.", "...##.", "#....."]);
        let small = small_components(&mask, w, h, 3);
        assert_eq!(small.count, 2);
        assert!(small.labels[0] != 0 && small.labels[3 * w] != 0);
        // The corner pixel joins the square diagonally: a component of 5.
        assert_eq!(small.labels[5], 0);
        assert_eq!(small.labels[w + 3], 0);
    }

    #[test]
    fn holes_are_found_only_when_enclosed() {
        let (cloud, w, h) = parse(&["#####.", "#..#..", "#####.", "......"]);
        let sky: Vec<bool> = cloud.iter().map(|c| !c).collect();
        let holes = small_holes(&sky, &cloud, w, h, 10);
        assert_eq!(holes.iter().filter(|&&m| m).count(), 2);
        assert!(holes[w + 1] && holes[w + 2]);
        // Too big a hole stays open.
        assert!(small_holes(&sky, &cloud, w, h, 2).iter().all(|&m| !m));
    }

    #[test]
    fn dilation_respects_allowed() {
        let (mut mask, w, h) = parse(&["....", ".#..", "....", "...."]);
        let mut allowed = vec![true; w * h];
        allowed[0] = false;
        dilate(&mut mask, &allowed, w, h, 1);
        assert_eq!(mask.iter().filter(|&&m| m).count(), 8);
        assert!(!mask[0]);
    }
}
