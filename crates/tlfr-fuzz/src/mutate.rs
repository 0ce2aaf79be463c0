//! A deterministic, format-aware mutator: byte and bit edits, 32-bit words replaced by
//! absurd floats and integers (sample records are little-endian f32), numbers in text replaced
//! by absurd numbers (headers, JSON, v1.3 text), format tokens inserted, blocks deleted or
//! duplicated, and splices with other seeds. The checksums and lengths these edits break are
//! repaired by [`crate::framing`] when the input's flags ask, so the edits reach the values
//! behind them.

/// Numbers, as text, that a mutation writes over a number in a text input.
pub const INTERESTING_NUMBERS: [&str; 24] = [
    "0",
    "-0",
    "1",
    "-1",
    "0.5",
    "1e-45",
    "1e-300",
    "3e38",
    "-3e38",
    "3.5e38",
    "1e300",
    "-1e30",
    "65536",
    "65537",
    "1048576",
    "1048577",
    "2147483648",
    "4294967295",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999",
    "NaN",
    "inf",
    "-inf",
];

/// Floats a mutation writes over an aligned 32-bit word.
const INTERESTING_FLOATS: [f32; 20] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    0.999_999_94,
    1.000_000_1,
    f32::MIN_POSITIVE,
    1e-45,
    1e-30,
    1e30,
    -1e30,
    3e38,
    -3e38,
    f32::MAX,
    1e7,
    -7.5e15,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
];

/// Integers a mutation writes over an aligned 32-bit word.
const INTERESTING_INTS: [u32; 10] = [
    0,
    1,
    64,
    0xffff,
    0x1_0000,
    0x10_0000,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];

/// The largest input a mutation produces.
pub const MAX_INPUT_BYTES: usize = 1 << 20;

/// A small, fast, seedable generator (SplitMix64): the same seed gives the same mutations on
/// every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A uniform integer in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// True with probability `1 / n`.
    pub fn one_in(&mut self, n: usize) -> bool {
        self.below(n) == 0
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// What a mutation may draw on besides the input: other seeds to splice and format tokens.
pub struct Material<'a> {
    /// Inputs to splice with.
    pub others: &'a [&'a [u8]],
    /// Tokens of the format.
    pub tokens: &'a [Vec<u8>],
    /// Bytes at the start that are not data (a flags byte), left alone most of the time.
    pub preamble: usize,
}

/// `input` with 1 to 4 random edits.
pub fn mutate(input: &[u8], material: &Material, rng: &mut Rng) -> Vec<u8> {
    let mut out = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        edit(&mut out, material, rng);
    }
    // Repairs stay on for most inputs: restore the preamble three times in four.
    if !rng.one_in(4) {
        let keep = material.preamble.min(input.len()).min(out.len());
        out[..keep].copy_from_slice(&input[..keep]);
    }
    out.truncate(MAX_INPUT_BYTES);
    out
}

fn edit(out: &mut Vec<u8>, material: &Material, rng: &mut Rng) {
    match rng.below(12) {
        0 => flip_bit(out, rng),
        1 => set_byte(out, rng),
        2 | 3 => set_float(out, rng),
        4 => set_int(out, rng),
        5 | 6 => set_number(out, rng),
        7 => insert_token(out, material.tokens, rng),
        8 => delete_block(out, rng),
        9 => duplicate_block(out, rng),
        10 => splice(out, material.others, rng),
        _ => truncate(out, rng),
    }
}

fn flip_bit(out: &mut [u8], rng: &mut Rng) {
    if !out.is_empty() {
        let at = rng.below(out.len());
        out[at] ^= 1 << rng.below(8);
    }
}

fn set_byte(out: &mut [u8], rng: &mut Rng) {
    if !out.is_empty() {
        let at = rng.below(out.len());
        out[at] = *rng.pick(&[0u8, 1, 0x7f, 0x80, 0xff, b'0', b'9', b'-', b'.', b'e', b' ']);
    }
}

/// Offset of a random 32-bit word, aligned to 4 bytes from a random phase (records start at
/// different offsets in different formats).
fn word_offset(len: usize, rng: &mut Rng) -> Option<usize> {
    (len >= 4).then(|| {
        let phase = rng.below((len - 3).min(4));
        let words = (len - phase) / 4;
        phase + 4 * rng.below(words)
    })
}

fn set_float(out: &mut [u8], rng: &mut Rng) {
    if let Some(at) = word_offset(out.len(), rng) {
        let value = *rng.pick(&INTERESTING_FLOATS);
        out[at..at + 4].copy_from_slice(&value.to_le_bytes());
    }
}

fn set_int(out: &mut [u8], rng: &mut Rng) {
    if let Some(at) = word_offset(out.len(), rng) {
        let value = *rng.pick(&INTERESTING_INTS);
        let bytes = if rng.one_in(2) {
            value.to_le_bytes()
        } else {
            value.to_be_bytes()
        };
        out[at..at + 4].copy_from_slice(&bytes);
    }
}

fn is_number_byte(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E')
}

/// Replaces the first number after a random offset (wrapping around) with an interesting one.
fn set_number(out: &mut Vec<u8>, rng: &mut Rng) {
    if out.is_empty() {
        return;
    }
    let from = rng.below(out.len());
    let digit = (from..out.len())
        .chain(0..from)
        .find(|&i| out[i].is_ascii_digit());
    let Some(start) = digit else {
        return;
    };
    let start = (0..start)
        .rev()
        .take_while(|&i| is_number_byte(out[i]))
        .last()
        .unwrap_or(start);
    let end = (start..out.len())
        .find(|&i| !is_number_byte(out[i]))
        .unwrap_or(out.len());
    let number = rng.pick(&INTERESTING_NUMBERS).as_bytes();
    out.splice(start..end, number.iter().copied());
}

fn insert_token(out: &mut Vec<u8>, tokens: &[Vec<u8>], rng: &mut Rng) {
    if tokens.is_empty() {
        return;
    }
    let token = rng.pick(tokens).clone();
    let at = rng.below(out.len() + 1);
    if rng.one_in(2) && at + token.len() <= out.len() {
        out[at..at + token.len()].copy_from_slice(&token);
    } else {
        out.splice(at..at, token);
    }
}

/// A random block: start and length, lengths favouring a few bytes or whole records.
fn block(len: usize, rng: &mut Rng) -> Option<(usize, usize)> {
    (len > 0).then(|| {
        let start = rng.below(len);
        let size = *rng.pick(&[1usize, 2, 4, 8, 56, 64, 200, 4096]);
        (start, size.min(len - start))
    })
}

fn delete_block(out: &mut Vec<u8>, rng: &mut Rng) {
    if let Some((start, size)) = block(out.len(), rng) {
        out.drain(start..start + size);
    }
}

fn duplicate_block(out: &mut Vec<u8>, rng: &mut Rng) {
    if let Some((start, size)) = block(out.len(), rng) {
        let copy = out[start..start + size].to_vec();
        let at = rng.below(out.len() + 1);
        out.splice(at..at, copy);
    }
}

/// Keeps a random head of the input and appends a random tail of another.
fn splice(out: &mut Vec<u8>, others: &[&[u8]], rng: &mut Rng) {
    if others.is_empty() {
        return;
    }
    let other = *rng.pick(others);
    let head = rng.below(out.len() + 1);
    let tail = rng.below(other.len() + 1);
    out.truncate(head);
    out.extend_from_slice(&other[tail..]);
}

fn truncate(out: &mut Vec<u8>, rng: &mut Rng) {
    let len = rng.below(out.len() + 1);
    out.truncate(len);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_mutations() {
        let input: Vec<u8> = (0..200u8).collect();
        let tokens = vec![b"Width ".to_vec()];
        let material = Material {
            others: &[b"Height 3\n"],
            tokens: &tokens,
            preamble: 1,
        };
        let run = |seed| {
            let mut rng = Rng::new(seed);
            (0..50)
                .map(|_| mutate(&input, &material, &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn numbers_in_text_are_replaced_whole() {
        let mut rng = Rng::new(1);
        let mut text = b"Width 320\n".to_vec();
        set_number(&mut text, &mut rng);
        let line = String::from_utf8(text).unwrap();
        let value = line.trim_end().strip_prefix("Width ").unwrap();
        assert!(INTERESTING_NUMBERS.contains(&value), "{line}");
    }
}
