//! One parameter's range and binary coding.

use crate::GaError;

/// One parameter's search range and its quantisation: `bits` bits code `2^bits` evenly spaced
/// values from `min` to `max` inclusive, `value = min + (max - min) * code / (2^bits - 1)`.
///
/// A parameter with `min == max` is fixed: it takes no bits of the genome and always decodes to
/// `min`.
///
/// ```
/// use cloudfit_ga::ParamSpec;
///
/// let kappa = ParamSpec::new(0.0, 1.0, 8)?;
/// assert_eq!(kappa.decode(0), 0.0);
/// assert_eq!(kappa.decode(255), 1.0);
/// assert_eq!(kappa.step(), 1.0 / 255.0);
/// assert_eq!(kappa.encode(0.5), 128); // the nearest of 127/255 and 128/255
/// assert_eq!(ParamSpec::fixed(0.3)?.bits(), 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Lower bound, code 0.
    min: f64,
    /// Upper bound, the top code.
    max: f64,
    /// Bits of the code; 0 for a fixed parameter.
    bits: u32,
}

impl ParamSpec {
    /// The most bits a parameter can have.
    pub const MAX_BITS: u32 = 32;

    /// A parameter searched over `[min, max]` with `bits` bits (ignored, and 0, when
    /// `min == max`).
    ///
    /// # Errors
    ///
    /// [`GaError::ParamRange`] unless `min`, `max` and `max - min` are finite with `min <= max`;
    /// [`GaError::ParamBits`] unless `bits` is in 1..=[`MAX_BITS`](Self::MAX_BITS) (for
    /// `min < max`).
    pub fn new(min: f64, max: f64, bits: u32) -> Result<Self, GaError> {
        if !(min.is_finite() && max.is_finite() && min <= max && (max - min).is_finite()) {
            return Err(GaError::ParamRange { min, max });
        }
        if min == max {
            return Ok(Self { min, max, bits: 0 });
        }
        if !(1..=Self::MAX_BITS).contains(&bits) {
            return Err(GaError::ParamBits { bits });
        }
        Ok(Self { min, max, bits })
    }

    /// A parameter fixed at `value` (no bits).
    ///
    /// # Errors
    ///
    /// [`GaError::ParamRange`] if `value` is not finite.
    pub fn fixed(value: f64) -> Result<Self, GaError> {
        Self::new(value, value, 0)
    }

    /// The lower bound (code 0).
    pub fn min(&self) -> f64 {
        self.min
    }

    /// The upper bound (the top code).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// Bits in the genome; 0 for a fixed parameter.
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// Whether the parameter is fixed (`min == max`).
    pub fn is_fixed(&self) -> bool {
        self.bits == 0
    }

    /// The highest code, `2^bits - 1` (0 for a fixed parameter).
    pub fn top_code(&self) -> u64 {
        (1u64 << self.bits) - 1
    }

    /// The grid spacing `(max - min) / (2^bits - 1)`; 0 for a fixed parameter.
    pub fn step(&self) -> f64 {
        if self.is_fixed() {
            0.0
        } else {
            (self.max - self.min) / self.top_code() as f64
        }
    }

    /// The value of a code: `min + (max - min) * code / (2^bits - 1)`, exactly `max` for the top
    /// code. Codes above the top code decode as the top code.
    pub fn decode(&self, code: u64) -> f64 {
        let top = self.top_code();
        if code >= top {
            self.max
        } else {
            self.min + (self.max - self.min) * code as f64 / top as f64
        }
    }

    /// The code whose value is nearest to `value` (halfway rounds up); values outside the range
    /// give the nearest end's code, NaN gives 0. `encode(decode(code)) == code` for every code.
    pub fn encode(&self, value: f64) -> u64 {
        if self.is_fixed() {
            return 0;
        }
        let top = self.top_code();
        let scaled = (value - self.min) / (self.max - self.min) * top as f64;
        // `as` saturates (NaN -> 0); the clamp keeps the top code.
        ((scaled + 0.5).floor() as u64).min(top)
    }
}
