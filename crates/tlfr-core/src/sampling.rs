//! Low-discrepancy sample patterns: Owen-scrambled Sobol points with per-pattern shuffling.
//!
//! Both the renderer (input samples over x, y, u, v, t and the light) and the reconstruction
//! (dense reconstruction locations) draw from here. Each pattern is identified by a 32-bit
//! seed, typically a hash of the pixel and a global seed, so neighbouring pixels are
//! decorrelated while each pixel's points stay well stratified. Results depend only on
//! `(index, dimension, seed)`, never on the thread that asks.

/// Number of Sobol dimensions available.
pub const SOBOL_DIMENSIONS: usize = 8;

/// (degree s, coefficients a, initial direction numbers m) of dimensions 2.. (Joe and Kuo).
const PRIMITIVES: [(u32, u32, [u32; 5]); SOBOL_DIMENSIONS - 1] = [
    (1, 0, [1, 0, 0, 0, 0]),
    (2, 1, [1, 3, 0, 0, 0]),
    (3, 1, [1, 3, 1, 0, 0]),
    (3, 2, [1, 1, 1, 0, 0]),
    (4, 1, [1, 1, 3, 3, 0]),
    (4, 4, [1, 3, 5, 13, 0]),
    (5, 2, [1, 1, 5, 5, 17]),
];

const fn direction_numbers() -> [[u32; 32]; SOBOL_DIMENSIONS] {
    let mut v = [[0u32; 32]; SOBOL_DIMENSIONS];
    let mut i = 0;
    while i < 32 {
        v[0][i] = 1 << (31 - i);
        i += 1;
    }
    let mut d = 1;
    while d < SOBOL_DIMENSIONS {
        let (s, a, m) = PRIMITIVES[d - 1];
        let s = s as usize;
        let mut i = 0;
        while i < 32 {
            if i < s {
                v[d][i] = m[i] << (31 - i);
            } else {
                let mut value = v[d][i - s] ^ (v[d][i - s] >> s);
                let mut k = 1;
                while k < s {
                    if (a >> (s - 1 - k)) & 1 == 1 {
                        value ^= v[d][i - k];
                    }
                    k += 1;
                }
                v[d][i] = value;
            }
            i += 1;
        }
        d += 1;
    }
    v
}

static DIRECTIONS: [[u32; 32]; SOBOL_DIMENSIONS] = direction_numbers();

/// The direction numbers bit-major, so that all dimensions of a bit are contiguous.
static DIRECTIONS_BY_BIT: [[u32; SOBOL_DIMENSIONS]; 32] = {
    let mut t = [[0u32; SOBOL_DIMENSIONS]; 32];
    let mut bit = 0;
    while bit < 32 {
        let mut d = 0;
        while d < SOBOL_DIMENSIONS {
            t[bit][d] = DIRECTIONS[d][bit];
            d += 1;
        }
        bit += 1;
    }
    t
};

/// All dimensions of the unscrambled Sobol point `index` at once, in one pass over its bits
/// (entry `d` equals `sobol_bits(index, d)`); cheaper when a caller needs several dimensions.
#[inline]
pub fn sobol_bits_all(mut index: u32) -> [u32; SOBOL_DIMENSIONS] {
    let mut result = [0u32; SOBOL_DIMENSIONS];
    let mut bit = 0;
    while index != 0 {
        let mask = 0u32.wrapping_sub(index & 1);
        for (r, d) in result.iter_mut().zip(&DIRECTIONS_BY_BIT[bit]) {
            *r ^= d & mask;
        }
        index >>= 1;
        bit += 1;
    }
    result
}

/// The unscrambled Sobol point `index` in dimension `dim`, as a 32-bit fixed-point fraction.
#[inline]
pub fn sobol_bits(mut index: u32, dim: usize) -> u32 {
    let directions = &DIRECTIONS[dim];
    let mut result = 0;
    let mut bit = 0;
    while index != 0 {
        if index & 1 == 1 {
            result ^= directions[bit];
        }
        index >>= 1;
        bit += 1;
    }
    result
}

/// A well-mixing 32-bit hash (a murmur-style finaliser).
#[inline]
pub fn hash_u32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x21f0_aaad);
    x ^= x >> 15;
    x = x.wrapping_mul(0x735a_2d97);
    x ^= x >> 15;
    x
}

/// Hashes a list of words into one seed.
pub fn hash_words(words: &[u32]) -> u32 {
    words.iter().fold(0x9e37_79b9, |h, &w| {
        hash_u32(h ^ w.wrapping_add(0x7f4a_7c15).wrapping_add(h << 6))
    })
}

/// Hash-based approximation of a nested uniform (Owen) scramble of a 32-bit fraction.
#[inline]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    owen_hash(x.reverse_bits(), seed).reverse_bits()
}

/// The multipliers of [`owen_hash`], in the order applied.
pub const OWEN_MULTIPLIERS: [u32; 4] = [0x6c50_b47c, 0xb82f_1e52, 0xc7af_e638, 0x8d22_f6e6];

/// The core of [`owen_scramble`] on a bit-reversed fraction: each output bit depends only
/// on the input bits below it (the more significant bits of the fraction).
#[inline]
pub fn owen_hash(reversed: u32, seed: u32) -> u32 {
    let mut x = reversed.wrapping_add(seed);
    for m in OWEN_MULTIPLIERS {
        x ^= x.wrapping_mul(m);
    }
    x
}

/// Converts a 32-bit fixed-point fraction to a float in [0, 1).
#[inline]
pub fn bits_to_unit(bits: u32) -> f32 {
    // 24 bits keep the result strictly below 1 after rounding.
    (bits >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Point `index` in dimension `dim` of the Owen-scrambled, index-shuffled Sobol pattern
/// identified by `seed`, in [0, 1).
///
/// Within one seed, the first 2^k points of any dimension are stratified into 2^k intervals,
/// and dimension pairs (0, 1), (2, 3) keep their (0, 2)-sequence property.
#[inline]
pub fn sample(index: u32, dim: usize, seed: u32) -> f32 {
    let shuffled = owen_scramble(index, hash_u32(seed));
    let bits = sobol_bits(shuffled, dim);
    bits_to_unit(owen_scramble(bits, hash_words(&[seed, dim as u32])))
}

/// The coordinate `pixel + offset` for an offset in [0, 1), kept strictly inside the pixel.
///
/// In float32, `300 + 0.99999994` rounds to 301: such a sample would fall in the next pixel
/// (or outside the image), so the sum is clamped to the largest float below `pixel + 1`.
#[inline]
pub fn pixel_coordinate(pixel: u32, offset: f32) -> f32 {
    let end = (pixel + 1) as f32;
    let largest_inside = f32::from_bits(end.to_bits() - 1);
    (pixel as f32 + offset).min(largest_inside)
}

/// Maps a point of the unit square to the unit disk, preserving stratification
/// (Shirley-Chiu concentric mapping).
pub fn square_to_disk(a: f32, b: f32) -> (f32, f32) {
    let (sx, sy) = (2.0 * a - 1.0, 2.0 * b - 1.0);
    if sx == 0.0 && sy == 0.0 {
        return (0.0, 0.0);
    }
    let (r, theta) = if sx.abs() > sy.abs() {
        (sx, std::f32::consts::FRAC_PI_4 * (sy / sx))
    } else {
        (
            sy,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (sx / sy),
        )
    };
    let (x, y) = (r * theta.cos(), r * theta.sin());
    (x.clamp(-1.0, 1.0), y.clamp(-1.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_points_are_stratified_in_every_dimension() {
        for seed in [0, 7, 123_456] {
            for dim in 0..SOBOL_DIMENSIONS {
                let mut strata = [false; 64];
                for i in 0..64 {
                    let x = sample(i, dim, seed);
                    assert!((0.0..1.0).contains(&x));
                    strata[(x * 64.0) as usize] = true;
                }
                assert!(strata.iter().all(|&s| s), "dim {dim} seed {seed}");
            }
        }
    }

    #[test]
    fn pairs_are_two_dimensionally_stratified() {
        for (d0, d1) in [(0, 1), (2, 3)] {
            let mut cells = [false; 16];
            for i in 0..16 {
                let (a, b) = (sample(i, d0, 42), sample(i, d1, 42));
                cells[(a * 4.0) as usize * 4 + (b * 4.0) as usize] = true;
            }
            assert!(cells.iter().all(|&c| c), "dims {d0},{d1}");
        }
    }

    #[test]
    fn seeds_decorrelate_patterns() {
        let a: Vec<f32> = (0..8).map(|i| sample(i, 0, 1)).collect();
        let b: Vec<f32> = (0..8).map(|i| sample(i, 0, 2)).collect();
        assert_ne!(a, b);
    }

    #[test]
    fn all_dimensions_at_once_match_one_at_a_time() {
        for index in [0, 1, 2, 77, 1 << 20, 0xdead_beef, u32::MAX] {
            let all = sobol_bits_all(index);
            for (dim, bits) in all.iter().enumerate() {
                assert_eq!(*bits, sobol_bits(index, dim), "index {index} dim {dim}");
            }
        }
    }

    #[test]
    fn pixel_coordinates_stay_inside_their_pixel() {
        for pixel in [0, 1, 300, 4095, 65_535] {
            let x = pixel_coordinate(pixel, 0.999_999_94);
            assert!(
                x < (pixel + 1) as f32 && x >= pixel as f32,
                "pixel {pixel}: {x}"
            );
            assert_eq!(pixel_coordinate(pixel, 0.0), pixel as f32);
        }
    }

    #[test]
    fn disk_mapping_stays_inside_the_unit_disk() {
        for i in 0..256 {
            let (x, y) = square_to_disk(sample(i, 2, 3), sample(i, 3, 3));
            assert!(x * x + y * y <= 1.0 + 1e-6);
        }
    }
}
