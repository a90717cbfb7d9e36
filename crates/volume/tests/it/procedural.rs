//! The procedural cumulus and stratocumulus, and the homogeneous box.

use cloudfit_volume::procedural::{
    CumulusConfig, StratocumulusConfig, cumulus, homogeneous_box, stratocumulus,
};

/// A quarter-size cloud (70 x 25 x 46): quick, and still shaped like the default.
fn small(seed: u64) -> CumulusConfig {
    CumulusConfig {
        dims: [70, 25, 46],
        seed,
        ..CumulusConfig::default()
    }
}

fn filled_fraction(data: &[f32]) -> f64 {
    data.iter().filter(|&&v| v > 0.0).count() as f64 / data.len() as f64
}

#[test]
fn the_default_is_the_papers_grid() {
    let config = CumulusConfig::default();
    assert_eq!(config.dims, [280, 100, 186]);
    let cloud = cumulus(&config);
    assert_eq!(cloud.dims(), [280, 100, 186]);
    let stats = cloud.stats();
    assert!(stats.min >= 0.0 && stats.max <= 1.0, "{stats:?}");
    assert!(stats.max > 0.9, "the core is dense: {stats:?}");
    let fill = filled_fraction(cloud.data());
    assert!((0.05..0.4).contains(&fill), "fill fraction {fill}");
}

#[test]
fn a_seed_gives_one_cloud_whatever_the_thread_count() {
    let config = small(7);
    let reference = cumulus(&config);
    assert_eq!(cumulus(&config), reference);
    let single = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert_eq!(single.install(|| cumulus(&config)), reference);
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    assert_eq!(three.install(|| cumulus(&config)), reference);
}

#[test]
fn different_seeds_give_different_clouds() {
    let a = cumulus(&small(1));
    let b = cumulus(&small(2));
    let differing = a
        .data()
        .iter()
        .zip(b.data())
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        differing > a.data().len() / 20,
        "only {differing} voxels differ"
    );
}

#[test]
fn densities_lie_in_zero_to_one_and_the_margins_are_empty() {
    for seed in 0..4 {
        let config = CumulusConfig {
            margin: 3,
            ..small(seed)
        };
        let cloud = cumulus(&config);
        let [nx, ny, nz] = cloud.dims();
        let m = config.margin;
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    let v = cloud.get(i, j, k);
                    assert!(
                        (0.0..=1.0).contains(&v),
                        "seed {seed}: {v} at ({i}, {j}, {k})"
                    );
                    let in_margin = [(i, nx), (j, ny), (k, nz)]
                        .iter()
                        .any(|&(c, n)| c < m || c >= n - m);
                    assert!(
                        !in_margin || v == 0.0,
                        "seed {seed}: {v} in the margin at ({i}, {j}, {k})"
                    );
                }
            }
        }
        let fill = filled_fraction(cloud.data());
        assert!(
            (0.04..0.5).contains(&fill),
            "seed {seed}: fill fraction {fill}"
        );
    }
}

#[test]
fn the_cloud_has_a_flat_base_and_a_tall_top() {
    let config = CumulusConfig::default();
    let cloud = cumulus(&config);
    let [nx, ny, nz] = cloud.dims();
    // Filled voxels per horizontal layer.
    let layer: Vec<usize> = (0..ny)
        .map(|j| {
            (0..nx)
                .flat_map(|i| (0..nz).map(move |k| (i, k)))
                .filter(|&(i, k)| cloud.get(i, j, k) > 0.0)
                .count()
        })
        .collect();
    let lowest = layer.iter().position(|&n| n > 0).unwrap();
    let highest = layer.iter().rposition(|&n| n > 0).unwrap();
    let base = (config.base_height * ny as f64) as usize;
    assert!(
        lowest + 3 >= base && lowest <= base + 1,
        "lowest layer {lowest}, base {base}"
    );
    // Flat: a few voxels above its lowest layer the cloud is already about as wide as it gets.
    let widest = *layer.iter().max().unwrap();
    assert!(
        layer[lowest + 3] * 2 > widest,
        "layer {} holds {} of at most {widest}",
        lowest + 3,
        layer[lowest + 3]
    );
    // Tall: it reaches well above its base, and it narrows toward the top (a dome, not a slab).
    assert!(highest > ny * 3 / 4, "highest layer {highest}");
    assert!(
        layer[highest - 5] * 4 < widest,
        "layer {} holds {}",
        highest - 5,
        layer[highest - 5]
    );
}

#[test]
fn a_grid_too_small_for_its_margins_is_empty() {
    let cloud = cumulus(&CumulusConfig {
        dims: [6, 6, 6],
        ..CumulusConfig::default()
    });
    assert!(cloud.data().iter().all(|&v| v == 0.0));
    let cloud = cumulus(&CumulusConfig {
        dims: [1, 1, 1],
        margin: 0,
        ..CumulusConfig::default()
    });
    assert_eq!(cloud.dims(), [1, 1, 1]);
}

#[test]
#[should_panic(expected = "noise_amplitude")]
fn a_nan_knob_panics_naming_it() {
    cumulus(&CumulusConfig {
        noise_amplitude: f64::NAN,
        ..small(0)
    });
}

#[test]
fn homogeneous_box_holds_one_density() {
    let grid = homogeneous_box([3, 4, 5], 0.7).unwrap();
    assert_eq!(grid.dims(), [3, 4, 5]);
    assert!(grid.data().iter().all(|&v| v == 0.7));
    assert!(homogeneous_box([3, 4, 5], -1.0).is_err());
    assert!(homogeneous_box([0, 4, 5], 1.0).is_err());
}

/// Shape statistics of a cloud, over columns (x, z) and their voxels with density above 0.05.
struct Shape {
    /// Fraction of all columns that hold cloud.
    fill: f64,
    /// Voxels from the lowest cloudy voxel to the highest, as a fraction of the largest
    /// horizontal extent of the cloudy columns.
    flatness: f64,
    /// Standard deviation, in voxels, of each cloudy column's lowest cloudy voxel.
    base_spread: f64,
    /// Fraction of the non-zero voxels below 0.3: the share of soft edge.
    soft: f64,
}

fn shape(cloud: &cloudfit_volume::DensityGrid) -> Shape {
    let [nx, ny, nz] = cloud.dims();
    let data = cloud.data();
    let (mut lowest, mut highest) = (ny, 0);
    let (mut x_range, mut z_range) = ((nx, 0), (nz, 0));
    let mut bases = Vec::new();
    for i in 0..nx {
        for k in 0..nz {
            let column = (0..ny).map(|j| data[(i * ny + j) * nz + k]);
            let cloudy: Vec<usize> = column
                .enumerate()
                .filter(|(_, v)| *v > 0.05)
                .map(|(j, _)| j)
                .collect();
            if let (Some(&bottom), Some(&top)) = (cloudy.first(), cloudy.last()) {
                bases.push(bottom as f64);
                (lowest, highest) = (lowest.min(bottom), highest.max(top));
                x_range = (x_range.0.min(i), x_range.1.max(i));
                z_range = (z_range.0.min(k), z_range.1.max(k));
            }
        }
    }
    let mean = bases.iter().sum::<f64>() / bases.len() as f64;
    let variance = bases.iter().map(|b| (b - mean).powi(2)).sum::<f64>() / bases.len() as f64;
    let horizontal = (x_range.1 + 1 - x_range.0).max(z_range.1 + 1 - z_range.0);
    let nonzero = data.iter().filter(|&&v| v > 0.0).count();
    let soft = data.iter().filter(|&&v| v > 0.0 && v < 0.3).count();
    Shape {
        fill: bases.len() as f64 / (nx * nz) as f64,
        flatness: (highest + 1 - lowest) as f64 / horizontal as f64,
        base_spread: variance.sqrt(),
        soft: soft as f64 / nonzero as f64,
    }
}

fn small_layer(seed: u64) -> StratocumulusConfig {
    StratocumulusConfig {
        dims: [96, 16, 72],
        seed,
        ..StratocumulusConfig::default()
    }
}

#[test]
fn a_stratocumulus_seed_gives_one_layer_whatever_the_thread_count() {
    let config = small_layer(5);
    let reference = stratocumulus(&config);
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        assert_eq!(pool.install(|| stratocumulus(&config)), reference);
    }
    let other = stratocumulus(&small_layer(6));
    let differing = reference
        .data()
        .iter()
        .zip(other.data())
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differing > reference.data().len() / 20,
        "{differing} voxels differ"
    );
}

#[test]
fn stratocumulus_densities_are_in_range_and_the_margins_empty() {
    let config = StratocumulusConfig::default();
    let layer = stratocumulus(&config);
    assert_eq!(layer.dims(), config.dims);
    let stats = layer.stats();
    assert!(
        stats.min >= 0.0 && stats.max <= 1.0 && stats.max > 0.5,
        "{stats:?}"
    );
    let [nx, ny, nz] = config.dims;
    let m = config.margin;
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let in_margin =
                    i < m || j < m || k < m || i >= nx - m || j >= ny - m || k >= nz - m;
                if in_margin {
                    assert_eq!(layer.get(i, j, k), 0.0, "voxel ({i}, {j}, {k})");
                }
            }
        }
    }
}

#[test]
fn a_stratocumulus_layer_is_flat_wide_broken_and_soft_unlike_a_cumulus() {
    let dims = [192, 30, 144];
    let layer = shape(&stratocumulus(&StratocumulusConfig {
        dims,
        ..StratocumulusConfig::default()
    }));
    let cumulus = shape(&cumulus(&CumulusConfig {
        dims,
        ..CumulusConfig::default()
    }));
    let print = |name: &str, s: &Shape| {
        println!(
            "{name}: fill {:.3}, flatness {:.3}, base spread {:.2} voxels, soft {:.3}",
            s.fill, s.flatness, s.base_spread, s.soft
        );
    };
    print("stratocumulus", &layer);
    print("cumulus", &cumulus);
    // It covers much of the sky, with holes, in a thin slab on a flat base.
    assert!((0.35..0.8).contains(&layer.fill), "fill {}", layer.fill);
    assert!(
        layer.fill > 2.5 * cumulus.fill,
        "fill {} vs {}",
        layer.fill,
        cumulus.fill
    );
    assert!(layer.flatness < 0.12, "flatness {}", layer.flatness);
    assert!(
        layer.base_spread < 0.5 * cumulus.base_spread,
        "base {}",
        layer.base_spread
    );
    // Softer edges: more of its cloud is thin.
    assert!(
        layer.soft > 1.5 * cumulus.soft,
        "soft {} vs {}",
        layer.soft,
        cumulus.soft
    );
}

#[test]
fn stratocumulus_cover_sets_the_holes() {
    let fill = |cover: f64| {
        shape(&stratocumulus(&StratocumulusConfig {
            cover,
            ..small_layer(3)
        }))
        .fill
    };
    let empty = stratocumulus(&StratocumulusConfig {
        cover: 0.0,
        ..small_layer(3)
    });
    assert!(empty.data().iter().all(|&v| v == 0.0));
    let (half, full) = (fill(0.5), fill(1.0));
    assert!(half < 0.75 * full, "cover 0.5 fills {half}, cover 1 {full}");
    assert!(full > 0.6, "a full layer fills {full} of the columns");
}

#[test]
#[should_panic(expected = "StratocumulusConfig::cover is NaN")]
fn a_nan_stratocumulus_knob_panics_naming_it() {
    stratocumulus(&StratocumulusConfig {
        cover: f64::NAN,
        ..small_layer(1)
    });
}
