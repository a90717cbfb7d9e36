//! What the render's histograms are compared with: the photo's, over the same pixels when the
//! photo shows the volume's own cloud, over its own cloud otherwise.

use cloudfit_histogram::ChannelHistogram;

use crate::EstimateError;

/// The photo's side of a histogram comparison.
#[derive(Clone, Debug)]
pub enum PhotoTarget {
    /// The photo shows another cloud than the volume's: its histograms over its own cloud
    /// pixels, compared with the render's over the render's (the paper's way; only the colours
    /// can be matched, not their places).
    Histograms([ChannelHistogram; 3]),
    /// The photo shows the volume's own cloud through the scene's camera: its codes at the
    /// render's compared pixels, in their order. Every subset of pixels is then compared with
    /// the same pixels of the photo, so the comparison does not depend on whether a faint rim
    /// pixel belongs to the mask, and a subset adds no sampling noise.
    SamePixels {
        /// The photo's codes, one per compared render pixel.
        codes: Vec<[u8; 3]>,
        /// Their histograms.
        whole: [ChannelHistogram; 3],
    },
}

/// The histograms (256 levels) of `codes`, per channel; `None` when there are none.
fn histograms_of(codes: impl Iterator<Item = [u8; 3]> + Clone) -> Option<[ChannelHistogram; 3]> {
    let channel = |c: usize| ChannelHistogram::from_codes(codes.clone().map(|p| p[c]), 256).ok();
    Some([channel(0)?, channel(1)?, channel(2)?])
}

impl PhotoTarget {
    /// The photo's `codes` at the render's compared pixels, in their order.
    ///
    /// # Errors
    /// [`EstimateError::Input`] when there are none.
    pub fn same_pixels(codes: Vec<[u8; 3]>) -> Result<Self, EstimateError> {
        let whole = histograms_of(codes.iter().copied()).ok_or_else(|| {
            EstimateError::Input("no pixel to compare the photo and the render over".into())
        })?;
        Ok(Self::SamePixels { codes, whole })
    }

    /// The histograms the render over `subset` (indices into the compared pixels; all of them
    /// when `None`) is compared with: the photo's over the same pixels, or over its own cloud.
    pub fn over(&self, subset: Option<&[u32]>) -> [ChannelHistogram; 3] {
        match (self, subset) {
            (Self::Histograms(histograms), _) => histograms.clone(),
            (Self::SamePixels { whole, .. }, None) => whole.clone(),
            (Self::SamePixels { codes, whole }, Some(subset)) => {
                histograms_of(subset.iter().map(|&i| codes[i as usize]))
                    .unwrap_or_else(|| whole.clone())
            }
        }
    }

    /// Whether the photo is compared over the render's own pixels.
    pub fn is_same_pixels(&self) -> bool {
        matches!(self, Self::SamePixels { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_subset_is_compared_with_the_same_pixels_of_the_photo() {
        let codes = vec![[10, 20, 30], [40, 50, 60], [10, 200, 30]];
        let target = PhotoTarget::same_pixels(codes).unwrap();
        let whole = target.over(None);
        assert_eq!(whole[1].total(), 3);
        let two = target.over(Some(&[0, 2]));
        assert_eq!(two[0].counts()[10], 2);
        assert_eq!(two[1].counts()[20], 1);
        assert_eq!(two[1].counts()[200], 1);
        assert_eq!(two[1].counts()[50], 0);
        assert!(PhotoTarget::same_pixels(Vec::new()).is_err());
    }
}
