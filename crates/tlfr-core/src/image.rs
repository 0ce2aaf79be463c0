//! Images: a linear RGB float buffer and its file formats (EXR, PFM, PNG preview).
//!
//! EXR and PFM keep float32 values bit for bit; PNG is an 8-bit sRGB preview for looking at
//! results, never read back. Readers treat files as untrusted: sizes are checked against the
//! bytes actually present before anything is allocated, and every error names the file.

use crate::error::{Error, Result};
use std::io::{BufWriter, Cursor, Write};
use std::path::Path;

/// A linear RGB image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels, row by row from the top.
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    /// A black `width` x `height` image.
    pub fn new(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// An image whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> [f32; 3]) -> Image {
        let pixels = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Image {
            width,
            height,
            pixels,
        }
    }

    fn index(&self, x: u32, y: u32) -> usize {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside a {}x{} image",
            self.width,
            self.height
        );
        y as usize * self.width as usize + x as usize
    }

    /// The pixel in column `x`, row `y`. Panics outside the image.
    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[self.index(x, y)]
    }

    /// Sets the pixel in column `x`, row `y`. Panics outside the image.
    pub fn set(&mut self, x: u32, y: u32, value: [f32; 3]) {
        let i = self.index(x, y);
        self.pixels[i] = value;
    }

    /// One row of pixels, `y` counted from the top.
    pub fn row(&self, y: u32) -> &[[f32; 3]] {
        let start = self.index(0, y);
        &self.pixels[start..start + self.width as usize]
    }

    /// The `width` x `height` rectangle whose top-left pixel is `(x0, y0)`.
    /// Panics if the rectangle does not lie inside the image.
    pub fn crop(&self, x0: u32, y0: u32, width: u32, height: u32) -> Image {
        let inside = x0.checked_add(width).is_some_and(|x1| x1 <= self.width)
            && y0.checked_add(height).is_some_and(|y1| y1 <= self.height);
        assert!(
            inside,
            "crop {width}x{height} at ({x0}, {y0}) outside a {}x{} image",
            self.width, self.height
        );
        Image::from_fn(width, height, |x, y| self.get(x0 + x, y0 + y))
    }

    /// The images placed left to right, `gap` black columns apart, top-aligned; shorter
    /// images are padded with black below. Used for comparison strips.
    pub fn side_by_side(images: &[&Image], gap: u32) -> Image {
        let gaps = gap * images.len().saturating_sub(1) as u32;
        let width = images.iter().map(|i| i.width).sum::<u32>() + gaps;
        let height = images.iter().map(|i| i.height).max().unwrap_or(0);
        let mut strip = Image::new(width, height);
        let mut x0 = 0;
        for image in images {
            for y in 0..image.height {
                let start = strip.index(0, y) + x0 as usize;
                strip.pixels[start..start + image.width as usize].copy_from_slice(image.row(y));
            }
            x0 += image.width + gap;
        }
        strip
    }
}

/// Options for [`write()`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteOptions {
    /// Exposure in stops applied to PNG previews: the stored value is `linear * 2^exposure`
    /// before the sRGB transfer curve. Float formats ignore it and store values unchanged.
    pub exposure: f32,
}

/// Writes `image` in the format named by the file's extension: `.exr` (float32 RGB, ZIP
/// compressed), `.pfm` (colour PFM, little endian) or `.png` (8-bit sRGB preview).
pub fn write(image: &Image, path: &Path, options: &WriteOptions) -> Result<()> {
    if image.width == 0 || image.height == 0 {
        return Err(Error::Invalid(format!(
            "cannot write {}: the image is empty ({}x{})",
            path.display(),
            image.width,
            image.height
        )));
    }
    match extension(path).as_deref() {
        Some("exr") => write_exr(image, path),
        Some("pfm") => write_file(path, &encode_pfm(image)),
        Some("png") => write_png(image, path, options.exposure),
        _ => Err(Error::format(
            path,
            "unknown image extension (expected .exr, .pfm or .png)",
        )),
    }
}

/// Reads an `.exr` (first RGB layer, any sample type) or `.pfm` (colour or greyscale,
/// either byte order) image; greyscale is replicated to the three channels.
pub fn read(path: &Path) -> Result<Image> {
    match extension(path).as_deref() {
        Some("exr") => read_exr(path, &read_file(path)?),
        Some("pfm") => decode_pfm(path, &read_file(path)?),
        _ => Err(Error::format(
            path,
            "unknown image extension for reading (expected .exr or .pfm)",
        )),
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
}

fn read_file(path: &Path) -> Result<Vec<u8>> {
    crate::files::read_input(path)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

// ---------------------------------------------------------------------------------------
// PFM

/// Writes the first component of each pixel of `image` as a greyscale PFM (`Pf`, little
/// endian), the format of a single-channel image such as depth.
pub fn write_grey_pfm(image: &Image, path: &Path) -> Result<()> {
    if image.width == 0 || image.height == 0 {
        return Err(Error::Invalid(format!(
            "cannot write {}: the image is empty ({}x{})",
            path.display(),
            image.width,
            image.height
        )));
    }
    let header = format!("Pf\n{} {}\n-1.0\n", image.width, image.height);
    let mut bytes = Vec::with_capacity(header.len() + image.pixels.len() * 4);
    bytes.extend_from_slice(header.as_bytes());
    for y in (0..image.height).rev() {
        for pixel in image.row(y) {
            bytes.extend_from_slice(&pixel[0].to_le_bytes());
        }
    }
    write_file(path, &bytes)
}

fn encode_pfm(image: &Image) -> Vec<u8> {
    let header = format!("PF\n{} {}\n-1.0\n", image.width, image.height);
    let mut bytes = Vec::with_capacity(header.len() + image.pixels.len() * 12);
    bytes.extend_from_slice(header.as_bytes());
    for y in (0..image.height).rev() {
        for value in image.row(y).iter().flatten() {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
    }
    bytes
}

/// The parsed header of a PFM file.
struct PfmHeader {
    width: u32,
    height: u32,
    channels: usize,
    little_endian: bool,
    data_offset: usize,
}

fn decode_pfm(path: &Path, bytes: &[u8]) -> Result<Image> {
    let header = parse_pfm_header(path, bytes)?;
    let data = &bytes[header.data_offset..];
    // Checked: a header's numbers can make a product that wraps to the length of no data.
    let expected = (header.width as u64)
        .checked_mul(header.height as u64)
        .and_then(|pixels| pixels.checked_mul(4 * header.channels as u64));
    if expected != Some(data.len() as u64) {
        let needed = expected.map_or_else(|| "more than 2^64".to_string(), |b| b.to_string());
        return Err(Error::format(
            path,
            format!(
                "PFM header says {}x{} with {} channel(s), i.e. {needed} bytes of pixel data, \
                 but the file holds {}",
                header.width,
                header.height,
                header.channels,
                data.len()
            ),
        ));
    }
    let decode = |chunk: &[u8]| {
        let raw = [chunk[0], chunk[1], chunk[2], chunk[3]];
        if header.little_endian {
            f32::from_le_bytes(raw)
        } else {
            f32::from_be_bytes(raw)
        }
    };
    let width = header.width as usize;
    let pixel_bytes = 4 * header.channels;
    let mut image = Image::new(header.width, header.height);
    // PFM stores the bottom row first.
    for (file_row, bytes) in data.chunks_exact(width * pixel_bytes).enumerate() {
        let y = header.height as usize - 1 - file_row;
        let row = &mut image.pixels[y * width..][..width];
        for (pixel, bytes) in row.iter_mut().zip(bytes.chunks_exact(pixel_bytes)) {
            *pixel = if header.channels == 3 {
                [
                    decode(&bytes[0..4]),
                    decode(&bytes[4..8]),
                    decode(&bytes[8..12]),
                ]
            } else {
                [decode(bytes); 3]
            };
        }
    }
    Ok(image)
}

fn parse_pfm_header(path: &Path, bytes: &[u8]) -> Result<PfmHeader> {
    let bad = |message: String| Error::format(path, format!("malformed PFM header: {message}"));
    let mut cursor = 0;
    let mut token =
        |name: &str| next_token(bytes, &mut cursor).ok_or_else(|| bad(format!("missing {name}")));
    let channels = match token("magic")? {
        "PF" => 3,
        "Pf" => 1,
        other => {
            return Err(bad(format!(
                "magic is `{}`, expected PF or Pf",
                clip(other)
            )))
        }
    };
    let width = parse_dimension(token("width")?).map_err(|m| bad(format!("width {m}")))?;
    let height = parse_dimension(token("height")?).map_err(|m| bad(format!("height {m}")))?;
    let scale_text = token("scale")?;
    let scale: f32 = scale_text
        .parse()
        .ok()
        .filter(|s: &f32| s.is_finite() && *s != 0.0)
        .ok_or_else(|| {
            bad(format!(
                "scale `{}` is not a non-zero number",
                clip(scale_text)
            ))
        })?;
    // Exactly one whitespace byte separates the header from the pixel data.
    if !bytes.get(cursor).is_some_and(u8::is_ascii_whitespace) {
        return Err(bad("no whitespace after the scale".into()));
    }
    Ok(PfmHeader {
        width,
        height,
        channels,
        little_endian: scale < 0.0,
        data_offset: cursor + 1,
    })
}

/// The next whitespace-separated ASCII token starting at `*cursor`, leaving the cursor just
/// after it. Header tokens are short, so anything longer than 64 bytes is rejected.
fn next_token<'a>(bytes: &'a [u8], cursor: &mut usize) -> Option<&'a str> {
    while bytes.get(*cursor).is_some_and(u8::is_ascii_whitespace) {
        *cursor += 1;
    }
    let start = *cursor;
    while bytes
        .get(*cursor)
        .is_some_and(|b| !b.is_ascii_whitespace() && *cursor - start < 64)
    {
        *cursor += 1;
    }
    let token = std::str::from_utf8(&bytes[start..*cursor]).ok()?;
    let ends_cleanly = bytes.get(*cursor).is_none_or(u8::is_ascii_whitespace);
    (!token.is_empty() && ends_cleanly).then_some(token)
}

fn parse_dimension(text: &str) -> std::result::Result<u32, String> {
    match text.parse::<u32>() {
        Ok(0) => Err("is zero".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("`{}` is not a positive integer", clip(text))),
    }
}

/// A header token shortened for an error message.
fn clip(text: &str) -> String {
    text.chars().take(16).collect()
}

// ---------------------------------------------------------------------------------------
// EXR

/// Decoded pixels never exceed this many per byte of file: lossless EXR compression
/// (ZIP at best about 1000:1 on half-float data) cannot expand further.
const EXR_MAX_PIXELS_PER_BYTE: u64 = 2048;
/// Hard limit on the pixel count of an EXR image (12 GiB as RGB float32).
const EXR_MAX_PIXELS: u64 = 1 << 30;

/// Bytes of a pixel of four 32-bit float channels: a block may hold as many bytes as the
/// largest layer the file may claim has pixels of those.
const EXR_RGBA_F32_BYTES: u64 = 16;

fn write_exr(image: &Image, path: &Path) -> Result<()> {
    write_exr_with_layers(image, &[], path)
}

/// Channels written beside an image's RGB in one EXR, named `name.CHANNEL` (the layer
/// convention of OpenEXR's channel names: `albedo.R`, `depth.Z`).
#[derive(Clone, Copy, Debug)]
pub struct ExrLayer<'a> {
    /// The layer's name, the prefix of its channels.
    pub name: &'a str,
    /// The names of its channels: channel `i` holds component `i` of `image` (one to three).
    pub channels: &'a [&'a str],
    /// The values, of the size of the image they are written beside.
    pub image: &'a Image,
}

/// Writes `image` as the `R`, `G`, `B` channels of a float32 EXR (ZIP compressed, one part)
/// with the channels of `layers` beside them.
pub fn write_exr_with_layers(image: &Image, layers: &[ExrLayer], path: &Path) -> Result<()> {
    use exr::prelude::{
        AnyChannel, AnyChannels, Encoding, FlatSamples, Layer, LayerAttributes, SmallVec, Vec2,
        WritableImage,
    };
    let component = |image: &Image, c: usize| -> FlatSamples {
        FlatSamples::F32(image.pixels.iter().map(|p| p[c]).collect())
    };
    let mut channels: Vec<AnyChannel<FlatSamples>> = ["R", "G", "B"]
        .iter()
        .enumerate()
        .map(|(c, name)| AnyChannel::new(*name, component(image, c)))
        .collect();
    for layer in layers {
        let same_size = (layer.image.width, layer.image.height) == (image.width, image.height);
        if !same_size || layer.channels.is_empty() || layer.channels.len() > 3 {
            return Err(Error::Invalid(format!(
                "cannot write {}: layer `{}` has {} channels of a {}x{} image beside a {}x{} \
                 image",
                path.display(),
                layer.name,
                layer.channels.len(),
                layer.image.width,
                layer.image.height,
                image.width,
                image.height
            )));
        }
        for (c, channel) in layer.channels.iter().enumerate() {
            let name = format!("{}.{channel}", layer.name);
            channels.push(AnyChannel::new(name.as_str(), component(layer.image, c)));
        }
    }
    let layer = Layer::new(
        Vec2(image.width as usize, image.height as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    exr::image::Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|e| exr_error(path, e))
}

/// Reads the channels `name.CHANNEL` of an EXR's first layer as an image (channel `i` in
/// component `i`, the others zero); `name` empty reads the channels named `channels` alone.
/// An error names the file and the channel missing.
pub fn read_exr_layer(path: &Path, name: &str, channels: &[&str]) -> Result<Image> {
    use exr::prelude::{read, FlatSamples, ReadChannels, ReadLayers};
    let bytes = read_file(path)?;
    check_exr_size(path, &bytes)?;
    let decoded = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| exr_error(path, e))?;
    let layer = &decoded.layer_data;
    let size = layer.size;
    let mut image = Image::new(size.0 as u32, size.1 as u32);
    for (c, channel) in channels.iter().take(3).enumerate() {
        let full = if name.is_empty() {
            channel.to_string()
        } else {
            format!("{name}.{channel}")
        };
        let found = layer
            .channel_data
            .list
            .iter()
            .find(|ch| ch.name.to_string() == full)
            .ok_or_else(|| Error::format(path, format!("EXR has no channel `{full}`")))?;
        let values: Vec<f32> = match &found.sample_data {
            FlatSamples::F16(v) => v.iter().map(|h| h.to_f32()).collect(),
            FlatSamples::F32(v) => v.clone(),
            FlatSamples::U32(v) => v.iter().map(|&u| u as f32).collect(),
        };
        for (pixel, value) in image.pixels.iter_mut().zip(values) {
            pixel[c] = value;
        }
    }
    Ok(image)
}

fn read_exr(path: &Path, bytes: &[u8]) -> Result<Image> {
    use exr::prelude::{read, ReadChannels, ReadLayers, RgbaChannels, Vec2};
    check_exr_size(path, bytes)?;
    let create = |size: Vec2<usize>, _: &RgbaChannels| Image::new(size.0 as u32, size.1 as u32);
    let set = |image: &mut Image, at: Vec2<usize>, (r, g, b, _a): (f32, f32, f32, f32)| {
        let i = at.1 * image.width as usize + at.0;
        image.pixels[i] = [r, g, b];
    };
    let decoded = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(create, set)
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| exr_error(path, e))?;
    Ok(decoded.layer_data.channel_data.pixels)
}

/// Rejects headers whose layers claim more pixels than the file could possibly encode,
/// before the decoder allocates for them.
fn check_exr_size(path: &Path, bytes: &[u8]) -> Result<()> {
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| exr_error(path, e))?;
    let limit = (bytes.len() as u64)
        .saturating_mul(EXR_MAX_PIXELS_PER_BYTE)
        .min(EXR_MAX_PIXELS);
    for header in &meta.headers {
        let size = header.layer_size;
        let pixels = (size.0 as u64).saturating_mul(size.1 as u64);
        if pixels > limit {
            return Err(Error::format(
                path,
                format!(
                    "EXR layer claims {}x{} pixels, more than a {}-byte file can hold",
                    size.0,
                    size.1,
                    bytes.len()
                ),
            ));
        }
        // The decoder reserves a whole block's bytes before it reads one.
        let block = header.max_block_pixel_size();
        if header.max_block_byte_size() as u64 > limit.saturating_mul(EXR_RGBA_F32_BYTES) {
            return Err(Error::format(
                path,
                format!(
                    "EXR blocks of {}x{} pixels ({} bytes each) are more than a {}-byte file \
                     can hold",
                    block.0,
                    block.1,
                    header.max_block_byte_size(),
                    bytes.len()
                ),
            ));
        }
    }
    Ok(())
}

fn exr_error(path: &Path, error: exr::error::Error) -> Error {
    match error {
        exr::error::Error::Io(source) => Error::io(path, source),
        other => Error::format(path, format!("EXR: {other}")),
    }
}

// ---------------------------------------------------------------------------------------
// PNG

/// The sRGB transfer curve applied to a linear value, clamped to [0, 1] and quantised to
/// 8 bits (rounded to nearest). Non-finite values become 0.
pub fn linear_to_srgb8(linear: f32) -> u8 {
    let v = if linear.is_finite() {
        linear.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let encoded = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (encoded * 255.0 + 0.5).clamp(0.0, 255.0) as u8
}

fn write_png(image: &Image, path: &Path, exposure: f32) -> Result<()> {
    let gain = exposure.exp2();
    let data: Vec<u8> = image
        .pixels
        .iter()
        .flatten()
        .map(|&v| linear_to_srgb8(v * gain))
        .collect();
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut writer = BufWriter::new(file);
    let png_error = |e: png::EncodingError| match e {
        png::EncodingError::IoError(source) => Error::io(path, source),
        other => Error::format(path, format!("PNG: {other}")),
    };
    {
        let mut encoder = png::Encoder::new(&mut writer, image.width, image.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut png_writer = encoder.write_header().map_err(png_error)?;
        png_writer.write_image_data(&data).map_err(png_error)?;
        png_writer.finish().map_err(png_error)?;
    }
    writer.flush().map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_endpoints_and_midpoint() {
        assert_eq!(linear_to_srgb8(0.0), 0);
        assert_eq!(linear_to_srgb8(1.0), 255);
        assert_eq!(linear_to_srgb8(7.0), 255);
        assert_eq!(linear_to_srgb8(-1.0), 0);
        assert_eq!(linear_to_srgb8(f32::NAN), 0);
        // 0.214041 is the linear value of sRGB 0.5 (127.5 / 255).
        assert_eq!(linear_to_srgb8(0.2140), 127);
        assert_eq!(linear_to_srgb8(0.2142), 128);
    }

    #[test]
    fn pfm_tokens_split_on_any_whitespace() {
        let bytes = b"PF\r\n 3\t2\n-1.0\n";
        let mut cursor = 0;
        let tokens: Vec<_> = std::iter::from_fn(|| next_token(bytes, &mut cursor)).collect();
        assert_eq!(tokens, ["PF", "3", "2", "-1.0"]);
    }

    #[test]
    fn overlong_token_is_rejected() {
        let bytes = [b'1'; 100];
        assert_eq!(next_token(&bytes, &mut 0), None);
    }

    #[test]
    fn exr_layers_and_grey_pfm_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let colour = Image::from_fn(3, 2, |x, y| [x as f32, y as f32, 0.25]);
        let albedo = Image::from_fn(3, 2, |x, y| [0.5, x as f32 * 0.1, y as f32 + 7.0]);
        let depth = Image::from_fn(3, 2, |x, y| [(x + 10 * y) as f32; 3]);
        let layers = [
            ExrLayer {
                name: "albedo",
                channels: &["R", "G", "B"],
                image: &albedo,
            },
            ExrLayer {
                name: "depth",
                channels: &["Z"],
                image: &depth,
            },
        ];
        let path = dir.path().join("layers.exr");
        write_exr_with_layers(&colour, &layers, &path).unwrap();
        assert_eq!(read(&path).unwrap(), colour);
        assert_eq!(
            read_exr_layer(&path, "albedo", &["R", "G", "B"]).unwrap(),
            albedo
        );
        let z = read_exr_layer(&path, "depth", &["Z"]).unwrap();
        assert!(z
            .pixels
            .iter()
            .zip(&depth.pixels)
            .all(|(a, b)| a == &[b[0], 0.0, 0.0]));
        let missing = read_exr_layer(&path, "normal", &["X"])
            .unwrap_err()
            .to_string();
        assert!(missing.contains("no channel `normal.X`"), "{missing}");
        let wrong_size = ExrLayer {
            image: &Image::new(2, 2),
            ..layers[0]
        };
        assert!(write_exr_with_layers(&colour, &[wrong_size], &path).is_err());

        let grey = dir.path().join("depth.pfm");
        write_grey_pfm(&depth, &grey).unwrap();
        assert_eq!(read(&grey).unwrap(), depth);
        assert_eq!(
            std::fs::read(&grey).unwrap().len(),
            "Pf\n3 2\n-1.0\n".len() + 24
        );
    }

    #[test]
    fn side_by_side_places_and_pads() {
        let a = Image::from_fn(2, 2, |x, y| [x as f32, y as f32, 1.0]);
        let b = Image::from_fn(1, 3, |_, y| [5.0, y as f32, 2.0]);
        let strip = Image::side_by_side(&[&a, &b], 1);
        assert_eq!((strip.width, strip.height), (4, 3));
        assert_eq!(strip.get(1, 1), [1.0, 1.0, 1.0]);
        assert_eq!(strip.get(2, 0), [0.0; 3]);
        assert_eq!(strip.get(3, 2), [5.0, 2.0, 2.0]);
        assert_eq!(strip.get(0, 2), [0.0; 3]);
        assert_eq!(strip.crop(3, 0, 1, 3), b);
    }
}
