//! The authors' v1.3 interchange format: a data file `NAME` and a text header `NAME.header`.
//!
//! Each sample is the 16 float32 values
//! `x,y,z/w,w,u,v,t,r,g,b,a,mv_x,mv_y,mv_w,dwdx,dwdy`, stored pixel by pixel (row, then
//! column, then sample index): raw little-endian 64-byte records for the binary encoding, one
//! comma-separated line per sample for the text encoding. The unused `z/w` and `a` fields are
//! kept as the optional channels [`channel_names::Z_OVER_W`] and [`channel_names::ALPHA`] when
//! they hold anything but their defaults (0 and 1), so that files round-trip byte for byte.
//! Only the circle-of-confusion coefficients and the motion model of a [`Camera`] fit in the
//! header; everything else is dropped on writing.

use super::records::{self, ExtraField, MappedData, RecordLayout};
use crate::camera::{Camera, CocCoefficients, MotionModel};
use crate::error::{Error, Result};
use crate::files;
use crate::sample::{channel_names, validate_sample, Channel, Sample, SampleBuffer};
use memmap2::Mmap;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// How the data file of a v1.3 buffer stores its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// Raw little-endian 64-byte records.
    Binary,
    /// One comma-separated line per sample.
    Text,
}

impl Encoding {
    /// The name the header uses (`Encoding = binary`).
    pub fn name(&self) -> &'static str {
        match self {
            Encoding::Binary => "binary",
            Encoding::Text => "text",
        }
    }
}

/// The names of the 16 fields of a record, in storage order.
pub const FIELD_NAMES: [&str; 16] = [
    "x", "y", "z/w", "w", "u", "v", "t", "r", "g", "b", "a", "mv_x", "mv_y", "mv_w", "dwdx", "dwdy",
];

/// Bytes per binary record.
pub const RECORD_BYTES: usize = 64;

/// The largest width, height or samples-per-pixel count a header may claim.
pub const MAX_DIMENSION: u32 = 1 << 20;

/// The largest header file accepted.
const MAX_HEADER_BYTES: u64 = 64 * 1024;

/// The shortest possible text line: 16 one-character values and 15 commas.
const MIN_TEXT_LINE_BYTES: u64 = 31;

const FLOAT_Z_OVER_W: usize = 2;
const FLOAT_ALPHA: usize = 10;
const DEFAULT_Z_OVER_W: f32 = 0.0;
const DEFAULT_ALPHA: f32 = 1.0;

const KEY_VERSION: &str = "Version ";
const KEY_WIDTH: &str = "Width ";
const KEY_HEIGHT: &str = "Height ";
const KEY_SPP: &str = "Samples per pixel ";
const KEY_MOTION: &str = "Motion model: ";
const KEY_COC: &str = "CoC coefficients (coc radius = C0/w+C1): ";
const KEY_ENCODING: &str = "Encoding = ";

/// The contents of a v1.3 header file.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples in every pixel.
    pub samples_per_pixel: u32,
    /// Interpretation of the motion vectors.
    pub motion_model: MotionModel,
    /// Circle-of-confusion coefficients.
    pub coc: CocCoefficients,
    /// Encoding of the data file.
    pub encoding: Encoding,
}

impl Header {
    /// Number of samples the data file must hold, refused when absurdly large.
    fn sample_count(&self, header_path: &Path) -> Result<u64> {
        let pixels = self.width as u64 * self.height as u64;
        pixels
            .checked_mul(self.samples_per_pixel as u64)
            .ok_or_else(|| Error::format(header_path, "sample count overflows"))
    }

    /// The header file's text.
    fn to_text(&self) -> String {
        format!(
            "{KEY_VERSION}1.3\n{KEY_WIDTH}{}\n{KEY_HEIGHT}{}\n{KEY_SPP}{}\n{KEY_MOTION}{}\n\
             {KEY_COC}{},{}\n{KEY_ENCODING}{}\n{}\n",
            self.width,
            self.height,
            self.samples_per_pixel,
            self.motion_model.name(),
            self.coc.c0,
            self.coc.c1,
            self.encoding.name(),
            FIELD_NAMES.join(","),
        )
    }
}

/// The header path of the data file `path`: `path` with `.header` appended.
pub fn header_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".header");
    PathBuf::from(name)
}

/// Reads and validates the header of the v1.3 data file `path`.
pub fn read_header(path: &Path) -> Result<Header> {
    let header_path = header_path(path);
    let file = files::open_input(&header_path).map_err(|e| match e {
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => Error::format(
            &header_path,
            format!(
                "v1.3 header file not found (it must lie beside the data file {})",
                path.display()
            ),
        ),
        other => other,
    })?;
    let mut bytes = Vec::new();
    file.take(MAX_HEADER_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(&header_path, e))?;
    if bytes.len() as u64 > MAX_HEADER_BYTES {
        return Err(Error::format(
            &header_path,
            format!("header file is larger than {MAX_HEADER_BYTES} bytes"),
        ));
    }
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| Error::format(&header_path, "header file is not UTF-8 text"))?;
    parse_header(text).map_err(|message| Error::format(&header_path, message))
}

/// Values found so far while parsing a header.
#[derive(Default)]
struct HeaderFields {
    width: Option<u32>,
    height: Option<u32>,
    samples_per_pixel: Option<u32>,
    motion_model: Option<MotionModel>,
    coc: Option<CocCoefficients>,
    encoding: Option<Encoding>,
}

/// Parses header text; the error is a message about the header.
fn parse_header(text: &str) -> std::result::Result<Header, String> {
    let field_line = FIELD_NAMES.join(",");
    let lines: Vec<&str> = text.lines().map(str::trim_end).collect();
    let lines = match lines.iter().rposition(|l| !l.is_empty()) {
        Some(last) => &lines[..=last],
        None => return Err("header is empty".into()),
    };
    let version = lines[0]
        .strip_prefix(KEY_VERSION)
        .ok_or_else(|| format!("first line must be `Version 1.3`, found `{}`", lines[0]))?;
    if version.trim() != "1.3" {
        return Err(format!(
            "unsupported version `{}` (expected 1.3)",
            version.trim()
        ));
    }
    let (last, body) = lines[1..]
        .split_last()
        .ok_or("missing header fields after the version line")?;
    if *last != field_line {
        return Err(format!(
            "last line must be the field line `{field_line}`, found `{last}`"
        ));
    }
    let mut fields = HeaderFields::default();
    for (i, line) in body.iter().enumerate() {
        parse_header_line(line, &mut fields).map_err(|m| format!("line {}: {m}", i + 2))?;
    }
    Ok(Header {
        width: fields.width.ok_or("missing `Width` line")?,
        height: fields.height.ok_or("missing `Height` line")?,
        samples_per_pixel: fields
            .samples_per_pixel
            .ok_or("missing `Samples per pixel` line")?,
        motion_model: fields.motion_model.ok_or("missing `Motion model` line")?,
        coc: fields.coc.ok_or("missing `CoC coefficients` line")?,
        encoding: fields.encoding.ok_or("missing `Encoding` line")?,
    })
}

/// Stores `value` in `slot`, refusing a second occurrence of the key.
fn set_once<T>(slot: &mut Option<T>, key: &str, value: T) -> std::result::Result<(), String> {
    if slot.is_some() {
        return Err(format!(
            "duplicate `{}` line",
            key.trim_end_matches([' ', ':'])
        ));
    }
    *slot = Some(value);
    Ok(())
}

/// Parses one `key value` line of the header body into `fields`.
fn parse_header_line(line: &str, fields: &mut HeaderFields) -> std::result::Result<(), String> {
    if let Some(v) = line.strip_prefix(KEY_WIDTH) {
        set_once(&mut fields.width, KEY_WIDTH, parse_dimension("Width", v)?)
    } else if let Some(v) = line.strip_prefix(KEY_HEIGHT) {
        set_once(
            &mut fields.height,
            KEY_HEIGHT,
            parse_dimension("Height", v)?,
        )
    } else if let Some(v) = line.strip_prefix(KEY_SPP) {
        let spp = parse_dimension("Samples per pixel", v)?;
        set_once(&mut fields.samples_per_pixel, KEY_SPP, spp)
    } else if let Some(v) = line.strip_prefix(KEY_MOTION) {
        let model = match v.trim() {
            "affine" => MotionModel::Affine,
            "perspective" => MotionModel::Perspective,
            other => {
                return Err(format!(
                    "unknown motion model `{other}` (expected affine or perspective)"
                ))
            }
        };
        set_once(&mut fields.motion_model, KEY_MOTION, model)
    } else if let Some(v) = line.strip_prefix(KEY_COC) {
        set_once(&mut fields.coc, "CoC coefficients", parse_coc(v)?)
    } else if let Some(v) = line.strip_prefix(KEY_ENCODING) {
        let encoding = match v.trim() {
            "binary" => Encoding::Binary,
            "text" => Encoding::Text,
            other => {
                return Err(format!(
                    "unknown encoding `{other}` (expected binary or text)"
                ))
            }
        };
        set_once(&mut fields.encoding, KEY_ENCODING, encoding)
    } else if line.starts_with(KEY_VERSION) {
        Err("duplicate `Version` line".into())
    } else {
        Err(format!("unrecognised header line `{line}`"))
    }
}

/// Parses a positive size no larger than [`MAX_DIMENSION`].
fn parse_dimension(key: &str, value: &str) -> std::result::Result<u32, String> {
    let value = value.trim();
    let n: u64 = value
        .parse()
        .map_err(|_| format!("`{key}` is not a non-negative integer: `{value}`"))?;
    if n == 0 {
        return Err(format!("`{key}` is 0"));
    }
    if n > MAX_DIMENSION as u64 {
        return Err(format!(
            "`{key}` is {n}, larger than the supported maximum {MAX_DIMENSION}"
        ));
    }
    Ok(n as u32)
}

/// Parses `C0,C1`.
fn parse_coc(value: &str) -> std::result::Result<CocCoefficients, String> {
    let parts: Vec<&str> = value.split(',').map(str::trim).collect();
    let parse = |s: &str| -> std::result::Result<f64, String> {
        s.parse::<f64>()
            .ok()
            .filter(|c| c.is_finite())
            .ok_or_else(|| format!("CoC coefficient `{s}` is not a finite number"))
    };
    match parts.as_slice() {
        [c0, c1] => Ok(CocCoefficients {
            c0: parse(c0)?,
            c1: parse(c1)?,
        }),
        _ => Err(format!(
            "CoC coefficients must be `C0,C1`, found `{}`",
            value.trim()
        )),
    }
}

/// Reads the v1.3 buffer whose data file is `path` (header at `<path>.header`); the encoding
/// comes from the header. Everything is validated; see the module documentation.
pub fn read(path: &Path) -> Result<SampleBuffer> {
    // The data file first, so that a missing buffer is reported as such, not as a missing
    // header.
    let file = files::open_input(path)?;
    let header = read_header(path)?;
    let count = header.sample_count(&header_path(path))?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let decoded = match header.encoding {
        Encoding::Binary => read_binary(path, &file, file_len, &header, count)?,
        Encoding::Text => read_text(path, &file, file_len, &header, count)?,
    };
    if let Some((index, field, problem)) = decoded.first_invalid {
        return Err(Error::Sample {
            path: path.to_path_buf(),
            index,
            field,
            problem,
        });
    }
    let mut buffer = SampleBuffer::new(
        header.width,
        header.height,
        Camera {
            coc: header.coc,
            motion_model: header.motion_model,
            ..Camera::default()
        },
    );
    buffer.samples = decoded.samples;
    let defaults = [
        (channel_names::Z_OVER_W, DEFAULT_Z_OVER_W),
        (channel_names::ALPHA, DEFAULT_ALPHA),
    ];
    for ((name, default), values) in defaults.into_iter().zip(decoded.extras) {
        if !all_bits_equal(&values, default) {
            buffer.channels.push(Channel {
                name: name.to_string(),
                components: 1,
                data: values,
            });
        }
    }
    Ok(buffer)
}

/// Whether every value has exactly the bits of `default`.
fn all_bits_equal(values: &[f32], default: f32) -> bool {
    use rayon::prelude::*;
    let bits = default.to_bits();
    values.par_iter().all(|v| v.to_bits() == bits)
}

/// The two unused fields, decoded as extra channels.
fn extra_fields() -> [ExtraField; 2] {
    [
        ExtraField {
            float_offset: FLOAT_Z_OVER_W,
            components: 1,
            field: "z/w",
            label: None,
        },
        ExtraField {
            float_offset: FLOAT_ALPHA,
            components: 1,
            field: "a",
            label: None,
        },
    ]
}

/// The core fields of one 64-byte binary record.
fn decode_record(r: &[u8]) -> Sample {
    let f = |i| records::f32_at(r, i);
    Sample {
        x: f(0),
        y: f(1),
        w: f(3),
        u: f(4),
        v: f(5),
        t: f(6),
        radiance: [f(7), f(8), f(9)],
        motion: [f(11), f(12), f(13)],
        dwdx: f(14),
        dwdy: f(15),
    }
}

/// Result of decoding a data file, before the buffer is assembled.
type Decoded = records::Decoded;

/// Maps and decodes a binary data file after checking its size against the header.
fn read_binary(
    path: &Path,
    file: &File,
    file_len: u64,
    header: &Header,
    count: u64,
) -> Result<Decoded> {
    let expected = count
        .checked_mul(RECORD_BYTES as u64)
        .filter(|&b| usize::try_from(b).is_ok())
        .ok_or_else(|| Error::format(path, format!("header claims {count} samples, too many")))?;
    if file_len != expected {
        let what = if file_len < expected {
            "truncated"
        } else {
            "oversized"
        };
        return Err(Error::format(
            path,
            format!(
                "data file is {what}: the header claims {count} samples \
                 ({expected} bytes) but the file holds {file_len} bytes"
            ),
        ));
    }
    // SAFETY: the file is only read; its size was checked above. Truncating it while it is
    // mapped would be an outside interference with the process, as with any mapped reader.
    let map = unsafe { Mmap::map(file) }.map_err(|e| Error::io(path, e))?;
    let extras = extra_fields();
    let layout = RecordLayout {
        stride: RECORD_BYTES,
        core: decode_record,
        extras: &extras,
        checksum: false,
    };
    let data = MappedData {
        map: &map,
        offset: 0,
        count: count as usize,
    };
    Ok(records::decode(&data, &layout, header.width, header.height))
}

/// Parses a text data file after checking that it can hold the claimed samples.
fn read_text(
    path: &Path,
    file: &File,
    file_len: u64,
    header: &Header,
    count: u64,
) -> Result<Decoded> {
    if count
        .checked_mul(MIN_TEXT_LINE_BYTES)
        .is_none_or(|min| min > file_len)
    {
        return Err(Error::format(
            path,
            format!(
                "data file is truncated: the header claims {count} samples, which need at \
                 least {MIN_TEXT_LINE_BYTES} bytes each, but the file holds {file_len} bytes"
            ),
        ));
    }
    // SAFETY: as for the binary reader.
    let map = unsafe { Mmap::map(file) }.map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&map)
        .map_err(|_| Error::format(path, "text data file is not UTF-8"))?;
    let count = count as usize;
    let mut samples = Vec::with_capacity(count);
    let mut z_over_w = Vec::with_capacity(count);
    let mut alpha = Vec::with_capacity(count);
    let mut first_invalid = None;
    let body = text.strip_suffix('\n').unwrap_or(text);
    let mut lines = body.split('\n');
    for index in 0..count {
        let line = lines.next().ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "data file is truncated: the header claims {count} samples but the file \
                     holds {index} lines"
                ),
            )
        })?;
        let values = parse_text_line(path, index, line.strip_suffix('\r').unwrap_or(line))?;
        let sample = decode_values(&values);
        if first_invalid.is_none() {
            first_invalid = first_invalid_in(&sample, &values, header, index);
        }
        samples.push(sample);
        z_over_w.push(values[FLOAT_Z_OVER_W]);
        alpha.push(values[FLOAT_ALPHA]);
    }
    if lines.next().is_some() {
        return Err(Error::format(
            path,
            format!(
                "data file is oversized: it holds more than the {count} samples the header claims"
            ),
        ));
    }
    Ok(Decoded {
        samples,
        extras: vec![z_over_w, alpha],
        crc32: 0,
        first_invalid,
    })
}

/// The first problem of a text sample: core fields, then `z/w` and `a`.
fn first_invalid_in(
    sample: &Sample,
    values: &[f32; 16],
    header: &Header,
    index: usize,
) -> Option<records::Invalid> {
    let core = validate_sample(sample, header.width, header.height);
    let extra = || {
        [FLOAT_Z_OVER_W, FLOAT_ALPHA]
            .into_iter()
            .find(|&i| !values[i].is_finite())
            .map(|i| (FIELD_NAMES[i], format!("is not finite ({})", values[i])))
    };
    core.or_else(extra)
        .map(|(field, problem)| (index as u64, field, problem))
}

/// Parses the 16 comma-separated values of text sample `index`.
fn parse_text_line(path: &Path, index: usize, line: &str) -> Result<[f32; 16]> {
    let mut values = [0.0f32; 16];
    let mut parts = line.split(',');
    for (i, value) in values.iter_mut().enumerate() {
        let part = parts.next().ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "line {} (sample {index}) has {i} values, expected 16",
                    index + 1
                ),
            )
        })?;
        *value = part.trim().parse().map_err(|_| Error::Sample {
            path: path.to_path_buf(),
            index: index as u64,
            field: FIELD_NAMES[i],
            problem: format!("is not a number (`{}`)", part.trim()),
        })?;
    }
    if parts.next().is_some() {
        return Err(Error::format(
            path,
            format!(
                "line {} (sample {index}) has more than 16 values",
                index + 1
            ),
        ));
    }
    Ok(values)
}

/// The core fields of the 16 values of one record.
fn decode_values(v: &[f32; 16]) -> Sample {
    Sample {
        x: v[0],
        y: v[1],
        w: v[3],
        u: v[4],
        v: v[5],
        t: v[6],
        radiance: [v[7], v[8], v[9]],
        motion: [v[11], v[12], v[13]],
        dwdx: v[14],
        dwdy: v[15],
    }
}

/// The 16 values of sample `index`, with the optional channels' values or their defaults.
fn record_values(
    buffer: &SampleBuffer,
    index: usize,
    z_over_w: Option<&Channel>,
    alpha: Option<&Channel>,
) -> [f32; 16] {
    let s = &buffer.samples[index];
    [
        s.x,
        s.y,
        z_over_w.map_or(DEFAULT_Z_OVER_W, |c| c.data[index]),
        s.w,
        s.u,
        s.v,
        s.t,
        s.radiance[0],
        s.radiance[1],
        s.radiance[2],
        alpha.map_or(DEFAULT_ALPHA, |c| c.data[index]),
        s.motion[0],
        s.motion[1],
        s.motion[2],
        s.dwdx,
        s.dwdy,
    ]
}

/// Checks that a buffer can be written as v1.3 and returns its samples per pixel and the
/// storage order (stably sorted by pixel, or `None` when already in pixel order).
fn plan_write(buffer: &SampleBuffer) -> Result<(u32, Option<Vec<usize>>)> {
    if let Some(w) = buffer.camera.display_window {
        return Err(Error::Invalid(format!(
            "v1.3 cannot record a display window (this buffer's {}x{} samples overscan a \
             {}x{} image); write it as .tlfr instead",
            buffer.width, buffer.height, w.width, w.height
        )));
    }
    if let Some((index, field, problem)) = buffer.find_invalid_sample() {
        return Err(Error::Invalid(format!(
            "cannot write sample {index}: field `{field}` {problem}"
        )));
    }
    for channel in &buffer.channels {
        if channel.data.len() != channel.components as usize * buffer.len() {
            return Err(Error::Invalid(format!(
                "channel `{}` holds {} values for {} samples of {} components",
                channel.name,
                channel.data.len(),
                buffer.len(),
                channel.components
            )));
        }
    }
    let pixels = buffer.width as u64 * buffer.height as u64;
    let counts = if pixels <= buffer.len() as u64 {
        buffer.samples_per_pixel()
    } else {
        Vec::new()
    };
    let spp = counts.first().copied().unwrap_or(0);
    if spp == 0 || counts.iter().any(|&c| c != spp) {
        let (min, max) = buffer.spp_range();
        return Err(Error::Invalid(format!(
            "v1.3 needs the same number of samples in every pixel, but this buffer has \
             {min} to {max}; write it as .tlfr instead"
        )));
    }
    let width = buffer.width as usize;
    let pixel_of = |s: &Sample| {
        let (x, y) = s.pixel_in(buffer.width, buffer.height).unwrap_or((0, 0));
        y as usize * width + x as usize
    };
    let in_order = buffer
        .samples
        .windows(2)
        .all(|p| pixel_of(&p[0]) <= pixel_of(&p[1]));
    if in_order {
        return Ok((spp, None));
    }
    // A counting sort by pixel keeps samples of one pixel in their original order.
    let mut next: Vec<usize> = (0..counts.len()).map(|p| p * spp as usize).collect();
    let mut order = vec![0usize; buffer.len()];
    for (i, s) in buffer.samples.iter().enumerate() {
        let slot = &mut next[pixel_of(s)];
        order[*slot] = i;
        *slot += 1;
    }
    Ok((spp, Some(order)))
}

/// Writes `buffer` as a v1.3 data file at `path` and its header at `<path>.header`.
///
/// Every pixel must hold the same number of samples; samples not in pixel order are written
/// stably sorted by pixel. Channels other than `z/w` and `alpha`, and camera fields other than
/// the CoC coefficients and motion model, are dropped.
pub fn write(buffer: &SampleBuffer, path: &Path, encoding: Encoding) -> Result<()> {
    let (spp, order) = plan_write(buffer)?;
    let header = Header {
        width: buffer.width,
        height: buffer.height,
        samples_per_pixel: spp,
        motion_model: buffer.camera.motion_model,
        coc: buffer.camera.coc,
        encoding,
    };
    let z_over_w = single_component(buffer, channel_names::Z_OVER_W)?;
    let alpha = single_component(buffer, channel_names::ALPHA)?;
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    let write_all = |out: &mut BufWriter<File>| -> std::io::Result<()> {
        for position in 0..buffer.len() {
            let index = order.as_ref().map_or(position, |o| o[position]);
            let values = record_values(buffer, index, z_over_w, alpha);
            match encoding {
                Encoding::Binary => {
                    let mut record = [0u8; RECORD_BYTES];
                    for (dst, v) in record.chunks_exact_mut(4).zip(values) {
                        dst.copy_from_slice(&v.to_le_bytes());
                    }
                    out.write_all(&record)?;
                }
                Encoding::Text => write_text_line(out, &values)?,
            }
        }
        out.flush()
    };
    write_all(&mut out).map_err(|e| Error::io(path, e))?;
    let header_path = header_path(path);
    std::fs::write(&header_path, header.to_text()).map_err(|e| Error::io(&header_path, e))
}

/// The channel `name`, which must have one component when present.
fn single_component<'a>(buffer: &'a SampleBuffer, name: &str) -> Result<Option<&'a Channel>> {
    match buffer.channel(name) {
        Some(c) if c.components != 1 => Err(Error::Invalid(format!(
            "channel `{name}` has {} components; v1.3 stores exactly 1",
            c.components
        ))),
        other => Ok(other),
    }
}

/// Writes one text record with shortest round-trip float formatting.
fn write_text_line(out: &mut impl Write, values: &[f32; 16]) -> std::io::Result<()> {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        write!(out, "{v}")?;
    }
    out.write_all(b"\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header_text() -> String {
        Header {
            width: 4,
            height: 3,
            samples_per_pixel: 2,
            motion_model: MotionModel::Perspective,
            coc: CocCoefficients {
                c0: -15.242497,
                c1: 19.053122,
            },
            encoding: Encoding::Text,
        }
        .to_text()
    }

    #[test]
    fn header_text_parses_back() {
        let header = parse_header(&header_text()).unwrap();
        assert_eq!(header.to_text(), header_text());
        assert_eq!(header.motion_model, MotionModel::Perspective);
    }

    #[test]
    fn header_rules_are_enforced() {
        let cases = [
            ("Width 4\n", "Width 4\nWidth 4\n", "duplicate `Width`"),
            ("Height 3\n", "", "missing `Height`"),
            ("Width 4", "Width four", "not a non-negative integer"),
            ("Width 4", "Width 0", "is 0"),
            ("Width 4", "Width 99999999", "larger than"),
            ("Encoding = text", "Encoding = hex", "unknown encoding"),
            (
                "Motion model: perspective",
                "Motion model: warp",
                "unknown motion",
            ),
            ("Version 1.3", "Version 1.2", "unsupported version"),
            (",dwdy", ",dwdz", "field line"),
            ("19.053122", "19.053122,3", "C0,C1"),
        ];
        for (from, to, expected) in cases {
            let text = header_text().replacen(from, to, 1);
            let err = parse_header(&text).unwrap_err();
            assert!(err.contains(expected), "{to}: {err}");
        }
    }
}
