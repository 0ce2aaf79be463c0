//! A corpus of malformed sample-buffer files, each breaking one rule readers must enforce.
//!
//! Shared by the tlfr-core and tlfr-cli tests (included by `#[path]`), so it depends only on
//! std and tlfr_core; the caller provides the directory.

use std::path::{Path, PathBuf};
use tlfr_core::format::{self, native, v13};
use tlfr_core::{Camera, Channel, CocCoefficients, Sample, SampleBuffer};

/// One malformed file and what its rejection must say.
pub struct MalformedCase {
    /// Short name of the broken rule.
    pub name: &'static str,
    /// The file to load (for v1.3, the data file; its header is `<path>.header`).
    pub path: PathBuf,
    /// A fragment the error message must contain.
    pub expected: &'static str,
}

const WIDTH: u32 = 4;
const HEIGHT: u32 = 3;
const SPP: u32 = 2;

/// v1.3 float index of each field this corpus corrupts.
const V13_X: usize = 0;
const V13_ZW: usize = 2;
const V13_W: usize = 3;
const V13_U: usize = 4;
const V13_V: usize = 5;
const V13_T: usize = 6;
const V13_R: usize = 7;
const V13_MV_X: usize = 11;

/// Native float index of each field this corpus corrupts.
const NATIVE_X: usize = 0;
const NATIVE_W: usize = 5;
const NATIVE_FIRST_EXTRA: usize = 14;

/// A valid buffer: `SPP` samples in every pixel, in pixel order.
fn valid_buffer() -> SampleBuffer {
    let camera = Camera {
        coc: CocCoefficients {
            c0: -15.242497,
            c1: 19.053122,
        },
        ..Camera::default()
    };
    let mut buffer = SampleBuffer::new(WIDTH, HEIGHT, camera);
    for py in 0..HEIGHT {
        for px in 0..WIDTH {
            for k in 0..SPP {
                let f = k as f32 / SPP as f32;
                buffer.samples.push(Sample {
                    x: px as f32 + 0.25 + 0.5 * f,
                    y: py as f32 + 0.5,
                    u: f - 0.5,
                    v: 0.5 - f,
                    t: f,
                    w: 2.0 + px as f32,
                    radiance: [0.5, 0.25, f],
                    motion: [1.0, -1.0, 0.0],
                    dwdx: 0.0,
                    dwdy: 0.0,
                });
            }
        }
    }
    buffer
}

/// The valid buffer with two 3-component extra channels, for the native cases.
fn valid_native_buffer() -> SampleBuffer {
    let mut buffer = valid_buffer();
    for name in ["albedo", "normal"] {
        buffer.channels.push(Channel {
            name: name.into(),
            components: 3,
            data: vec![0.5; buffer.len() * 3],
        });
    }
    buffer
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0xEDB8_8320 & (crc & 1).wrapping_neg());
        }
    }
    !crc
}

fn write_bytes(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).expect("cannot write corpus file");
}

/// The next float above the positive `x` (`f32::next_up`, newer than the supported Rust).
fn next_float(x: f32) -> f32 {
    f32::from_bits(x.to_bits() + 1)
}

fn set_f32(bytes: &mut [u8], offset: usize, value: f32) {
    bytes[offset..offset + 4].copy_from_slice(&value.to_le_bytes());
}

/// A valid v1.3 buffer at `dir/name.ext`, then `edit_header` applied to its header text and
/// `edit_data` to its data bytes.
fn v13_case(
    dir: &Path,
    name: &str,
    ext: &str,
    edit_header: impl FnOnce(String) -> String,
    edit_data: impl FnOnce(&mut Vec<u8>),
) -> PathBuf {
    let path = dir.join(format!("{name}.{ext}"));
    format::save(&valid_buffer(), &path).expect("cannot write corpus buffer");
    let header = v13::header_path(&path);
    let text = std::fs::read_to_string(&header).expect("cannot read corpus header");
    write_bytes(&header, edit_header(text).as_bytes());
    let mut data = std::fs::read(&path).expect("cannot read corpus data");
    edit_data(&mut data);
    write_bytes(&path, &data);
    path
}

/// A v1.3 binary case with a header edit only.
fn bin_header_case(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    v13_case(dir, name, "bin", |h| h.replacen(from, to, 1), |_| {})
}

/// A v1.3 binary case with float `field` of sample `index` set to `value`.
fn bin_value_case(dir: &Path, name: &str, index: usize, field: usize, value: f32) -> PathBuf {
    v13_case(
        dir,
        name,
        "bin",
        |h| h,
        |d| set_f32(d, index * 64 + field * 4, value),
    )
}

/// A v1.3 text case with value `field` of line `index` replaced by `value`.
fn txt_value_case(dir: &Path, name: &str, index: usize, field: usize, value: &str) -> PathBuf {
    let edit = |data: &mut Vec<u8>| {
        let text = String::from_utf8(data.clone()).expect("corpus text is UTF-8");
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let mut values: Vec<&str> = lines[index].split(',').collect();
        values[field] = value;
        lines[index] = values.join(",");
        *data = (lines.join("\n") + "\n").into_bytes();
    };
    v13_case(dir, name, "txt", |h| h, edit)
}

/// A valid native buffer at `dir/name.tlfr`, then `edit` applied to the whole file.
fn native_case(dir: &Path, name: &str, edit: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let path = dir.join(format!("{name}.tlfr"));
    native::write(&valid_native_buffer(), &path).expect("cannot write corpus buffer");
    let mut bytes = std::fs::read(&path).expect("cannot read corpus file");
    edit(&mut bytes);
    write_bytes(&path, &bytes);
    path
}

/// End of the JSON header of a native file.
fn native_data_start(bytes: &[u8]) -> usize {
    let len = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]);
    native::PREFIX_BYTES + len as usize
}

/// Rewrites the JSON header of a native file with `edit`, keeping its length (padding with
/// spaces) and fixing its checksum, so that only the edit is wrong.
fn edit_native_json(bytes: &mut [u8], edit: impl FnOnce(&str) -> String) {
    let start = native::PREFIX_BYTES;
    let end = native_data_start(bytes);
    let json = String::from_utf8(bytes[start..end].to_vec()).expect("header is UTF-8");
    let mut edited = edit(json.trim_end()).into_bytes();
    assert!(
        edited.len() <= end - start,
        "corpus edit outgrew the header"
    );
    edited.resize(end - start, b' ');
    bytes[start..end].copy_from_slice(&edited);
    let crc = crc32(&bytes[start..end]);
    bytes[16..20].copy_from_slice(&crc.to_le_bytes());
}

/// Sets float `field` of native sample `index` to `value` and fixes the data checksum.
fn set_native_value(bytes: &mut [u8], index: usize, field: usize, value: f32) {
    let stride = 4 * (NATIVE_FIRST_EXTRA + 6);
    let data = native_data_start(bytes);
    set_f32(bytes, data + index * stride + field * 4, value);
    let crc = crc32(&bytes[data..]);
    edit_native_json(bytes, |json| {
        let key = "\"data_crc32\":";
        let at = json.find(key).expect("header has a data checksum") + key.len();
        let digits = json[at..].find(|c: char| !c.is_ascii_digit()).unwrap_or(0);
        format!("{}{crc}{}", &json[..at], &json[at + digits..])
    });
}

/// A native file at `dir/name.tlfr` made of the JSON header `template`, in which `@DATA@`
/// stands for the offset right after the header and `@END@` for the end of `data`, and the
/// section data `data`; the header's length and checksum are made right.
fn native_from_json(dir: &Path, name: &str, template: &str, data: &[u8]) -> PathBuf {
    let prefix = native::PREFIX_BYTES;
    let mut header_len = 64 - prefix;
    let header = loop {
        let start = prefix + header_len;
        let json = template
            .replace("@DATA@", &start.to_string())
            .replace("@END@", &(start + data.len()).to_string());
        if json.len() < header_len {
            let mut bytes = json.into_bytes();
            bytes.resize(header_len, b' ');
            break bytes;
        }
        header_len = (prefix + json.len() + 1).next_multiple_of(64) - prefix;
    };
    let mut bytes = native::MAGIC.to_vec();
    bytes.extend_from_slice(&native::VERSION.to_le_bytes());
    bytes.extend_from_slice(&(header.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&crc32(&header).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(data);
    let path = dir.join(format!("{name}.tlfr"));
    write_bytes(&path, &bytes);
    path
}

/// The JSON header of a valid native file of `buffer`, its data offset as `@DATA@` (see
/// [`native_from_json`]), and its data.
fn native_template(dir: &Path, buffer: &SampleBuffer) -> (String, Vec<u8>) {
    let path = dir.join("template.tlfr");
    native::write(buffer, &path).expect("cannot write corpus buffer");
    let bytes = std::fs::read(&path).expect("cannot read corpus file");
    std::fs::remove_file(&path).expect("cannot remove corpus file");
    let start = native_data_start(&bytes);
    let json = String::from_utf8(bytes[native::PREFIX_BYTES..start].to_vec())
        .expect("header is UTF-8")
        .trim_end()
        .replace(
            &format!("\"data_offset\":{start}"),
            "\"data_offset\":@DATA@",
        );
    (json, bytes[start..].to_vec())
}

/// A valid native file with `count` more sections, empty and of an unknown kind.
fn native_many_sections(dir: &Path, name: &str, count: usize) -> PathBuf {
    let (json, data) = native_template(dir, &valid_buffer());
    let extra: String = (0..count)
        .map(|i| format!(",{{\"name\":\"note{i}\",\"kind\":\"notes\",\"data_offset\":@END@,\"data_bytes\":0}}"))
        .collect();
    let template = json
        .strip_suffix("]}")
        .expect("header ends its list")
        .to_string()
        + &extra
        + "]}";
    native_from_json(dir, name, &template, &data)
}

/// A native file without samples whose records have `count` one-component extra channels.
fn native_many_channels(dir: &Path, name: &str, count: usize) -> PathBuf {
    let mut empty = valid_buffer();
    empty.samples.clear();
    let (json, _) = native_template(dir, &empty);
    let fields: String = (0..count)
        .map(|i| {
            let offset = 56 + 4 * i;
            format!(",{{\"name\":\"c{i}\",\"type\":\"f32\",\"components\":1,\"offset\":{offset}}}")
        })
        .collect();
    let template = json
        .replacen("\"offset\":52}]", &format!("\"offset\":52}}{fields}]"), 1)
        .replacen(
            "\"record_bytes\":56",
            &format!("\"record_bytes\":{}", 56 + 4 * count),
            1,
        );
    native_from_json(dir, name, &template, &[])
}

/// Writes the corpus into `dir` and lists its cases.
pub fn write_corpus(dir: &Path) -> Vec<MalformedCase> {
    let mut cases = Vec::new();
    let mut add = |name: &'static str, path: PathBuf, expected: &'static str| {
        cases.push(MalformedCase {
            name,
            path,
            expected,
        })
    };

    // v1.3 header rules.
    let missing = dir.join("v13_missing_header.bin");
    format::save(&valid_buffer(), &missing).expect("cannot write corpus buffer");
    std::fs::remove_file(v13::header_path(&missing)).expect("cannot remove corpus header");
    add("v1.3 header file missing", missing, "header file not found");
    // Its header is there: the error is about the data file itself.
    let no_data = dir.join("v13_missing_data.bin");
    format::save(&valid_buffer(), &no_data).expect("cannot write corpus buffer");
    std::fs::remove_file(&no_data).expect("cannot remove corpus data");
    add(
        "v1.3 data file missing",
        no_data,
        "v13_missing_data.bin: No such file",
    );
    let folder = dir.join("v13_directory.bin");
    std::fs::create_dir(&folder).expect("cannot make corpus folder");
    std::fs::write(v13::header_path(&folder), "Version 1.3\n").expect("cannot write header");
    add("v1.3 data file a directory", folder, "is a directory");
    let header_folder = dir.join("v13_header_directory.bin");
    format::save(&valid_buffer(), &header_folder).expect("cannot write corpus buffer");
    let header = v13::header_path(&header_folder);
    std::fs::remove_file(&header).expect("cannot remove corpus header");
    std::fs::create_dir(&header).expect("cannot make corpus folder");
    add(
        "v1.3 header a directory",
        header_folder,
        ".header: is a directory",
    );
    let cases_header: [(&'static str, &'static str, &str, &str, &'static str); 12] = [
        (
            "wrong version",
            "v13_bad_version",
            "Version 1.3",
            "Version 1.2",
            "unsupported version `1.2`",
        ),
        (
            "missing Width",
            "v13_missing_width",
            "Width 4\n",
            "",
            "missing `Width`",
        ),
        (
            "duplicate Height",
            "v13_duplicate_height",
            "Height 3\n",
            "Height 3\nHeight 3\n",
            "duplicate `Height`",
        ),
        (
            "non-numeric spp",
            "v13_non_numeric_spp",
            "Samples per pixel 2",
            "Samples per pixel two",
            "not a non-negative integer",
        ),
        (
            "zero width",
            "v13_zero_width",
            "Width 4",
            "Width 0",
            "`Width` is 0",
        ),
        (
            "absurd height",
            "v13_absurd_height",
            "Height 3",
            "Height 99999999",
            "larger than the supported maximum",
        ),
        (
            "unknown encoding",
            "v13_unknown_encoding",
            "Encoding = binary",
            "Encoding = base64",
            "unknown encoding `base64`",
        ),
        (
            "unknown motion model",
            "v13_unknown_motion",
            "Motion model: affine",
            "Motion model: rigid",
            "unknown motion model `rigid`",
        ),
        (
            "wrong field line",
            "v13_wrong_fields",
            "mv_w,dwdx",
            "mv_z,dwdx",
            "field line",
        ),
        (
            "non-numeric CoC",
            "v13_bad_coc",
            "-15.242497",
            "minus",
            "not a finite number",
        ),
        (
            "unrecognised header line",
            "v13_unknown_line",
            "Width 4\n",
            "Width 4\nDepth 7\n",
            "unrecognised header line `Depth 7`",
        ),
        (
            "10^12 samples claimed",
            "v13_huge_count",
            "Width 4\nHeight 3\nSamples per pixel 2",
            "Width 1000000\nHeight 1000000\nSamples per pixel 1",
            "1000000000000 samples",
        ),
    ];
    for (name, file, from, to, expected) in cases_header {
        add(name, bin_header_case(dir, file, from, to), expected);
    }
    let empty = v13_case(dir, "v13_empty_header", "bin", |_| String::new(), |_| {});
    add("empty header", empty, "header is empty");

    // v1.3 binary data rules.
    let truncated = v13_case(
        dir,
        "v13_truncated",
        "bin",
        |h| h,
        |d| d.truncate(d.len() - 10),
    );
    add("truncated binary data", truncated, "truncated");
    let oversized = v13_case(dir, "v13_oversized", "bin", |h| h, |d| d.extend([0u8; 64]));
    add("oversized binary data", oversized, "oversized");
    let value_cases: [(&'static str, &'static str, usize, usize, f32, &'static str); 8] = [
        (
            "x one float past the far edge",
            "v13_x_past_edge",
            23,
            V13_X,
            next_float(WIDTH as f32),
            "sample 23: field `x` is 4.0000005, outside [0, 4]",
        ),
        (
            "NaN radiance",
            "v13_nan",
            5,
            V13_R,
            f32::NAN,
            "sample 5: field `r` is not finite",
        ),
        (
            "infinite motion",
            "v13_inf",
            7,
            V13_MV_X,
            f32::INFINITY,
            "sample 7: field `mv_x` is not finite",
        ),
        (
            "NaN depth",
            "v13_nan_w",
            0,
            V13_W,
            f32::NAN,
            "sample 0: field `w` is not finite",
        ),
        (
            "x outside the image",
            "v13_x_outside",
            3,
            V13_X,
            4.5,
            "sample 3: field `x` is 4.5, outside",
        ),
        (
            "u above 1",
            "v13_u_above_one",
            9,
            V13_U,
            1.25,
            "sample 9: field `u` is 1.25",
        ),
        (
            "t below 0",
            "v13_t_negative",
            11,
            V13_T,
            -0.25,
            "sample 11: field `t` is -0.25",
        ),
        (
            "infinite z/w",
            "v13_inf_zw",
            2,
            V13_ZW,
            f32::NEG_INFINITY,
            "sample 2: field `z/w` is not finite",
        ),
    ];
    for (name, file, index, field, value, expected) in value_cases {
        add(
            name,
            bin_value_case(dir, file, index, field, value),
            expected,
        );
    }

    // v1.3 text data rules.
    let text_cases: [(&'static str, &'static str, usize, usize, &str, &'static str); 5] = [
        (
            "text y one float past the far edge",
            "v13t_y_past_edge",
            22,
            1,
            "3.0000002",
            "sample 22: field `y` is 3.0000002, outside [0, 3]",
        ),
        (
            "text value not a number",
            "v13t_not_a_number",
            4,
            V13_W,
            "deep",
            "sample 4: field `w` is not a number",
        ),
        (
            "text NaN",
            "v13t_nan",
            6,
            V13_ZW,
            "NaN",
            "sample 6: field `z/w` is not finite",
        ),
        (
            "text v below -1",
            "v13t_v_below",
            1,
            V13_V,
            "-1.5",
            "sample 1: field `v` is -1.5",
        ),
        (
            "text line with 17 values",
            "v13t_many_values",
            2,
            V13_MV_X,
            "1,2",
            "has more than 16 values",
        ),
    ];
    for (name, file, index, field, value, expected) in text_cases {
        add(
            name,
            txt_value_case(dir, file, index, field, value),
            expected,
        );
    }
    let short_line = v13_case(
        dir,
        "v13t_short_line",
        "txt",
        |h| h,
        |d| {
            let text = String::from_utf8(d.clone()).expect("corpus text is UTF-8");
            *d = text.replacen(",0\n", "\n", 1).into_bytes();
        },
    );
    add("text line with 15 values", short_line, "has 15 values");
    let missing_line = v13_case(
        dir,
        "v13t_missing_line",
        "txt",
        |h| h,
        |d| {
            let keep = d[..d.len() - 1]
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            d.truncate(keep);
        },
    );
    add("text data missing a line", missing_line, "truncated");
    let extra_line = v13_case(
        dir,
        "v13t_extra_line",
        "txt",
        |h| h,
        |d| {
            let first_line = d.iter().position(|&b| b == b'\n').map_or(0, |i| i + 1);
            let line = d[..first_line].to_vec();
            d.extend(line);
        },
    );
    add("text data with an extra line", extra_line, "oversized");
    let huge_text = v13_case(
        dir,
        "v13t_huge_count",
        "txt",
        |h| {
            h.replacen(
                "Width 4\nHeight 3\nSamples per pixel 2",
                "Width 1000000\nHeight 1000000\nSamples per pixel 1",
                1,
            )
        },
        |_| {},
    );
    add(
        "text 10^12 samples claimed",
        huge_text,
        "1000000000000 samples",
    );

    // Native rules.
    add(
        "native wrong magic",
        native_case(dir, "native_bad_magic", |b| b[1] = b'X'),
        "wrong magic",
    );
    add(
        "native unknown version",
        native_case(dir, "native_bad_version", |b| b[8] = 2),
        "unsupported .tlfr version 2",
    );
    add(
        "native too short",
        native_case(dir, "native_too_short", |b| b.truncate(12)),
        "too short",
    );
    let corrupt_header = native_case(dir, "native_header_crc", |b| {
        let end = native_data_start(b);
        b[end - 2] = b'#';
    });
    add(
        "native header checksum",
        corrupt_header,
        "header checksum mismatch",
    );
    let corrupt_data = native_case(dir, "native_data_crc", |b| {
        let last = b.len() - 3;
        b[last] ^= 0x40;
    });
    add(
        "native data checksum",
        corrupt_data,
        "data checksum mismatch",
    );
    add(
        "native truncated",
        native_case(dir, "native_truncated", |b| b.truncate(b.len() - 7)),
        "truncated",
    );
    add(
        "native oversized",
        native_case(dir, "native_oversized", |b| b.extend([0u8; 3])),
        "oversized",
    );
    let json_cases: [(&'static str, &'static str, &str, &str, &'static str); 9] = [
        (
            "native 10^12 samples claimed",
            "native_huge_count",
            "\"sample_count\":24,",
            "\"sample_count\":1000000000000,",
            "claims 1000000000000 samples",
        ),
        (
            "native image out of proportion to its samples",
            "native_allocation_bomb",
            "\"width\":4,\"height\":3",
            "\"width\":1048576,\"height\":1048576",
            "header claims 1048576x1048576 pixels (128.0 TiB of per-pixel data) for 24 samples",
        ),
        (
            "native zero width",
            "native_zero_width",
            "\"width\":4",
            "\"width\":0",
            "image width is 0",
        ),
        (
            "native duplicate channel",
            "native_duplicate_channel",
            "\"name\":\"normal\"",
            "\"name\":\"albedo\"",
            "duplicate channel name `albedo`",
        ),
        (
            "native wrong record layout",
            "native_bad_layout",
            "\"name\":\"radiance\",\"type\":\"f32\",\"components\":3",
            "\"name\":\"radiance\",\"type\":\"f32\",\"components\":4",
            "unexpected record layout",
        ),
        (
            "native no camera section",
            "native_no_camera",
            "\"name\":\"camera\"",
            "\"name\":\"shadow\"",
            "no `camera` section",
        ),
        (
            "native malformed JSON",
            "native_bad_json",
            "{\"sections\"",
            "{sections",
            "malformed JSON header",
        ),
        (
            "native display window outside the image",
            "native_bad_display_window",
            "\"motion_model\":\"affine\"",
            "\"motion_model\":\"affine\",\"display_window\":{\"x\":2,\"y\":0,\"width\":3,\"height\":1}",
            "display window 3x1 at (2, 0) does not fit the 4x",
        ),
        (
            "native unfinished writer",
            "native_incomplete",
            "\"sample_count\":24",
            "\"sample_count\":null",
            "incomplete",
        ),
    ];
    for (name, file, from, to, expected) in json_cases {
        let path = native_case(dir, file, |b| {
            edit_native_json(b, |j| j.replacen(from, to, 1))
        });
        add(name, path, expected);
    }
    let nan = native_case(dir, "native_nan", |b| {
        set_native_value(b, 13, NATIVE_W, f32::NAN)
    });
    add("native NaN", nan, "sample 13: field `w` is not finite");
    let outside = native_case(dir, "native_x_outside", |b| {
        set_native_value(b, 20, NATIVE_X, -1.0)
    });
    add(
        "native x outside the image",
        outside,
        "sample 20: field `x` is -1",
    );
    let past = native_case(dir, "native_y_past_edge", |b| {
        set_native_value(b, 21, NATIVE_X + 1, next_float(HEIGHT as f32))
    });
    add(
        "native y one float past the far edge",
        past,
        "sample 21: field `y` is 3.0000002, outside [0, 3]",
    );
    let extra = native_case(dir, "native_inf_channel", |b| {
        set_native_value(b, 4, NATIVE_FIRST_EXTRA + 4, f32::INFINITY)
    });
    add(
        "native infinite extra channel",
        extra,
        "sample 4: field `extra channel` `normal` component 1",
    );

    // Linear checks and caps on the entries of a header (a quadratic duplicate check took
    // 80 s over 230,000 sections).
    add(
        "native too many sections",
        native_many_sections(dir, "native_many_sections", native::MAX_SECTIONS),
        "1025 sections, more than the 1024 supported",
    );
    add(
        "native too many channels",
        native_many_channels(dir, "native_many_channels", native::MAX_CHANNELS + 1),
        "257 extra channels, more than the 256 supported",
    );
    let (json, data) = native_template(dir, &valid_buffer());
    let twice = json.replacen(
        "]}",
        ",{\"name\":\"camera\",\"kind\":\"notes\",\"data_offset\":@END@,\"data_bytes\":0}]}",
        1,
    );
    add(
        "native duplicate section",
        native_from_json(dir, "native_duplicate_section", &twice, &data),
        "duplicate section `camera`",
    );
    let native_folder = dir.join("native_directory.tlfr");
    std::fs::create_dir(&native_folder).expect("cannot make corpus folder");
    add(
        "native file a directory",
        native_folder,
        "native_directory.tlfr: is a directory",
    );

    // Neither format.
    let unknown = dir.join("samples.exr");
    write_bytes(&unknown, b"not a sample buffer");
    add(
        "unknown extension",
        unknown,
        "unknown sample-buffer extension `exr`",
    );
    cases
}
