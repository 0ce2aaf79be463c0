//! Parallel, deterministic decoding of fixed-stride little-endian sample records, shared by
//! the v1.3 binary and the native readers.
//!
//! The data is split into chunks of whole records; each chunk is decoded and validated by one
//! rayon task straight into its slice of a pre-sized output, so the result (and the first
//! invalid sample reported) does not depend on the thread count.

use crate::sample::{validate_sample, Sample};
use memmap2::Mmap;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Records decoded by one parallel task.
const CHUNK_RECORDS: usize = 1 << 15;

/// The little-endian f32 at float index `index` of `record`.
#[inline]
pub(crate) fn f32_at(record: &[u8], index: usize) -> f32 {
    let bytes = [
        record[4 * index],
        record[4 * index + 1],
        record[4 * index + 2],
        record[4 * index + 3],
    ];
    f32::from_le_bytes(bytes)
}

/// An extra per-sample channel stored inside each record.
pub(crate) struct ExtraField {
    /// Float index of the channel's first component inside a record.
    pub float_offset: usize,
    /// Number of f32 components.
    pub components: usize,
    /// Field name reported when a value is not finite.
    pub field: &'static str,
    /// Name of the channel inside that field, when the field name alone does not say it.
    pub label: Option<String>,
}

/// How the records of one data block are laid out.
pub(crate) struct RecordLayout<'a> {
    /// Bytes per record.
    pub stride: usize,
    /// Decodes the core fields of one record.
    pub core: fn(&[u8]) -> Sample,
    /// Extra channels stored in each record.
    pub extras: &'a [ExtraField],
    /// Whether to compute the CRC-32 of the data.
    pub checksum: bool,
}

/// The first invalid sample found: `(index, field, problem)`.
pub(crate) type Invalid = (u64, &'static str, String);

/// What decoding a data block produced.
pub(crate) struct Decoded {
    /// The samples, in storage order.
    pub samples: Vec<Sample>,
    /// One array per extra field, `components` values per sample.
    pub extras: Vec<Vec<f32>>,
    /// CRC-32 of the data, when requested.
    pub crc32: u32,
    /// The invalid sample with the lowest index, if any.
    pub first_invalid: Option<Invalid>,
}

/// Where the data lies: a memory map and the byte range of the records inside it.
pub(crate) struct MappedData<'a> {
    /// The whole mapped file.
    pub map: &'a Mmap,
    /// Byte offset of the first record.
    pub offset: usize,
    /// Number of records.
    pub count: usize,
}

impl MappedData<'_> {
    /// Tells the kernel that a processed range is no longer needed, so that the pages of a file
    /// much larger than memory do not all stay resident (they are re-read from the page cache
    /// if touched again).
    fn release(&self, start: usize, len: usize) {
        #[cfg(unix)]
        // SAFETY: the map is a read-only shared file mapping; MADV_DONTNEED only drops the
        // process's page-table entries, and later accesses re-read the same file contents.
        unsafe {
            let _ = self
                .map
                .unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, len);
        }
        #[cfg(not(unix))]
        let _ = (start, len);
    }
}

/// Decodes and validates `data.count` records against a `width` x `height` image.
pub(crate) fn decode(data: &MappedData, layout: &RecordLayout, width: u32, height: u32) -> Decoded {
    let count = data.count;
    let bytes = &data.map[data.offset..data.offset + count * layout.stride];
    let mut samples: Vec<Sample> = Vec::with_capacity(count);
    let mut extras: Vec<Vec<f32>> = layout
        .extras
        .iter()
        .map(|e| vec![0.0f32; count * e.components])
        .collect();

    // Per chunk: the output slice of every extra channel.
    let mut extra_chunks: Vec<Vec<&mut [f32]>> = (0..count.div_ceil(CHUNK_RECORDS))
        .map(|_| Vec::with_capacity(extras.len()))
        .collect();
    for (values, field) in extras.iter_mut().zip(layout.extras) {
        for (chunk, slot) in values
            .chunks_mut(CHUNK_RECORDS * field.components)
            .zip(extra_chunks.iter_mut())
        {
            slot.push(chunk);
        }
    }

    let results: Vec<(Option<Invalid>, crc32fast::Hasher)> = samples.spare_capacity_mut()[..count]
        .par_chunks_mut(CHUNK_RECORDS)
        .zip(extra_chunks.into_par_iter())
        .enumerate()
        .map(|(chunk_index, (out, mut extra_out))| {
            let first = chunk_index * CHUNK_RECORDS;
            let start = first * layout.stride;
            let chunk_bytes = &bytes[start..start + out.len() * layout.stride];
            let result = decode_chunk(
                chunk_bytes,
                first,
                layout,
                out,
                &mut extra_out,
                width,
                height,
            );
            data.release(data.offset + start, chunk_bytes.len());
            result
        })
        .collect();
    // SAFETY: every chunk of the first `count` elements was fully written by `decode_chunk`.
    unsafe { samples.set_len(count) };

    let mut crc = crc32fast::Hasher::new();
    let mut first_invalid = None;
    for (invalid, chunk_crc) in results {
        crc.combine(&chunk_crc);
        if first_invalid.is_none() {
            first_invalid = invalid;
        }
    }
    Decoded {
        samples,
        extras,
        crc32: crc.finalize(),
        first_invalid,
    }
}

/// Decodes one chunk of records into `out` and the extra slices; returns the first invalid
/// sample of the chunk and the chunk's CRC state.
fn decode_chunk(
    bytes: &[u8],
    first: usize,
    layout: &RecordLayout,
    out: &mut [MaybeUninit<Sample>],
    extra_out: &mut [&mut [f32]],
    width: u32,
    height: u32,
) -> (Option<Invalid>, crc32fast::Hasher) {
    let mut invalid: Option<Invalid> = None;
    for (i, (record, slot)) in bytes.chunks_exact(layout.stride).zip(out).enumerate() {
        let sample = (layout.core)(record);
        slot.write(sample);
        if invalid.is_none() {
            invalid = validate_sample(&sample, width, height)
                .map(|(field, problem)| ((first + i) as u64, field, problem));
        }
        for (field, values) in layout.extras.iter().zip(extra_out.iter_mut()) {
            let dst = &mut values[i * field.components..(i + 1) * field.components];
            for (c, value) in dst.iter_mut().enumerate() {
                *value = f32_at(record, field.float_offset + c);
                if invalid.is_none() && !value.is_finite() {
                    let problem = match &field.label {
                        None => format!("is not finite ({value})"),
                        Some(label) => {
                            format!("`{label}` component {c} is not finite ({value})")
                        }
                    };
                    invalid = Some(((first + i) as u64, field.field, problem));
                }
            }
        }
    }
    let mut crc = crc32fast::Hasher::new();
    if layout.checksum {
        crc.update(bytes);
    }
    (invalid, crc)
}
