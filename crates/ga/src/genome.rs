//! Bit strings: the genomes.

use std::fmt;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Bits per storage word.
const WORD_BITS: usize = 64;

/// A genome: the parameters' codes side by side as one bit string, in parameter order, each code
/// most significant bit first (fixed parameters take no bits), in the configuration's
/// [`Coding`](crate::Coding).
///
/// Bits past the end of the string are kept zero, so equal bit strings are equal values (and hash
/// alike, which the evaluation cache relies on).
///
/// ```
/// use cloudfit_ga::Genome;
///
/// let genome = Genome::from_bits([true, false, true, true]);
/// assert_eq!(genome.len(), 4);
/// assert_eq!(genome.get(1), Some(false));
/// assert_eq!(genome.to_string(), "1011");
/// ```
#[derive(Clone, PartialEq, Eq, Hash, Default)]
pub struct Genome {
    /// Bit `i` is bit `i % 64` of word `i / 64`.
    words: Vec<u64>,
    /// Number of bits.
    len: usize,
}

impl Genome {
    /// A genome of the given bits, first bit first.
    pub fn from_bits<I: IntoIterator<Item = bool>>(bits: I) -> Self {
        let mut genome = Self::default();
        for bit in bits {
            if genome.len % WORD_BITS == 0 {
                genome.words.push(0);
            }
            if bit {
                genome.words[genome.len / WORD_BITS] |= 1 << (genome.len % WORD_BITS);
            }
            genome.len += 1;
        }
        genome
    }

    /// All-zero bits.
    pub(crate) fn zeros(len: usize) -> Self {
        Self {
            words: vec![0; len.div_ceil(WORD_BITS)],
            len,
        }
    }

    /// Uniformly random bits.
    pub(crate) fn random(len: usize, rng: &mut ChaCha8Rng) -> Self {
        let mut genome = Self::zeros(len);
        for word in &mut genome.words {
            *word = rng.random();
        }
        genome.clear_tail();
        genome
    }

    /// The number of bits.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the genome has no bits (every parameter fixed).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bit `index`, or `None` past the end.
    pub fn get(&self, index: usize) -> Option<bool> {
        (index < self.len).then(|| self.words[index / WORD_BITS] >> (index % WORD_BITS) & 1 == 1)
    }

    /// The bits, first bit first.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = bool> + '_ {
        (0..self.len).map(|index| self.words[index / WORD_BITS] >> (index % WORD_BITS) & 1 == 1)
    }

    /// The `bits`-bit integer starting at bit `offset`, most significant bit first (in range).
    pub(crate) fn read_bits(&self, offset: usize, bits: u32) -> u64 {
        (offset..offset + bits as usize).fold(0, |code, index| {
            code << 1 | (self.words[index / WORD_BITS] >> (index % WORD_BITS) & 1)
        })
    }

    /// Writes a `bits`-bit integer at bit `offset`, most significant bit first (in range).
    pub(crate) fn write_bits(&mut self, offset: usize, bits: u32, code: u64) {
        for k in 0..bits as usize {
            let index = offset + k;
            let bit = code >> (bits as usize - 1 - k) & 1;
            let word = &mut self.words[index / WORD_BITS];
            *word = (*word & !(1 << (index % WORD_BITS))) | bit << (index % WORD_BITS);
        }
    }

    /// Flips bit `index` (in range).
    pub(crate) fn flip(&mut self, index: usize) {
        self.words[index / WORD_BITS] ^= 1 << (index % WORD_BITS);
    }

    /// Exchanges with `other` (same length) the bits where `mask(word_index)` has ones.
    pub(crate) fn swap_masked(&mut self, other: &mut Self, mut mask: impl FnMut(usize) -> u64) {
        for (index, (mine, theirs)) in self.words.iter_mut().zip(&mut other.words).enumerate() {
            let swapped = (*mine ^ *theirs) & mask(index);
            *mine ^= swapped;
            *theirs ^= swapped;
        }
        self.clear_tail();
        other.clear_tail();
    }

    /// Exchanges with `other` (same length) the bits in `[start, end)`.
    pub(crate) fn swap_range(&mut self, other: &mut Self, start: usize, end: usize) {
        self.swap_masked(other, |word| range_mask(word, start, end));
    }

    /// Zeroes the bits past the end.
    fn clear_tail(&mut self) {
        let used = self.len % WORD_BITS;
        if used != 0
            && let Some(last) = self.words.last_mut()
        {
            *last &= (1 << used) - 1;
        }
    }
}

/// The bits of word `word` that lie in the bit range `[start, end)`.
fn range_mask(word: usize, start: usize, end: usize) -> u64 {
    let (word_start, word_end) = (word * WORD_BITS, (word + 1) * WORD_BITS);
    let (lo, hi) = (
        start.clamp(word_start, word_end),
        end.clamp(word_start, word_end),
    );
    if lo >= hi {
        return 0;
    }
    let width = hi - lo;
    let ones = if width == WORD_BITS {
        u64::MAX
    } else {
        (1 << width) - 1
    };
    ones << (lo - word_start)
}

impl fmt::Display for Genome {
    /// The bits as `0` and `1`, first bit first.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for bit in self.iter() {
            f.write_str(if bit { "1" } else { "0" })?;
        }
        Ok(())
    }
}

impl fmt::Debug for Genome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Genome({self})")
    }
}
