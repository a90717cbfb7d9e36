//! The procedural cumulus and the homogeneous box.

use cloudfit_volume::procedural::{CumulusConfig, cumulus, homogeneous_box};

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
