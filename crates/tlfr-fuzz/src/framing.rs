//! How a fuzz input becomes the files a reader opens, with the format-aware repairs that let
//! mutations reach past checksums and length checks.
//!
//! Inputs of the formats with checksums or redundant lengths start with one flags byte:
//! [`FIX_CHECKSUMS`] recomputes every checksum after mutation (native header and section
//! CRC-32s, PNG chunk CRCs) and [`FIX_LENGTHS`] makes the redundant sizes agree with the
//! data (native `sample_count`/`data_bytes` and file end, v1.3 data size against the header's
//! `Width x Height x Samples per pixel`). Seeds set both; a mutation of the flags byte turns
//! a repair off, so the engines also reach the readers' own checksum and size errors. The
//! repair runs in the harness, before the reader, so that any engine (AFL++'s byte-level
//! mutations, the smoke campaign's mutator, a replay) sees the same file for the same input;
//! `tlfr-fuzz materialize` writes that file out.

use serde_json::Value;
use tlfr_core::format::native;

/// Flag: recompute checksums after mutation.
pub const FIX_CHECKSUMS: u8 = 1;
/// Flag: make redundant lengths and counts agree with the data.
pub const FIX_LENGTHS: u8 = 2;
/// Flags of every seed: all repairs on.
pub const ALL_FIXES: u8 = FIX_CHECKSUMS | FIX_LENGTHS;

/// Length repairs never grow data past this many samples (small inputs stay small).
const MAX_REPAIRED_SAMPLES: u64 = 1 << 14;

/// Bytes of a v1.3 binary record.
const V13_RECORD_BYTES: usize = 64;

/// A file the harness writes before reading: its name and contents.
pub struct File {
    /// File name inside the harness's directory.
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// Splits the flags byte off an input; an empty input has no repairs.
fn split_flags(input: &[u8]) -> (u8, &[u8]) {
    match input.split_first() {
        Some((flags, rest)) => (*flags, rest),
        None => (0, input),
    }
}

// ---------------------------------------------------------------------------------------
// v1.3: flags, header text, a NUL byte, then the data file.

/// The input of a v1.3 buffer: header text and data file.
pub fn v13_input(header: &[u8], data: &[u8]) -> Vec<u8> {
    let mut input = vec![ALL_FIXES];
    input.extend_from_slice(header);
    input.push(0);
    input.extend_from_slice(data);
    input
}

/// The data file `name` and its header `name.header` for a v1.3 input.
pub fn v13_files(input: &[u8], name: &str) -> Vec<File> {
    let (flags, rest) = split_flags(input);
    let (header, data) = match rest.iter().position(|&b| b == 0) {
        Some(nul) => (&rest[..nul], &rest[nul + 1..]),
        None => (rest, &[][..]),
    };
    let mut data = data.to_vec();
    if flags & FIX_LENGTHS != 0 {
        repair_v13_size(header, &mut data);
    }
    vec![
        File {
            name: name.to_string(),
            bytes: data,
        },
        File {
            name: format!("{name}.header"),
            bytes: header.to_vec(),
        },
    ]
}

/// The sample count and encoding a v1.3 header claims, when its size lines parse.
fn v13_claim(header: &[u8]) -> Option<(u64, bool)> {
    let text = std::str::from_utf8(header).ok()?;
    let value = |key: &str| -> Option<u64> {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().parse().ok())
    };
    let count = value("Width ")?
        .checked_mul(value("Height ")?)?
        .checked_mul(value("Samples per pixel ")?)?;
    let text_encoding = text.lines().any(|l| l.trim_end() == "Encoding = text");
    Some((count, text_encoding))
}

/// Resizes v1.3 data to the header's sample count by dropping or repeating whole records
/// (binary) or lines (text).
fn repair_v13_size(header: &[u8], data: &mut Vec<u8>) {
    let Some((count, text)) = v13_claim(header) else {
        return;
    };
    if count > MAX_REPAIRED_SAMPLES {
        return;
    }
    let count = count as usize;
    if text {
        let lines: Vec<&[u8]> = data
            .split(|&b| b == b'\n')
            .filter(|l| !l.is_empty())
            .collect();
        if lines.is_empty() {
            return;
        }
        let mut out = Vec::new();
        for line in lines.iter().cycle().take(count) {
            out.extend_from_slice(line);
            out.push(b'\n');
        }
        *data = out;
    } else {
        let bytes = count * V13_RECORD_BYTES;
        if data.len() < V13_RECORD_BYTES {
            data.resize(bytes, 0);
            return;
        }
        data.truncate(data.len() / V13_RECORD_BYTES * V13_RECORD_BYTES);
        let records = data.clone();
        data.clear();
        while data.len() < bytes {
            let take = (bytes - data.len()).min(records.len());
            data.extend_from_slice(&records[..take]);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Native .tlfr: flags, then the file.

/// The input of a native file.
pub fn native_input(file: &[u8]) -> Vec<u8> {
    let mut input = vec![ALL_FIXES];
    input.extend_from_slice(file);
    input
}

/// The `.tlfr` file of a native input, repaired as its flags ask.
pub fn native_file(input: &[u8]) -> Vec<u8> {
    let (flags, rest) = split_flags(input);
    let mut file = rest.to_vec();
    repair_native(&mut file, flags);
    file
}

/// The JSON header's byte range, when the prefix is intact enough to locate it.
fn native_header_range(file: &[u8]) -> Option<std::ops::Range<usize>> {
    if file.len() < native::PREFIX_BYTES || file[..8] != native::MAGIC {
        return None;
    }
    let len = u32::from_le_bytes([file[12], file[13], file[14], file[15]]) as usize;
    let end = native::PREFIX_BYTES.checked_add(len)?;
    (end <= file.len()).then_some(native::PREFIX_BYTES..end)
}

fn repair_native(file: &mut Vec<u8>, flags: u8) {
    let Some(range) = native_header_range(file) else {
        return;
    };
    let parsed: Option<Value> = serde_json::from_slice(&file[range.clone()]).ok();
    if let Some(mut header) = parsed {
        let mut changed = false;
        if flags & FIX_LENGTHS != 0 {
            changed |= repair_native_lengths(&mut header, file, range.end);
        }
        if flags & FIX_CHECKSUMS != 0 {
            changed |= repair_native_data_crcs(&mut header, file);
        }
        if changed {
            if let Ok(mut text) = serde_json::to_vec(&header) {
                // Only when it fits: a longer header would move every section's data.
                if text.len() <= range.len() {
                    text.resize(range.len(), b' ');
                    file[range.clone()].copy_from_slice(&text);
                }
            }
        }
    }
    if flags & FIX_CHECKSUMS != 0 {
        let crc = crc32fast::hash(&file[range]);
        file[16..20].copy_from_slice(&crc.to_le_bytes());
    }
}

/// The sections of a parsed header that have a data offset and a record size, sorted by
/// offset: `(index, data_offset, record_bytes)`.
fn native_sections(header: &Value) -> Vec<(usize, u64, u64)> {
    let Some(sections) = header.get("sections").and_then(Value::as_array) else {
        return Vec::new();
    };
    let mut found: Vec<(usize, u64, u64)> = sections
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let offset = s.get("data_offset")?.as_u64()?;
            let record = s.get("record_bytes")?.as_u64().filter(|&r| r > 0)?;
            Some((i, offset, record))
        })
        .collect();
    found.sort_by_key(|&(_, offset, _)| offset);
    found
}

/// Sets each section's sample count and data length to what fits before the next section
/// (keeping a smaller stated count), and cuts the file at the end of the last section (never
/// inside the header, which ends at `header_end`).
fn repair_native_lengths(header: &mut Value, file: &mut Vec<u8>, header_end: usize) -> bool {
    let sections = native_sections(header);
    let mut last_end = None;
    for (k, &(index, offset, record)) in sections.iter().enumerate() {
        let limit = sections
            .get(k + 1)
            .map_or(file.len() as u64, |next| next.1)
            .min(file.len() as u64);
        let Some(room) = limit.checked_sub(offset) else {
            continue;
        };
        let section = &mut header["sections"][index];
        let stated = section.get("sample_count").and_then(Value::as_u64);
        let count = stated.map_or(room / record, |c| c.min(room / record));
        section["sample_count"] = count.into();
        section["data_bytes"] = (count * record).into();
        last_end = Some(offset + count * record);
    }
    if let Some(end) = last_end {
        file.truncate((end as usize).max(header_end));
    }
    last_end.is_some()
}

/// Sets each section's `data_crc32` to the checksum of the bytes its header entry names.
fn repair_native_data_crcs(header: &mut Value, file: &[u8]) -> bool {
    let Some(sections) = header.get_mut("sections").and_then(Value::as_array_mut) else {
        return false;
    };
    let mut changed = false;
    for section in sections {
        let offset = section.get("data_offset").and_then(Value::as_u64);
        let bytes = section.get("data_bytes").and_then(Value::as_u64);
        let (Some(offset), Some(bytes)) = (offset, bytes) else {
            continue;
        };
        let Some(end) = offset
            .checked_add(bytes)
            .filter(|&e| e <= file.len() as u64)
        else {
            continue;
        };
        section["data_crc32"] = crc32fast::hash(&file[offset as usize..end as usize]).into();
        changed = true;
    }
    changed
}

// ---------------------------------------------------------------------------------------
// PNG: flags, then the file.

/// The input of a PNG file.
pub fn png_input(file: &[u8]) -> Vec<u8> {
    let mut input = vec![ALL_FIXES];
    input.extend_from_slice(file);
    input
}

/// The PNG file of a PNG input, its chunk CRCs recomputed when the flags ask.
pub fn png_file(input: &[u8]) -> Vec<u8> {
    let (flags, rest) = split_flags(input);
    let mut file = rest.to_vec();
    if flags & FIX_CHECKSUMS != 0 {
        repair_png_crcs(&mut file);
    }
    file
}

/// Bytes of the PNG signature.
const PNG_SIGNATURE_BYTES: usize = 8;

fn repair_png_crcs(file: &mut [u8]) {
    let mut at = PNG_SIGNATURE_BYTES;
    while at + 12 <= file.len() {
        let len = u32::from_be_bytes([file[at], file[at + 1], file[at + 2], file[at + 3]]) as usize;
        let Some(crc_at) = (at + 8).checked_add(len).filter(|&c| c + 4 <= file.len()) else {
            return;
        };
        let crc = crc32fast::hash(&file[at + 4..crc_at]);
        file[crc_at..crc_at + 4].copy_from_slice(&crc.to_be_bytes());
        at = crc_at + 4;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v13_input_splits_at_the_first_nul_and_resizes_binary_data() {
        let header = b"Version 1.3\nWidth 2\nHeight 1\nSamples per pixel 2\nEncoding = binary\n";
        let files = v13_files(&v13_input(header, &[7u8; 64]), "a.bin");
        assert_eq!(files[1].name, "a.bin.header");
        assert_eq!(files[1].bytes, header);
        assert_eq!(files[0].bytes, vec![7u8; 4 * 64]);
        let mut unrepaired = v13_input(header, &[7u8; 64]);
        unrepaired[0] = 0;
        assert_eq!(v13_files(&unrepaired, "a.bin")[0].bytes.len(), 64);
    }

    #[test]
    fn v13_text_data_repeats_lines() {
        let header = b"Width 1\nHeight 1\nSamples per pixel 3\nEncoding = text\n";
        let files = v13_files(&v13_input(header, b"a\nb\n"), "a.txt");
        assert_eq!(files[0].bytes, b"a\nb\na\n");
    }

    #[test]
    fn png_crcs_are_recomputed() {
        let mut file = b"\x89PNG\r\n\x1a\n".to_vec();
        file.extend_from_slice(&[0, 0, 0, 1, b'a', b'b', b'c', b'd', 9, 0, 0, 0, 0]);
        let repaired = png_file(&png_input(&file));
        let crc = crc32fast::hash(b"abcd\x09").to_be_bytes();
        assert_eq!(&repaired[17..21], &crc);
    }
}
