//! Histograms and the similarity of eq. 5.

use cloudfit_histogram::{
    ChannelHistogram, Histogram, HistogramError, bin_index, channel_similarity, similarity,
};
use proptest::prelude::*;

/// A histogram of all pixels at 256 levels.
fn histogram(pixels: &[[u8; 3]]) -> Histogram {
    Histogram::from_rgb(pixels, None, 256).expect("non-empty image")
}

/// The similarity of two images' full histograms.
fn similarity_of(a: &[[u8; 3]], b: &[[u8; 3]]) -> f64 {
    similarity(&histogram(a), &histogram(b)).expect("same levels")
}

/// One L1 distance case: counts of a, counts of b, expected distance.
fn check_l1(a: &[u32], b: &[u32], expected: f64) {
    let ha = ChannelHistogram::from_counts(a.to_vec()).expect("valid counts");
    let hb = ChannelHistogram::from_counts(b.to_vec()).expect("valid counts");
    assert_eq!(ha.l1_distance(&hb), Ok(expected), "{a:?} vs {b:?}");
    assert_eq!(hb.l1_distance(&ha), Ok(expected), "{b:?} vs {a:?}");
    let total = b.iter().sum();
    assert_eq!(ha.l1_distance_counts(b, total), Ok(expected));
    assert_eq!(channel_similarity(&ha, &hb), Ok(1.0 / (expected + 1.0)));
}

/// A little image of `width x height` pixels with a few colours.
fn test_image(width: usize, height: usize) -> Vec<[u8; 3]> {
    (0..width * height)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            [
                (x * 37 % 256) as u8,
                (y * 11 % 256) as u8,
                ((x + y) % 7) as u8 * 30,
            ]
        })
        .collect()
}

#[test]
fn l1_distances_in_closed_form() {
    check_l1(&[1, 0], &[1, 0], 0.0);
    check_l1(&[1, 0], &[0, 1], 2.0);
    check_l1(&[2, 0], &[1, 1], 1.0);
    check_l1(&[1, 1, 2], &[2, 1, 1], 0.5);
    check_l1(&[3, 0, 0], &[1, 1, 1], 4.0 / 3.0);
    check_l1(&[5, 5], &[1, 1], 0.0);
    check_l1(
        &[u32::MAX, 0],
        &[u32::MAX - 1, 1],
        2.0 / f64::from(u32::MAX),
    );
    check_l1(&[u32::MAX / 2, u32::MAX / 2], &[1, 0], 1.0);
}

#[test]
fn identical_images_give_one() {
    let image = test_image(40, 30);
    assert_eq!(similarity_of(&image, &image), 1.0);
}

#[test]
fn disjoint_images_give_exactly_one_third() {
    let dark = vec![[0u8, 1, 2]; 100];
    let bright: Vec<[u8; 3]> = (0..57).map(|i| [200 + (i % 50) as u8, 255, 128]).collect();
    assert_eq!(similarity_of(&dark, &bright), 1.0 / 3.0);
}

#[test]
fn one_disjoint_channel_gives_exactly_one_third_there() {
    let a = vec![[0u8, 5, 5]; 10];
    let b = vec![[9u8, 5, 5]; 10];
    let (ha, hb) = (histogram(&a), histogram(&b));
    assert_eq!(
        channel_similarity(&ha.channels()[0], &hb.channels()[0]),
        Ok(1.0 / 3.0)
    );
    assert_eq!(similarity(&ha, &hb), Ok((1.0 / 3.0 + 1.0 + 1.0) / 3.0));
}

#[test]
fn tiling_an_image_two_by_two_changes_nothing() {
    let (width, height) = (23, 17);
    let image = test_image(width, height);
    let tiled: Vec<[u8; 3]> = (0..2 * height)
        .flat_map(|y| (0..2 * width).map(move |x| (x % width, y % height)))
        .map(|(x, y)| image[y * width + x])
        .collect();
    let (h, h_tiled) = (histogram(&image), histogram(&tiled));
    for (channel, tiled_channel) in h.channels().iter().zip(h_tiled.channels()) {
        assert_eq!(tiled_channel.total(), 4 * channel.total());
        let fourfold: Vec<u32> = channel.counts().iter().map(|&count| 4 * count).collect();
        assert_eq!(tiled_channel.counts(), fourfold);
    }
    assert_eq!(similarity(&h, &h_tiled), Ok(1.0));
    let other = test_image(31, 9);
    assert_eq!(similarity_of(&image, &other), similarity_of(&tiled, &other));
}

#[test]
fn the_mask_selects_the_compared_pixels() {
    let image = test_image(20, 10);
    let mask: Vec<bool> = (0..image.len()).map(|i| i % 3 == 0).collect();
    let selected: Vec<[u8; 3]> = image
        .iter()
        .zip(&mask)
        .filter(|(_, keep)| **keep)
        .map(|(pixel, _)| *pixel)
        .collect();
    let masked = Histogram::from_rgb(&image, Some(&mask), 256).expect("some pixels selected");
    assert_eq!(masked, histogram(&selected));
    let indices: Vec<usize> = (0..image.len()).filter(|i| i % 3 == 0).collect();
    assert_eq!(
        Histogram::from_rgb_indices(&image, &indices, 256),
        Ok(masked.clone())
    );
    // Changing an unselected pixel changes nothing.
    let mut changed = image.clone();
    changed[1] = [255, 255, 255];
    assert_eq!(Histogram::from_rgb(&changed, Some(&mask), 256), Ok(masked));
}

#[test]
fn fewer_levels_bin_codes_together() {
    assert_eq!(bin_index(0, 16), 0);
    assert_eq!(bin_index(15, 16), 0);
    assert_eq!(bin_index(16, 16), 1);
    assert_eq!(bin_index(255, 16), 15);
    assert_eq!(bin_index(127, 3), 1);
    assert_eq!(bin_index(255, 3), 2);
    let pixels = [[0u8, 100, 255], [15, 101, 254], [16, 200, 0]];
    let h = Histogram::from_rgb(&pixels, None, 16).expect("valid");
    assert_eq!(h.levels(), 16);
    assert_eq!(&h.channels()[0].counts()[..2], &[2, 1]);
    assert_eq!(h.channels()[1].counts()[6], 2);
    assert_eq!(h.channels()[2].counts()[15], 2);
    // One level: every image looks the same.
    let one = Histogram::from_rgb(&pixels, None, 1).expect("valid");
    let other = Histogram::from_rgb(&[[9, 9, 9]], None, 1).expect("valid");
    assert_eq!(similarity(&one, &other), Ok(1.0));
}

#[test]
fn frequencies_sum_to_one() {
    let h = histogram(&test_image(13, 7));
    for channel in h.channels() {
        let sum: f64 = channel.frequencies().sum();
        assert!((sum - 1.0).abs() < 1e-12);
    }
}

#[test]
fn bad_inputs_are_errors_not_nans() {
    let image = test_image(4, 4);
    assert_eq!(
        Histogram::from_rgb(&image, Some(&[false; 16]), 256),
        Err(HistogramError::Empty)
    );
    assert_eq!(
        Histogram::from_rgb(&[], None, 256),
        Err(HistogramError::Empty)
    );
    assert_eq!(
        Histogram::from_rgb_indices(&image, &[], 256),
        Err(HistogramError::Empty)
    );
    assert_eq!(
        Histogram::from_rgb(&image, Some(&[true; 15]), 256),
        Err(HistogramError::MaskLength {
            mask_len: 15,
            pixel_count: 16
        })
    );
    assert_eq!(
        Histogram::from_rgb_indices(&image, &[3, 16], 256),
        Err(HistogramError::IndexOutOfRange {
            index: 16,
            pixel_count: 16
        })
    );
    assert_eq!(
        Histogram::from_rgb(&image, None, 0),
        Err(HistogramError::InvalidLevels { levels: 0 })
    );
    assert_eq!(
        Histogram::from_rgb(&image, None, 257),
        Err(HistogramError::InvalidLevels { levels: 257 })
    );
    assert_eq!(
        ChannelHistogram::from_counts(vec![0, 0]),
        Err(HistogramError::Empty)
    );
    assert_eq!(
        ChannelHistogram::from_counts(vec![]),
        Err(HistogramError::InvalidLevels { levels: 0 })
    );
    assert_eq!(
        ChannelHistogram::from_counts(vec![u32::MAX, 1]),
        Err(HistogramError::TooManyPixels { count: 1 << 32 })
    );
    assert_eq!(
        ChannelHistogram::from_codes(std::iter::empty(), 256),
        Err(HistogramError::Empty)
    );
    let a = ChannelHistogram::from_counts(vec![1, 2, 3]).expect("valid");
    let b = ChannelHistogram::from_counts(vec![1, 2]).expect("valid");
    assert_eq!(
        a.l1_distance(&b),
        Err(HistogramError::LevelMismatch { left: 3, right: 2 })
    );
    assert_eq!(
        a.l1_distance_counts(&[0, 0, 0], 0),
        Err(HistogramError::Empty)
    );
    assert_eq!(
        a.l1_distance_counts(&[1, 1, 1], 4),
        Err(HistogramError::TotalMismatch { sum: 3, total: 4 })
    );
    // Counts far from their claimed total must not overflow into a panic.
    assert_eq!(
        a.l1_distance_counts(&[u32::MAX, u32::MAX, u32::MAX], 1),
        Err(HistogramError::TotalMismatch {
            sum: 3 * u64::from(u32::MAX),
            total: 1
        })
    );
    let h16 = Histogram::from_rgb(&image, None, 16).expect("valid");
    assert_eq!(
        similarity(&h16, &histogram(&image)),
        Err(HistogramError::LevelMismatch {
            left: 16,
            right: 256
        })
    );
    let mismatched = Histogram::from_channels([a.clone(), a.clone(), b]);
    assert_eq!(
        mismatched,
        Err(HistogramError::LevelMismatch { left: 3, right: 2 })
    );
    let message = HistogramError::MaskLength {
        mask_len: 15,
        pixel_count: 16,
    }
    .to_string();
    assert_eq!(
        message,
        "the mask has 15 entries but the image has 16 pixels"
    );
}

#[test]
fn channels_can_be_built_one_at_a_time() {
    let image = test_image(9, 8);
    let channels = [0, 1, 2].map(|c| {
        ChannelHistogram::from_codes(image.iter().map(|pixel| pixel[c]), 256).expect("valid")
    });
    assert_eq!(Histogram::from_channels(channels), Ok(histogram(&image)));
}

/// Images of 1 to 150 pixels with codes from a small range, so that levels are shared.
fn image_strategy() -> impl Strategy<Value = Vec<[u8; 3]>> {
    prop::collection::vec(prop::array::uniform3(0u8..12), 1..150)
}

proptest! {
    #[test]
    fn similarity_is_in_its_range_and_symmetric(a in image_strategy(), b in image_strategy()) {
        let d = similarity_of(&a, &b);
        prop_assert!((1.0 / 3.0..=1.0).contains(&d), "d = {}", d);
        prop_assert_eq!(d, similarity_of(&b, &a));
    }

    #[test]
    fn similarity_ignores_pixel_order(
        (image, shuffled) in image_strategy().prop_flat_map(|image| {
            let shuffled = Just(image.clone()).prop_shuffle();
            (Just(image), shuffled)
        }),
        other in image_strategy(),
    ) {
        prop_assert_eq!(histogram(&image), histogram(&shuffled));
        prop_assert_eq!(similarity_of(&image, &shuffled), 1.0);
        prop_assert_eq!(similarity_of(&image, &other), similarity_of(&shuffled, &other));
    }

    #[test]
    fn raw_counts_agree_with_histograms(a in image_strategy(), b in image_strategy(), levels in 1usize..=256) {
        let ha = Histogram::from_rgb(&a, None, levels).expect("valid");
        let hb = Histogram::from_rgb(&b, None, levels).expect("valid");
        for (ca, cb) in ha.channels().iter().zip(hb.channels()) {
            prop_assert_eq!(ca.l1_distance_counts(cb.counts(), cb.total()), ca.l1_distance(cb));
            let l1 = ca.l1_distance(cb).expect("same levels");
            let by_frequencies: f64 = ca.frequencies().zip(cb.frequencies()).map(|(x, y)| (x - y).abs()).sum();
            prop_assert!((l1 - by_frequencies).abs() < 1e-12);
            prop_assert!((0.0..=2.0).contains(&l1));
        }
    }
}
