//! Where a pixel's reconstruction locations lie: the Owen-scrambled, index-shuffled Sobol
//! pattern of [`crate::sampling::sample`] over (x, y, u, v, t), the lens coordinates mapped
//! to the unit disk; generated eight locations at a time in vector lanes where the processor
//! has AVX2, with the same integers, so the same locations.

use super::gather::Location;
use crate::sampling::{bits_to_unit, hash_u32, hash_words, owen_hash, sobol_bits, square_to_disk};
use std::sync::LazyLock;

/// Where the locations of a pixel lie.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pattern {
    /// Locations per pixel.
    pub rps: u32,
    /// Fixed (u, v, t) for a pinhole image at one lens point and time.
    pub at: Option<[f32; 3]>,
    /// Seed of the per-pixel scrambling.
    pub seed: u32,
}

/// Mixed into every pixel's scrambling seed, so that the locations never repeat the pattern
/// of a renderer that scrambles the same Sobol sequence by `hash(px, py, seed)`, as the
/// built-in one does: with equal seeds the first `spp` locations of each pixel would sit on
/// its samples and the rest fill their gaps, and the reconstruction's error would follow box
/// integration's, which the blend with box takes to be independent of it.
pub const LOCATION_STREAM: u32 = 0x6c6f_6361;

/// Dimensions of a location: x, y, u, v, t.
pub const DIMENSIONS: usize = 5;

/// Locations generated together by [`Pattern::locations`].
const LANES: usize = 8;

/// One 256-entry table per byte of a 32-bit word, for each dimension.
pub type ByteTables = [[[u32; 256]; 4]; DIMENSIONS];

/// `sampling::sample` scrambles the bit-reversed Sobol point of a shuffled index that is
/// itself a bit-reversed hash. The Sobol matrix is linear over GF(2), so the reversed point
/// of the reversed hash is the XOR of one entry per byte of the hash: entry `[dim][p][b]` is
/// `reverse(sobol_bits(reverse(b << 8p), dim))`. Two bit reversals of the four per
/// coordinate cancel this way.
static REVERSED_SOBOL: LazyLock<Box<ByteTables>> = LazyLock::new(|| {
    let mut tables = Box::new([[[0u32; 256]; 4]; DIMENSIONS]);
    for (dim, table) in tables.iter_mut().enumerate() {
        for (position, entries) in table.iter_mut().enumerate() {
            for (byte, entry) in entries.iter_mut().enumerate() {
                let index = ((byte as u32) << (8 * position)).reverse_bits();
                *entry = sobol_bits(index, dim).reverse_bits();
            }
        }
    }
    tables
});

/// The tables from which every location's unscrambled Sobol fractions follow (see
/// [`REVERSED_SOBOL`]): entry `[dim][p][b]`, XORed over the four bytes `b` of the shuffled,
/// bit-reversed index, gives the bit-reversed fraction of dimension `dim`.
pub fn reversed_sobol_tables() -> &'static ByteTables {
    &REVERSED_SOBOL
}

/// The scrambling seeds of one pixel's pattern: the same values `sampling::sample` derives
/// on every call, computed once per pixel.
#[derive(Clone, Copy, Debug)]
pub struct PixelPattern {
    px: u32,
    py: u32,
    shuffle: u32,
    scramble: [u32; DIMENSIONS],
}

impl Pattern {
    /// The scrambling of pixel `(px, py)`: seed `hash(px, py, seed, LOCATION_STREAM)`.
    pub fn pixel(&self, px: u32, py: u32) -> PixelPattern {
        let seed = hash_words(&[px, py, self.seed, LOCATION_STREAM]);
        PixelPattern {
            px,
            py,
            shuffle: hash_u32(seed),
            scramble: std::array::from_fn(|dim| hash_words(&[seed, dim as u32])),
        }
    }

    /// Location `index` of a pixel: Owen-scrambled Sobol over (x, y, u, v, t) exactly as
    /// `sampling::sample(index, dim, hash(px, py, seed, LOCATION_STREAM))`, the lens
    /// coordinates mapped to the unit disk.
    pub fn location(&self, pixel: &PixelPattern, index: u32) -> Location {
        self.location_of_bits(pixel, location_bits(&REVERSED_SOBOL, pixel, index))
    }

    /// Every location of a pixel, in index order: `location(pixel, i)` for `i` in
    /// `0..rps`, the integer part eight at a time.
    pub fn locations(&self, pixel: &PixelPattern, mut emit: impl FnMut(Location)) {
        let tables = &*REVERSED_SOBOL;
        let mut bits = [[0u32; LANES]; DIMENSIONS];
        for first in (0..self.rps).step_by(LANES) {
            lane_bits(tables, pixel, first, &mut bits);
            for lane in 0..LANES.min((self.rps - first) as usize) {
                emit(self.location_of_bits(pixel, lane_of(&bits, lane)));
            }
        }
    }

    /// The location whose five scrambled 32-bit fractions are `bits`.
    #[inline]
    fn location_of_bits(&self, pixel: &PixelPattern, bits: [u32; DIMENSIONS]) -> Location {
        let x = pixel.px as f32 + bits_to_unit(bits[0]);
        let y = pixel.py as f32 + bits_to_unit(bits[1]);
        let (u, v, t) = match self.at {
            Some([u, v, t]) => (u, v, t),
            None => {
                let (u, v) = square_to_disk(bits_to_unit(bits[2]), bits_to_unit(bits[3]));
                (u, v, bits_to_unit(bits[4]))
            }
        };
        Location { x, y, u, v, t }
    }
}

/// The five scrambled fractions of location `index` of a pixel.
#[inline]
fn location_bits(tables: &ByteTables, pixel: &PixelPattern, index: u32) -> [u32; DIMENSIONS] {
    let bytes = owen_hash(index.reverse_bits(), pixel.shuffle).to_le_bytes();
    std::array::from_fn(|dim| {
        let table = &tables[dim];
        let reversed = table[0][bytes[0] as usize]
            ^ table[1][bytes[1] as usize]
            ^ table[2][bytes[2] as usize]
            ^ table[3][bytes[3] as usize];
        owen_hash(reversed, pixel.scramble[dim]).reverse_bits()
    })
}

/// The fractions of locations `first..first + LANES`, dimension by dimension.
fn lane_bits(
    tables: &ByteTables,
    pixel: &PixelPattern,
    first: u32,
    bits: &mut [[u32; LANES]; DIMENSIONS],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2.
        unsafe { lane_bits_avx2(tables, pixel, first, bits) };
        return;
    }
    portable_lane_bits(tables, pixel, first, bits);
}

/// [`lane_bits`] one location at a time.
fn portable_lane_bits(
    tables: &ByteTables,
    pixel: &PixelPattern,
    first: u32,
    bits: &mut [[u32; LANES]; DIMENSIONS],
) {
    for lane in 0..LANES {
        let location = location_bits(tables, pixel, first.wrapping_add(lane as u32));
        for (dimension, value) in bits.iter_mut().zip(location) {
            dimension[lane] = value;
        }
    }
}

/// The fractions of one lane of [`lane_bits`]' output.
#[inline]
fn lane_of(bits: &[[u32; LANES]; DIMENSIONS], lane: usize) -> [u32; DIMENSIONS] {
    std::array::from_fn(|dim| bits[dim][lane])
}

/// [`lane_bits`] in AVX2 registers: the hashes' multiplications in 32-bit lanes, the table
/// lookups as gathers, the bit reversals as byte shuffles.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lane_bits_avx2(
    tables: &ByteTables,
    pixel: &PixelPattern,
    first: u32,
    bits: &mut [[u32; LANES]; DIMENSIONS],
) {
    use std::arch::x86_64::{
        _mm256_add_epi32, _mm256_and_si256, _mm256_i32gather_epi32, _mm256_set1_epi32,
        _mm256_setr_epi32, _mm256_srli_epi32, _mm256_storeu_si256, _mm256_xor_si256,
    };
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let index = _mm256_add_epi32(_mm256_set1_epi32(first as i32), lanes);
    let hashed = hash_lanes(reverse_lanes(index), pixel.shuffle);
    let low_byte = _mm256_set1_epi32(0xff);
    let bytes = [
        _mm256_and_si256(hashed, low_byte),
        _mm256_and_si256(_mm256_srli_epi32::<8>(hashed), low_byte),
        _mm256_and_si256(_mm256_srli_epi32::<16>(hashed), low_byte),
        _mm256_srli_epi32::<24>(hashed),
    ];
    for (dim, out) in bits.iter_mut().enumerate() {
        let table = &tables[dim];
        // SAFETY: every lane of `bytes[p]` is below 256, an index into `table[p]`.
        let entry = |p: usize| unsafe {
            _mm256_i32gather_epi32::<4>(table[p].as_ptr().cast::<i32>(), bytes[p])
        };
        let reversed = _mm256_xor_si256(
            _mm256_xor_si256(entry(0), entry(1)),
            _mm256_xor_si256(entry(2), entry(3)),
        );
        let scrambled = reverse_lanes(hash_lanes(reversed, pixel.scramble[dim]));
        // SAFETY: `out` holds eight u32, 32 bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast(), scrambled) };
    }
}

/// `owen_hash` of each 32-bit lane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn hash_lanes(reversed: std::arch::x86_64::__m256i, seed: u32) -> std::arch::x86_64::__m256i {
    use crate::sampling::OWEN_MULTIPLIERS;
    use std::arch::x86_64::{
        _mm256_add_epi32, _mm256_mullo_epi32, _mm256_set1_epi32, _mm256_xor_si256,
    };
    let mut x = _mm256_add_epi32(reversed, _mm256_set1_epi32(seed as i32));
    for m in OWEN_MULTIPLIERS {
        x = _mm256_xor_si256(x, _mm256_mullo_epi32(x, _mm256_set1_epi32(m as i32)));
    }
    x
}

/// `reverse_bits` of each 32-bit lane: the bytes reversed by a shuffle, then each byte's
/// bits by two lookups of four-bit reversals.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn reverse_lanes(x: std::arch::x86_64::__m256i) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::{
        _mm256_and_si256, _mm256_or_si256, _mm256_set1_epi8, _mm256_setr_epi8, _mm256_shuffle_epi8,
        _mm256_srli_epi16,
    };
    #[rustfmt::skip]
    let byte_order = _mm256_setr_epi8(
        3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12,
        3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12,
    );
    // The four-bit reversal of each nibble, and the same moved to the high nibble.
    #[rustfmt::skip]
    let reversed_low = _mm256_setr_epi8(
        0x0, 0x8, 0x4, 0xc, 0x2, 0xa, 0x6, 0xe, 0x1, 0x9, 0x5, 0xd, 0x3, 0xb, 0x7, 0xf,
        0x0, 0x8, 0x4, 0xc, 0x2, 0xa, 0x6, 0xe, 0x1, 0x9, 0x5, 0xd, 0x3, 0xb, 0x7, 0xf,
    );
    #[rustfmt::skip]
    let reversed_high = _mm256_setr_epi8(
        0x00, -0x80, 0x40, -0x40, 0x20, -0x60, 0x60, -0x20,
        0x10, -0x70, 0x50, -0x30, 0x30, -0x50, 0x70, -0x10,
        0x00, -0x80, 0x40, -0x40, 0x20, -0x60, 0x60, -0x20,
        0x10, -0x70, 0x50, -0x30, 0x30, -0x50, 0x70, -0x10,
    );
    let nibble = _mm256_set1_epi8(0x0f);
    let swapped = _mm256_shuffle_epi8(x, byte_order);
    let low = _mm256_and_si256(swapped, nibble);
    let high = _mm256_and_si256(_mm256_srli_epi16::<4>(swapped), nibble);
    _mm256_or_si256(
        _mm256_shuffle_epi8(reversed_high, low),
        _mm256_shuffle_epi8(reversed_low, high),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::sample;

    #[test]
    fn locations_are_the_shared_sobol_pattern() {
        let pattern = Pattern {
            rps: 64,
            at: None,
            seed: 9,
        };
        for (px, py) in [(0, 0), (17, 3), (1279, 719)] {
            let pixel = pattern.pixel(px, py);
            let seed = hash_words(&[px, py, 9, LOCATION_STREAM]);
            for i in 0..64 {
                let q = pattern.location(&pixel, i);
                assert_eq!(q.x, px as f32 + sample(i, 0, seed));
                assert_eq!(q.y, py as f32 + sample(i, 1, seed));
                let (u, v) = square_to_disk(sample(i, 2, seed), sample(i, 3, seed));
                assert_eq!((q.u, q.v, q.t), (u, v, sample(i, 4, seed)));
            }
        }
    }

    #[test]
    fn locations_never_sit_on_samples_scrambled_by_the_same_seed() {
        for seed in [0, 1] {
            let pattern = Pattern {
                rps: 16,
                at: None,
                seed,
            };
            for (px, py) in [(0, 0), (17, 3)] {
                let pixel = pattern.pixel(px, py);
                let renderer = hash_words(&[px, py, seed]);
                for i in 0..16 {
                    let q = pattern.location(&pixel, i);
                    let sample_x = px as f32 + sample(i, 0, renderer);
                    let sample_y = py as f32 + sample(i, 1, renderer);
                    assert!(
                        (q.x, q.y) != (sample_x, sample_y),
                        "seed {seed}, location {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn locations_in_lanes_are_the_locations_one_by_one() {
        for (rps, at) in [
            (1, None),
            (13, None),
            (128, None),
            (20, Some([0.3, -0.2, 0.7])),
        ] {
            let pattern = Pattern { rps, at, seed: 4 };
            for (px, py) in [(0, 0), (5, 900), (4095, 2)] {
                let pixel = pattern.pixel(px, py);
                let mut all = Vec::new();
                pattern.locations(&pixel, |q| all.push(q));
                let one_by_one: Vec<Location> =
                    (0..rps).map(|i| pattern.location(&pixel, i)).collect();
                assert_eq!(all, one_by_one, "rps {rps}, pixel ({px}, {py})");
            }
        }
    }

    #[test]
    fn vector_and_portable_lane_bits_agree() {
        let pattern = Pattern {
            rps: 8,
            at: None,
            seed: 77,
        };
        let pixel = pattern.pixel(31, 7);
        let mut portable = [[0u32; LANES]; DIMENSIONS];
        let mut dispatched = [[0u32; LANES]; DIMENSIONS];
        for first in [0, 8, 1 << 20, u32::MAX - 3] {
            portable_lane_bits(&REVERSED_SOBOL, &pixel, first, &mut portable);
            lane_bits(&REVERSED_SOBOL, &pixel, first, &mut dispatched);
            assert_eq!(portable, dispatched, "first {first}");
        }
    }
}
