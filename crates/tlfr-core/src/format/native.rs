//! The native `.tlfr` format: one file, a checksummed JSON header, fixed-stride records.
//!
//! Layout (all integers little-endian):
//!
//! | offset | bytes        | contents                                                  |
//! |--------|--------------|-----------------------------------------------------------|
//! | 0      | 8            | magic `\x89TLFR\r\n\x1a`                                 |
//! | 8      | 4            | format version, `1`                                       |
//! | 12     | 4            | `header_len`: bytes of the JSON header                    |
//! | 16     | 4            | CRC-32 of the JSON header bytes                           |
//! | 20     | `header_len` | UTF-8 JSON, padded with spaces to a multiple of 64 bytes  |
//! | ...    |              | each section's records at its `data_offset`               |
//!
//! The header lists named sections; version 1 writes one, `camera`, of kind `samples`, whose
//! records are the 14 core f32 fields of a [`Sample`] (in its field order) followed by the
//! extra channels, `record_bytes` apart. Each section records its sample count, data offset,
//! data length and the CRC-32 of its data. [`NativeWriter`] streams: it writes the header with
//! the count and checksum unknown (`null`) but with room reserved for them, appends records,
//! and on [`NativeWriter::finish`] rewrites the header in place; a file whose writer never
//! finished is refused as incomplete. An indexed file adds a second section, `camera_index`
//! ([`tile_index`]): the records stored tile by tile and a table of where each tile starts,
//! so that [`read_region`] reads the samples of an image region without scanning the file.
//! `docs/FORMAT.md` has the full description.

use super::records::{self, ExtraField, MappedData, RecordLayout};
use super::tile_index::{self, IndexSection, TileGrid, TileIndex, INDEX_SECTION};
use crate::camera::Camera;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::files;
use crate::sample::{check_image_size, validate_sample, Channel, Sample, SampleBuffer};
use crate::shadow::{LightProjection, ShadowBuffer, SHADOW_SECTION};
use memmap2::Mmap;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The 8 bytes every `.tlfr` file starts with.
pub const MAGIC: [u8; 8] = *b"\x89TLFR\r\n\x1a";

/// The format version this module reads and writes.
pub const VERSION: u32 = 1;

/// Bytes before the JSON header: magic, version, header length, header CRC-32.
pub const PREFIX_BYTES: usize = 20;

/// The name of the section holding the camera samples.
pub const CAMERA_SECTION: &str = "camera";

/// The kind of a section holding sample records.
pub const SAMPLES_KIND: &str = "samples";

/// The largest width or height accepted.
pub const MAX_DIMENSION: u32 = 1 << 20;

/// The largest number of components of one extra channel.
pub const MAX_COMPONENTS: u32 = 1024;

/// The largest number of extra channels of a section.
pub const MAX_CHANNELS: usize = 256;

/// The largest number of sections of a file.
pub const MAX_SECTIONS: usize = 1024;

/// The largest JSON header accepted.
const MAX_HEADER_BYTES: u32 = 4 << 20;

/// Section data and the header end on multiples of this many bytes.
const ALIGNMENT: usize = 64;

/// The core fields of a record and their component counts, in [`Sample`] field order.
const CORE_FIELDS: [(&str, u32); 10] = [
    ("x", 1),
    ("y", 1),
    ("u", 1),
    ("v", 1),
    ("t", 1),
    ("w", 1),
    ("radiance", 3),
    ("motion", 3),
    ("dwdx", 1),
    ("dwdy", 1),
];

/// Bytes of the core fields of a record.
const CORE_BYTES: usize = 56;

/// The whole JSON header as read: sections of any kind.
#[derive(Deserialize)]
struct FileHeader {
    sections: Vec<serde_json::Value>,
}

/// Where a section's data lies; every section kind has these keys.
#[derive(Deserialize)]
struct Extent {
    name: String,
    data_offset: u64,
    data_bytes: Option<u64>,
}

/// One field of a record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Field {
    name: String,
    #[serde(rename = "type")]
    kind: String,
    components: u32,
    offset: u64,
}

/// A section of camera samples.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct SamplesSection {
    name: String,
    kind: String,
    width: u32,
    height: u32,
    camera: Camera,
    record_bytes: u64,
    fields: Vec<Field>,
    sample_count: Option<u64>,
    data_offset: u64,
    data_bytes: Option<u64>,
    data_crc32: Option<u32>,
}

impl SamplesSection {
    /// A section for the given image and extra channels, with the count still unknown.
    fn new(width: u32, height: u32, camera: &Camera, channels: &[(&str, u32)]) -> Self {
        let mut fields = Vec::new();
        let mut offset = 0u64;
        let all = CORE_FIELDS.iter().copied().chain(channels.iter().copied());
        for (name, components) in all {
            fields.push(Field {
                name: name.to_string(),
                kind: "f32".into(),
                components,
                offset,
            });
            offset += 4 * components as u64;
        }
        SamplesSection {
            name: CAMERA_SECTION.into(),
            kind: SAMPLES_KIND.into(),
            width,
            height,
            camera: camera.clone(),
            record_bytes: offset,
            fields,
            sample_count: None,
            data_offset: 0,
            data_bytes: None,
            data_crc32: None,
        }
    }

    /// The extra channels: `(name, components)` after the core fields.
    fn channels(&self) -> impl Iterator<Item = (&str, u32)> {
        self.fields[CORE_FIELDS.len()..]
            .iter()
            .map(|f| (f.name.as_str(), f.components))
    }
}

/// Checks image size and extra channels; the error is a message.
fn check_layout(
    width: u32,
    height: u32,
    channels: &[(&str, u32)],
) -> std::result::Result<(), String> {
    for (what, n) in [("width", width), ("height", height)] {
        if n == 0 || n > MAX_DIMENSION {
            return Err(format!("image {what} is {n}, outside [1, {MAX_DIMENSION}]"));
        }
    }
    if channels.len() > MAX_CHANNELS {
        return Err(format!(
            "{} extra channels, more than the {MAX_CHANNELS} supported",
            channels.len()
        ));
    }
    let mut names: HashSet<&str> = CORE_FIELDS.iter().map(|(core, _)| *core).collect();
    for (name, components) in channels {
        if name.is_empty() {
            return Err("an extra channel has an empty name".into());
        }
        if !names.insert(name) {
            return Err(format!("duplicate channel name `{name}`"));
        }
        if *components == 0 || *components > MAX_COMPONENTS {
            return Err(format!(
                "channel `{name}` has {components} components, outside [1, {MAX_COMPONENTS}]"
            ));
        }
    }
    Ok(())
}

/// Checks that the camera's display window, if any, lies inside the image.
fn check_display_window(
    width: u32,
    height: u32,
    camera: &Camera,
) -> std::result::Result<(), String> {
    camera
        .output_window(width, height)
        .map(|_| ())
        .map_err(|e| match e {
            Error::Invalid(message) => message,
            other => other.to_string(),
        })
}

/// Serialises the header with `sections` (each already encoded, so that its keys keep their
/// order), padded with spaces to `len` bytes when given, or to the next multiple of
/// [`ALIGNMENT`] (counting the prefix) otherwise.
fn header_bytes(sections: &[Vec<u8>], len: Option<usize>) -> Result<Vec<u8>> {
    let mut bytes = b"{\"sections\":[".to_vec();
    bytes.extend_from_slice(&sections.join(&b','));
    bytes.extend_from_slice(b"]}");
    let target = len.unwrap_or_else(|| {
        (PREFIX_BYTES + bytes.len() + 1).next_multiple_of(ALIGNMENT) - PREFIX_BYTES
    });
    if bytes.len() > target {
        return Err(Error::Invalid(
            "the .tlfr header outgrew its reserved room".into(),
        ));
    }
    bytes.resize(target - 1, b' ');
    bytes.push(b'\n');
    Ok(bytes)
}

/// The encoded header entries of a camera section and, when indexed, its index.
fn written_sections(
    section: &SamplesSection,
    index: Option<&IndexSection>,
) -> Result<Vec<Vec<u8>>> {
    let encode =
        |e: serde_json::Error| Error::Invalid(format!("cannot encode the .tlfr header: {e}"));
    let mut sections = vec![serde_json::to_vec(section).map_err(encode)?];
    if let Some(index) = index {
        sections.push(serde_json::to_vec(index).map_err(encode)?);
    }
    Ok(sections)
}

/// Writes a `.tlfr` file sample by sample, so that a renderer need not keep its samples.
///
/// The header is written first with the sample count and data checksum unknown; records are
/// appended; [`NativeWriter::finish`] patches the header in place. An indexed writer
/// ([`NativeWriter::create_indexed`]) writes records pushed tile by tile straight into
/// place. Once a record comes out of tile order it moves the records so far to a temporary
/// file beside the output and appends the rest there; `finish` then sorts them into their
/// tiles in one pass, with memory bounded by [`SORT_BUFFER_BYTES`] whatever the number of
/// samples.
pub struct NativeWriter {
    path: PathBuf,
    out: BufWriter<File>,
    section: SamplesSection,
    header_len: usize,
    extra_values: usize,
    count: u64,
    crc: crc32fast::Hasher,
    record: Vec<u8>,
    index: Option<Tiling>,
}

/// Memory, in bytes, that an indexed writer's sort buffers records in, over all tiles.
pub const SORT_BUFFER_BYTES: usize = 64 << 20;

/// Where an indexed writer's records go, and the index they make.
struct Tiling {
    grid: TileGrid,
    counts: Vec<u64>,
    section: IndexSection,
    /// While the records come tile by tile, straight into the output: the tile of the last
    /// one and each tile's checksum.
    in_order: Option<InOrder>,
    /// Once a record came out of tile order: every record so far, in the order they came.
    spill: Option<Spill>,
}

/// The state of records written in tile order.
struct InOrder {
    tile: usize,
    crcs: Vec<crc32fast::Hasher>,
}

/// The records of an indexed writer before they are sorted into tiles.
struct Spill {
    path: PathBuf,
    out: Option<BufWriter<File>>,
}

impl Drop for Spill {
    fn drop(&mut self) {
        self.out = None;
        let _ = std::fs::remove_file(&self.path);
    }
}

impl NativeWriter {
    /// Creates `path` for a `width` x `height` buffer from `camera`, whose samples carry the
    /// extra channels `channels` (`(name, components)`, in the order their values are pushed).
    /// The samples are stored in the order they are pushed, without an index.
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        camera: &Camera,
        channels: &[(&str, u32)],
    ) -> Result<Self> {
        NativeWriter::open(path, width, height, camera, channels, None)
    }

    /// As [`NativeWriter::create`], but the samples are stored tile by tile, `tile_size`
    /// pixels a side, with a spatial index ([`tile_index`]): whatever order they are pushed
    /// in, [`read_region`] then reads the samples of a region without scanning the file. The
    /// records wait in `PATH.unsorted` (created beside `path`, removed by `finish` or when
    /// the writer is dropped).
    pub fn create_indexed(
        path: &Path,
        width: u32,
        height: u32,
        camera: &Camera,
        channels: &[(&str, u32)],
        tile_size: u32,
    ) -> Result<Self> {
        let grid = TileGrid::new(width, height, tile_size).map_err(|m| Error::format(path, m))?;
        NativeWriter::open(path, width, height, camera, channels, Some(grid))
    }

    fn open(
        path: &Path,
        width: u32,
        height: u32,
        camera: &Camera,
        channels: &[(&str, u32)],
        grid: Option<TileGrid>,
    ) -> Result<Self> {
        check_layout(width, height, channels)
            .and_then(|_| check_display_window(width, height, camera))
            .map_err(|m| Error::format(path, m))?;
        let mut section = SamplesSection::new(width, height, camera, channels);
        let index_section = grid.as_ref().map(IndexSection::new);
        // Reserve room for the largest values the final header can hold.
        let mut largest = section.clone();
        largest.sample_count = Some(u64::MAX);
        largest.data_offset = u64::MAX;
        largest.data_bytes = Some(u64::MAX);
        largest.data_crc32 = Some(u32::MAX);
        let largest_index = index_section.clone().map(|mut index| {
            index.data_offset = u64::MAX;
            index.data_bytes = Some(u64::MAX);
            index.data_crc32 = Some(u32::MAX);
            index
        });
        let header_len =
            header_bytes(&written_sections(&largest, largest_index.as_ref())?, None)?.len();
        section.data_offset = (PREFIX_BYTES + header_len) as u64;
        let index = match (grid, index_section) {
            (Some(grid), Some(index)) => Some(Tiling::new(grid, index)),
            _ => None,
        };
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let mut writer = NativeWriter {
            path: path.to_path_buf(),
            out: BufWriter::with_capacity(1 << 20, file),
            extra_values: channels.iter().map(|c| c.1 as usize).sum(),
            record: Vec::with_capacity(section.record_bytes as usize),
            section,
            header_len,
            count: 0,
            crc: crc32fast::Hasher::new(),
            index,
        };
        let header = writer.header()?;
        let prefix = prefix(&header);
        writer
            .out
            .write_all(&prefix)
            .and_then(|_| writer.out.write_all(&header))
            .map_err(|e| Error::io(path, e))?;
        Ok(writer)
    }

    /// The header as it stands, in its reserved room.
    fn header(&self) -> Result<Vec<u8>> {
        let index = self.index.as_ref().map(|tiling| &tiling.section);
        header_bytes(
            &written_sections(&self.section, index)?,
            Some(self.header_len),
        )
    }

    /// Appends one sample and its extra-channel values (all channels' components,
    /// concatenated in channel order). The sample is validated first.
    pub fn push(&mut self, sample: &Sample, extra: &[f32]) -> Result<()> {
        if extra.len() != self.extra_values {
            return Err(Error::Invalid(format!(
                "{}: sample {} has {} extra values, the channels need {}",
                self.path.display(),
                self.count,
                extra.len(),
                self.extra_values
            )));
        }
        let invalid =
            validate_sample(sample, self.section.width, self.section.height).or_else(|| {
                extra.iter().position(|v| !v.is_finite()).map(|i| {
                    (
                        "extra channel",
                        format!("value {i} is not finite ({})", extra[i]),
                    )
                })
            });
        if let Some((field, problem)) = invalid {
            return Err(Error::Sample {
                path: self.path.clone(),
                index: self.count,
                field,
                problem,
            });
        }
        self.record.clear();
        encode_record(sample, extra, &mut self.record);
        match &mut self.index {
            Some(tiling) => tiling.push(sample, &self.record, &mut self.out, &self.path)?,
            None => {
                self.crc.update(&self.record);
                self.out
                    .write_all(&self.record)
                    .map_err(|e| Error::io(&self.path, e))?;
            }
        }
        self.count += 1;
        Ok(())
    }

    /// Completes the file: writes the final sample count and data checksum into the header
    /// (for an indexed writer, after sorting the records into their tiles and appending the
    /// index). A file whose image is out of all proportion to its samples (see
    /// [`check_image_size`]) is left incomplete, which readers refuse, and is an error.
    pub fn finish(mut self) -> Result<()> {
        let path = self.path.clone();
        check_image_size(self.section.width, self.section.height, self.count)
            .map_err(|m| Error::format(&path, format!("cannot write {m}")))?;
        let data_bytes = self.count * self.section.record_bytes;
        self.section.sample_count = Some(self.count);
        self.section.data_bytes = Some(data_bytes);
        if let Some(tiling) = &mut self.index {
            let data_end = self.section.data_offset + data_bytes;
            let (crc, index) = tiling.place(&mut self.out, &self.section, &path)?;
            self.crc = crc;
            tiling.write_index(&mut self.out, &index, data_end, &path)?;
        }
        self.section.data_crc32 = Some(self.crc.clone().finalize());
        let header = self.header()?;
        let prefix = prefix(&header);
        let patch = |out: &mut BufWriter<File>| -> std::io::Result<()> {
            out.flush()?;
            let file = out.get_mut();
            file.seek(SeekFrom::Start(0))?;
            file.write_all(&prefix)?;
            file.write_all(&header)?;
            file.flush()
        };
        patch(&mut self.out).map_err(|e| Error::io(&path, e))
    }
}

impl Tiling {
    fn new(grid: TileGrid, section: IndexSection) -> Tiling {
        Tiling {
            counts: vec![0; grid.count()],
            in_order: Some(InOrder {
                tile: 0,
                crcs: vec![crc32fast::Hasher::new(); grid.count()],
            }),
            spill: None,
            grid,
            section,
        }
    }

    /// Writes the record of `sample`: into `out` (the output, at the end of the records so
    /// far) while the records come in tile order, else into the spill, moving the records
    /// so far there the first time one comes out of order.
    fn push(
        &mut self,
        sample: &Sample,
        record: &[u8],
        out: &mut BufWriter<File>,
        path: &Path,
    ) -> Result<()> {
        let tile = self.grid.tile_of(sample.x, sample.y).ok_or_else(|| {
            Error::Invalid(format!(
                "{}: a validated sample lies outside the image",
                path.display()
            ))
        })?;
        match &mut self.in_order {
            Some(order) if tile >= order.tile => {
                order.tile = tile;
                order.crcs[tile].update(record);
                out.write_all(record).map_err(|e| Error::io(path, e))?;
            }
            Some(_) => {
                let written = self.counts.iter().sum::<u64>() * record.len() as u64;
                self.spill = Some(Spill::create(path, out, written)?);
                self.in_order = None;
                self.spill_record(record)?;
            }
            None => self.spill_record(record)?,
        }
        self.counts[tile] += 1;
        Ok(())
    }

    fn spill_record(&mut self, record: &[u8]) -> Result<()> {
        let spill = self
            .spill
            .as_mut()
            .expect("out-of-order records are spilled");
        let out = spill.out.as_mut().expect("the spill is open until sorted");
        out.write_all(record).map_err(|e| Error::io(&spill.path, e))
    }

    /// Puts the records in their tiles in `out`, at the data of `section` (they are there
    /// already when they came in tile order); returns the CRC-32 state of the data and the
    /// index.
    fn place(
        &mut self,
        out: &mut BufWriter<File>,
        section: &SamplesSection,
        path: &Path,
    ) -> Result<(crc32fast::Hasher, TileIndex)> {
        out.flush().map_err(|e| Error::io(path, e))?;
        let crcs = match (self.in_order.take(), self.spill.as_mut()) {
            (Some(order), _) => order.crcs,
            (None, Some(spill)) => spill.sort_into(out, section, &self.grid, &self.counts, path)?,
            (None, None) => unreachable!("records are in order or spilled"),
        };
        let mut total = crc32fast::Hasher::new();
        for crc in &crcs {
            total.combine(crc);
        }
        let starts = std::iter::once(0)
            .chain(self.counts.iter().scan(0u64, |sum, count| {
                *sum += count;
                Some(*sum)
            }))
            .collect();
        let index = TileIndex {
            grid: self.grid,
            starts,
            crcs: crcs.into_iter().map(|c| c.finalize()).collect(),
        };
        Ok((total, index))
    }
    /// Appends `index` at the first multiple of [`ALIGNMENT`] from `data_end` and records
    /// where it lies.
    fn write_index(
        &mut self,
        out: &mut BufWriter<File>,
        index: &TileIndex,
        data_end: u64,
        path: &Path,
    ) -> Result<()> {
        let offset = data_end.next_multiple_of(ALIGNMENT as u64);
        let data = index.encode();
        let file = out.get_mut();
        file.seek(SeekFrom::Start(data_end))
            .and_then(|_| file.write_all(&vec![0u8; (offset - data_end) as usize]))
            .and_then(|_| file.write_all(&data))
            .map_err(|e| Error::io(path, e))?;
        self.section.data_offset = offset;
        self.section.data_bytes = Some(data.len() as u64);
        self.section.data_crc32 = Some(crc32fast::hash(&data));
        Ok(())
    }
}

impl Spill {
    /// Creates the temporary file of the records bound for `path` beside it, and moves there
    /// the `written` bytes of records written so far at the data of `out`.
    fn create(path: &Path, out: &mut BufWriter<File>, written: u64) -> Result<Spill> {
        let mut name = path.as_os_str().to_owned();
        name.push(".unsorted");
        let spill_path = PathBuf::from(name);
        let file = File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&spill_path)
            .map_err(|e| Error::io(&spill_path, e))?;
        let mut spill = Spill {
            out: Some(BufWriter::with_capacity(1 << 20, file)),
            path: spill_path,
        };
        out.flush().map_err(|e| Error::io(path, e))?;
        let file = out.get_mut();
        let end = file.stream_position().map_err(|e| Error::io(path, e))?;
        let mut records = File::open(path).map_err(|e| Error::io(path, e))?;
        records
            .seek(SeekFrom::Start(end - written))
            .map_err(|e| Error::io(path, e))?;
        let into = spill.out.as_mut().expect("just opened");
        let copied = std::io::copy(&mut records.take(written), into)
            .map_err(|e| Error::io(&spill.path, e))?;
        if copied != written {
            return Err(Error::format(path, "the records written so far are short"));
        }
        Ok(spill)
    }

    /// Copies the records of `grid`'s tiles (`counts` of each) into `out` at the data of
    /// `section`, tile by tile, each tile's in the order they came; returns each tile's
    /// CRC-32 state.
    fn sort_into(
        &mut self,
        out: &mut BufWriter<File>,
        section: &SamplesSection,
        grid: &TileGrid,
        counts: &[u64],
        path: &Path,
    ) -> Result<Vec<crc32fast::Hasher>> {
        let stride = section.record_bytes as usize;
        let tiles = grid.count();
        let mut spill = self.out.take().expect("the spill is sorted once");
        spill.flush().map_err(|e| Error::io(&self.path, e))?;
        let mut spill = spill
            .into_inner()
            .map_err(|e| Error::io(&self.path, e.into_error()))?;
        spill
            .seek(SeekFrom::Start(0))
            .map_err(|e| Error::io(&self.path, e))?;
        out.flush().map_err(|e| Error::io(path, e))?;
        let file = out.get_mut();
        let mut cursors = Vec::with_capacity(tiles);
        let mut at = section.data_offset;
        for count in counts {
            cursors.push(at);
            at += count * stride as u64;
        }
        let capacity = (SORT_BUFFER_BYTES / tiles.max(1)).clamp(stride, 1 << 20) / stride * stride;
        let mut buffers: Vec<Vec<u8>> = vec![Vec::new(); tiles];
        let mut crcs = vec![crc32fast::Hasher::new(); tiles];
        let mut flush = |tile: usize, buffer: &mut Vec<u8>, cursors: &mut [u64]| {
            crcs[tile].update(buffer);
            file.seek(SeekFrom::Start(cursors[tile]))
                .and_then(|_| file.write_all(buffer))
                .map_err(|e| Error::io(path, e))?;
            cursors[tile] += buffer.len() as u64;
            buffer.clear();
            Ok::<(), Error>(())
        };
        let mut left = counts.iter().sum::<u64>() as usize * stride;
        let mut chunk = vec![0u8; left.min((8 << 20) / stride * stride)];
        while left > 0 {
            let n = left.min(chunk.len());
            spill
                .read_exact(&mut chunk[..n])
                .map_err(|e| Error::io(&self.path, e))?;
            left -= n;
            for record in chunk[..n].chunks_exact(stride) {
                let tile = tile_index::tile_of_record(grid, record)
                    .expect("the records were validated when pushed");
                let buffer = &mut buffers[tile];
                buffer.extend_from_slice(record);
                if buffer.len() >= capacity {
                    flush(tile, buffer, &mut cursors)?;
                }
            }
        }
        for (tile, buffer) in buffers.iter_mut().enumerate() {
            if !buffer.is_empty() {
                flush(tile, buffer, &mut cursors)?;
            }
        }
        Ok(crcs)
    }
}

/// Appends the record of `s` and its extra values to `out`.
fn encode_record(s: &Sample, extra: &[f32], out: &mut Vec<u8>) {
    let core = [s.x, s.y, s.u, s.v, s.t, s.w]
        .into_iter()
        .chain(s.radiance)
        .chain(s.motion)
        .chain([s.dwdx, s.dwdy]);
    for value in core.chain(extra.iter().copied()) {
        out.extend_from_slice(&value.to_le_bytes());
    }
}

/// The fixed prefix for a JSON header.
fn prefix(header: &[u8]) -> [u8; PREFIX_BYTES] {
    let mut prefix = [0u8; PREFIX_BYTES];
    prefix[..8].copy_from_slice(&MAGIC);
    prefix[8..12].copy_from_slice(&VERSION.to_le_bytes());
    prefix[12..16].copy_from_slice(&(header.len() as u32).to_le_bytes());
    prefix[16..20].copy_from_slice(&crc32fast::hash(header).to_le_bytes());
    prefix
}

/// Refuses a buffer whose optional channels do not hold one entry per sample.
fn check_channel_lengths(buffer: &SampleBuffer) -> Result<()> {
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
    Ok(())
}

/// Writes `buffer` to `path` as a `.tlfr` file, with all its channels and camera fields,
/// its samples in their order.
pub fn write(buffer: &SampleBuffer, path: &Path) -> Result<()> {
    write_through(buffer, path, None)
}

/// Writes `buffer` to `path` as a `.tlfr` file with a spatial index of `tile_size`-pixel
/// tiles ([`NativeWriter::create_indexed`]): the samples stored tile by tile, each tile's in
/// their order in `buffer`.
pub fn write_indexed(buffer: &SampleBuffer, path: &Path, tile_size: u32) -> Result<()> {
    write_through(buffer, path, Some(tile_size))
}

fn write_through(buffer: &SampleBuffer, path: &Path, tile_size: Option<u32>) -> Result<()> {
    check_channel_lengths(buffer)?;
    buffer
        .check_size()
        .map_err(|m| Error::format(path, format!("cannot write {m}")))?;
    let channels: Vec<(&str, u32)> = buffer
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c.components))
        .collect();
    let (width, height, camera) = (buffer.width, buffer.height, &buffer.camera);
    let mut writer = match tile_size {
        Some(tile) => NativeWriter::create_indexed(path, width, height, camera, &channels, tile)?,
        None => NativeWriter::create(path, width, height, camera, &channels)?,
    };
    let mut extra = Vec::with_capacity(writer.extra_values);
    for (index, sample) in buffer.samples.iter().enumerate() {
        extra.clear();
        for channel in &buffer.channels {
            extra.extend_from_slice(channel.get(index));
        }
        writer.push(sample, &extra)?;
    }
    writer.finish()
}

/// `buffer` with its samples (and their channel values) in the order a file with a spatial
/// index of `tile_size`-pixel tiles stores them: tile by tile, row-major, each tile's in
/// their order in `buffer`; samples outside the image last.
pub fn sorted_by_tile(buffer: &SampleBuffer, tile_size: u32) -> Result<SampleBuffer> {
    let grid = TileGrid::new(buffer.width, buffer.height, tile_size).map_err(Error::Invalid)?;
    let mut order: Vec<usize> = (0..buffer.len()).collect();
    order.sort_by_key(|&i| {
        let s = &buffer.samples[i];
        grid.tile_of(s.x, s.y).unwrap_or(usize::MAX)
    });
    let mut sorted = SampleBuffer::new(buffer.width, buffer.height, buffer.camera.clone());
    sorted.samples = order.iter().map(|&i| buffer.samples[i]).collect();
    sorted.channels = buffer
        .channels
        .iter()
        .map(|c| Channel {
            name: c.name.clone(),
            components: c.components,
            data: order.iter().flat_map(|&i| c.get(i)).copied().collect(),
        })
        .collect();
    Ok(sorted)
}

/// The core fields of one record.
fn decode_record(r: &[u8]) -> Sample {
    let f = |i| records::f32_at(r, i);
    Sample {
        x: f(0),
        y: f(1),
        u: f(2),
        v: f(3),
        t: f(4),
        w: f(5),
        radiance: [f(6), f(7), f(8)],
        motion: [f(9), f(10), f(11)],
        dwdx: f(12),
        dwdy: f(13),
    }
}

/// Reads the prefix and JSON header of `file`, checking magic, version, length and checksum.
fn read_header(path: &Path, file: &mut File, file_len: u64) -> Result<(usize, FileHeader)> {
    let fail = |m: String| Error::format(path, m);
    if file_len < PREFIX_BYTES as u64 {
        return Err(fail(format!(
            "too short to be a .tlfr file ({file_len} bytes)"
        )));
    }
    let mut prefix = [0u8; PREFIX_BYTES];
    file.read_exact(&mut prefix)
        .map_err(|e| Error::io(path, e))?;
    if prefix[..8] != MAGIC {
        return Err(fail("not a .tlfr file (wrong magic bytes)".into()));
    }
    let word =
        |i: usize| u32::from_le_bytes([prefix[i], prefix[i + 1], prefix[i + 2], prefix[i + 3]]);
    let (version, header_len, header_crc) = (word(8), word(12), word(16));
    if version != VERSION {
        return Err(fail(format!(
            "unsupported .tlfr version {version} (this reader knows version {VERSION})"
        )));
    }
    if header_len == 0 || header_len > MAX_HEADER_BYTES {
        return Err(fail(format!(
            "header length {header_len} is outside [1, {MAX_HEADER_BYTES}]"
        )));
    }
    if PREFIX_BYTES as u64 + header_len as u64 > file_len {
        return Err(fail(format!(
            "file is truncated inside its {header_len}-byte header ({file_len} bytes)"
        )));
    }
    let mut header = vec![0u8; header_len as usize];
    file.read_exact(&mut header)
        .map_err(|e| Error::io(path, e))?;
    let computed = crc32fast::hash(&header);
    if computed != header_crc {
        return Err(fail(format!(
            "header checksum mismatch (stored {header_crc:08x}, computed {computed:08x}): \
             the header is corrupt"
        )));
    }
    let parsed: FileHeader =
        serde_json::from_slice(&header).map_err(|e| fail(format!("malformed JSON header: {e}")))?;
    Ok((PREFIX_BYTES + header_len as usize, parsed))
}

/// Checks that sections have unique names, lie after the header without overlapping, and
/// end exactly at the end of the file.
fn check_extents(
    path: &Path,
    sections: &[serde_json::Value],
    header_end: u64,
    file_len: u64,
) -> Result<()> {
    let fail = |m: String| Error::format(path, m);
    if sections.len() > MAX_SECTIONS {
        return Err(fail(format!(
            "the header lists {} sections, more than the {MAX_SECTIONS} supported",
            sections.len()
        )));
    }
    let mut extents = Vec::with_capacity(sections.len());
    let mut names = HashSet::with_capacity(sections.len());
    for value in sections {
        let extent: Extent = serde_json::from_value(value.clone())
            .map_err(|e| fail(format!("malformed section in the header: {e}")))?;
        let bytes = extent.data_bytes.ok_or_else(|| {
            fail(format!(
                "incomplete file: section `{}` has no data length (its writer never finished)",
                extent.name
            ))
        })?;
        let end = extent.data_offset.checked_add(bytes).ok_or_else(|| {
            fail(format!(
                "section `{}` has an absurd data length",
                extent.name
            ))
        })?;
        if !names.insert(extent.name.clone()) {
            return Err(fail(format!("duplicate section `{}`", extent.name)));
        }
        extents.push((extent.data_offset, end, extent.name));
    }
    extents.sort();
    for (i, (start, end, name)) in extents.iter().enumerate() {
        let previous_end = if i == 0 { header_end } else { extents[i - 1].1 };
        if *start < previous_end {
            return Err(fail(format!(
                "section `{name}` starts at byte {start}, inside the header or another section"
            )));
        }
        if *end > file_len {
            return Err(fail(format!(
                "file is truncated: section `{name}` needs bytes up to {end} but the file \
                 holds {file_len} bytes"
            )));
        }
    }
    let data_end = extents.last().map_or(header_end, |e| e.1);
    if data_end != file_len {
        return Err(fail(format!(
            "file is oversized: its sections end at byte {data_end} but the file holds \
             {file_len} bytes"
        )));
    }
    Ok(())
}

/// The header entry of the section called `name`, if any.
fn find_section<'h>(header: &'h FileHeader, name: &str) -> Option<&'h serde_json::Value> {
    header
        .sections
        .iter()
        .find(|s| s.get("name").and_then(|n| n.as_str()) == Some(name))
}

/// Finds and checks the camera samples section.
fn camera_section(path: &Path, header: &FileHeader) -> Result<SamplesSection> {
    let value = find_section(header, CAMERA_SECTION).ok_or_else(|| {
        Error::format(path, format!("no `{CAMERA_SECTION}` section in the header"))
    })?;
    samples_section(path, value, CAMERA_SECTION)
}

/// Parses and checks the samples section `value`, called `name`.
fn samples_section(path: &Path, value: &serde_json::Value, name: &str) -> Result<SamplesSection> {
    let fail = |m: String| Error::format(path, m);
    let section: SamplesSection = serde_json::from_value(value.clone())
        .map_err(|e| fail(format!("malformed `{name}` section: {e}")))?;
    if section.kind != SAMPLES_KIND {
        return Err(fail(format!(
            "section `{name}` has kind `{}`, expected `{SAMPLES_KIND}`",
            section.kind
        )));
    }
    let channels: Vec<(&str, u32)> = section
        .fields
        .get(CORE_FIELDS.len()..)
        .map_or_else(Vec::new, |_| section.channels().collect());
    check_layout(section.width, section.height, &channels).map_err(&fail)?;
    check_display_window(section.width, section.height, &section.camera).map_err(&fail)?;
    let expected = SamplesSection::new(section.width, section.height, &section.camera, &channels);
    if section.fields != expected.fields || section.record_bytes != expected.record_bytes {
        return Err(fail(format!(
            "section `{name}` has an unexpected record layout: the fields must be \
             the core fields x, y, u, v, t, w, radiance[3], motion[3], dwdx, dwdy followed by \
             f32 extra channels, packed in order, {} bytes per record",
            expected.record_bytes
        )));
    }
    let count = section.sample_count.ok_or_else(|| {
        fail("incomplete file: the sample count is missing (its writer never finished)".into())
    })?;
    if section.data_crc32.is_none() {
        return Err(fail("incomplete file: the data checksum is missing".into()));
    }
    let bytes = count.checked_mul(section.record_bytes);
    if bytes.is_none() || bytes != section.data_bytes {
        return Err(fail(format!(
            "header claims {count} samples of {} bytes but a data length of {} bytes",
            section.record_bytes,
            section.data_bytes.unwrap_or(0)
        )));
    }
    // Checked against the samples the file holds: the image's per-pixel data must not be
    // out of all proportion to them.
    check_image_size(section.width, section.height, count)
        .map_err(|m| fail(format!("header claims {m}")))?;
    Ok(section)
}

/// A `.tlfr` file opened for reading: its checked camera section, its checked index when it
/// has one, and the mapped file.
struct Opened {
    section: SamplesSection,
    index: Option<TileIndex>,
    map: Mmap,
}

/// Opens `path` and checks its prefix, header, section extents, camera section and index.
fn open(path: &Path) -> Result<Opened> {
    let mut file = files::open_input(path)?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let (header_end, header) = read_header(path, &mut file, file_len)?;
    check_extents(path, &header.sections, header_end as u64, file_len)?;
    let section = camera_section(path, &header)?;
    // SAFETY: the file is only read and its size was checked against the header; truncating
    // it while it is mapped would be outside interference, as with any mapped reader.
    let map = unsafe { Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
    let index = match find_section(&header, INDEX_SECTION) {
        None => None,
        Some(value) => {
            let entry: IndexSection = serde_json::from_value(value.clone()).map_err(|e| {
                Error::format(path, format!("malformed `{INDEX_SECTION}` section: {e}"))
            })?;
            // The extents were checked against the file's length.
            let start = entry.data_offset as usize;
            let data = &map[start..start + entry.data_bytes.unwrap_or(0) as usize];
            let image = (
                section.width,
                section.height,
                section.sample_count.unwrap_or(0),
            );
            Some(TileIndex::decode(path, &entry, data, image)?)
        }
    };
    Ok(Opened {
        section,
        index,
        map,
    })
}

/// Reads and validates the `.tlfr` file at `path` (with a spatial index, the index too: every
/// sample must lie in the tile the index stores it in).
pub fn read(path: &Path) -> Result<SampleBuffer> {
    let opened = open(path)?;
    let buffer = decode_section(path, &opened.map, opened.section)?;
    if let Some(index) = &opened.index {
        for tile in 0..index.grid.count() {
            let range = index.samples_of(tile);
            let samples = &buffer.samples[range.start as usize..range.end as usize];
            let positions = samples.iter().map(|s| (s.x, s.y));
            tile_index::check_tile_members(path, &index.grid, tile, range.start, positions)?;
        }
    }
    Ok(buffer)
}

/// The spatial index of the `.tlfr` file at `path`, `None` for a file without one (written
/// by [`write`] or an older writer), after the checks [`read_region`] makes.
pub fn read_index(path: &Path) -> Result<Option<TileIndex>> {
    Ok(open(path)?.index)
}

/// What the header of a `.tlfr` file says of its camera samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The camera, display window included.
    pub camera: Camera,
    /// Number of camera samples.
    pub sample_count: u64,
    /// Bytes per sample record.
    pub record_bytes: u64,
    /// The spatial index's tiles, when the file has one.
    pub index: Option<TileGrid>,
}

/// The camera samples of the `.tlfr` file at `path` as its header describes them, after the
/// checks every read makes of the header and the index.
pub fn summary(path: &Path) -> Result<Summary> {
    let opened = open(path)?;
    let s = opened.section;
    Ok(Summary {
        width: s.width,
        height: s.height,
        camera: s.camera,
        sample_count: s.sample_count.unwrap_or(0),
        record_bytes: s.record_bytes,
        index: opened.index.map(|index| index.grid),
    })
}

/// Decodes and validates the camera samples of the `.tlfr` file at `path` a batch at a time,
/// in the file's order, handing each batch to `each`: one pass over a file of any size in
/// bounded memory. The data checksum is compared once every batch has been seen.
pub fn for_each_batch(path: &Path, mut each: impl FnMut(&[Sample]) -> Result<()>) -> Result<()> {
    decode_in_batches(path, &open(path)?, |decoded| each(&decoded.samples))
}

/// Decodes and validates every camera sample of `opened` in batches of [`REGION_CHUNK`], in
/// the file's order, handing each batch to `each`; the data checksum is compared once every
/// batch has been seen.
fn decode_in_batches(
    path: &Path,
    opened: &Opened,
    mut each: impl FnMut(records::Decoded) -> Result<()>,
) -> Result<()> {
    let section = &opened.section;
    let count = section.sample_count.unwrap_or(0);
    let mut crc = crc32fast::Hasher::new();
    for start in (0..count).step_by(REGION_CHUNK as usize) {
        let range = start..(start + REGION_CHUNK).min(count);
        let bytes = (range.end - range.start) * section.record_bytes;
        let decoded = decode_range(path, &opened.map, section, range.clone())?;
        release_pages(&opened.map, section, range);
        first_invalid(path, &decoded)?;
        crc.combine(&crc32fast::Hasher::new_with_initial_len(
            decoded.crc32,
            bytes,
        ));
        each(decoded)?;
    }
    check_data_crc(path, section, crc.finalize())
}

/// Hands the mapped pages of the records `range` (decoded, so no longer needed) back to the
/// system: one pass over a file larger than memory keeps only a batch of it resident.
fn release_pages(map: &Mmap, section: &SamplesSection, range: std::ops::Range<u64>) {
    let offset = section.data_offset + range.start * section.record_bytes;
    let len = (range.end - range.start) * section.record_bytes;
    #[cfg(unix)]
    // SAFETY: the map is a read-only mapping of a file, and nothing borrows the range: its
    // records were decoded into owned memory. Dropping its pages only makes a later access
    // read them from the file again. The advice is a hint; its failure changes nothing.
    unsafe {
        let _ = map.unchecked_advise_range(
            memmap2::UncheckedAdvice::DontNeed,
            offset as usize,
            len as usize,
        );
    }
    #[cfg(not(unix))]
    let _ = (map, offset, len);
}

/// Records decoded at once when a region is read from a file without an index.
const REGION_CHUNK: u64 = 1 << 20;

/// Reads the samples of the pixels of `tile` and of a band `guard` pixels wide around it
/// (within the image) from the `.tlfr` file at `path`: the whole image's size and camera,
/// with `tile` as the display window, the samples in the file's order.
///
/// With a spatial index only the index's tiles that hold pixels of the region are read and
/// checked (their checksums, samples and tiles); without one the whole file is read and
/// checked, a chunk at a time, keeping the region's samples.
pub fn read_region(path: &Path, tile: PixelWindow, guard: u32) -> Result<SampleBuffer> {
    let opened = open(path)?;
    let (width, height) = (opened.section.width, opened.section.height);
    check_inside(path, tile, width, height)?;
    read_opened_region(path, &opened, tile, grown(tile, guard, width, height))
}

/// Reads the samples of the pixels of `region` from the `.tlfr` file at `path`, as
/// [`read_region`] does, with `tile` (inside `region`) as the display window.
pub fn read_samples_in(
    path: &Path,
    tile: PixelWindow,
    region: PixelWindow,
) -> Result<SampleBuffer> {
    let opened = open(path)?;
    let (width, height) = (opened.section.width, opened.section.height);
    check_inside(path, tile, width, height)?;
    check_inside(path, region, width, height)?;
    read_opened_region(path, &opened, tile, region)
}

/// The samples of `region` of the opened file, with `tile` as the display window.
fn read_opened_region(
    path: &Path,
    opened: &Opened,
    tile: PixelWindow,
    region: PixelWindow,
) -> Result<SampleBuffer> {
    let section = &opened.section;
    let (width, height) = (section.width, section.height);
    let mut part = SampleBuffer::new(width, height, section.camera.clone());
    part.camera.display_window = Some(tile);
    part.channels = section
        .channels()
        .map(|(name, components)| Channel {
            name: name.to_string(),
            components,
            data: Vec::new(),
        })
        .collect();
    match &opened.index {
        Some(index) => {
            for t in index.grid.tiles_in(region) {
                let range = index.samples_of(t);
                let decoded = decode_range(path, &opened.map, section, range.clone())?;
                if decoded.crc32 != index.crcs[t] {
                    return Err(Error::format(
                        path,
                        format!(
                            "checksum mismatch in tile {t} of the index (stored {:08x}, \
                             computed {:08x}): the sample data is corrupt",
                            index.crcs[t], decoded.crc32
                        ),
                    ));
                }
                first_invalid(path, &decoded)?;
                let positions = decoded.samples.iter().map(|s| (s.x, s.y));
                tile_index::check_tile_members(path, &index.grid, t, range.start, positions)?;
                keep_inside(&mut part, decoded, region);
            }
        }
        None => decode_in_batches(path, opened, |decoded| {
            keep_inside(&mut part, decoded, region);
            Ok(())
        })?,
    }
    Ok(part)
}

/// Refuses a `region` that is not inside the `width` x `height` image of the file at `path`.
fn check_inside(path: &Path, region: PixelWindow, width: u32, height: u32) -> Result<()> {
    if region.fits(width, height) {
        return Ok(());
    }
    Err(Error::format(
        path,
        format!(
            "region {}x{} at ({}, {}) is not inside the {width}x{height} image",
            region.width, region.height, region.x, region.y
        ),
    ))
}

/// `tile` grown by `guard` pixels on every side, within a `width` x `height` image.
fn grown(tile: PixelWindow, guard: u32, width: u32, height: u32) -> PixelWindow {
    let (x, y) = (tile.x.saturating_sub(guard), tile.y.saturating_sub(guard));
    let end_x = (tile.x + tile.width).saturating_add(guard).min(width);
    let end_y = (tile.y + tile.height).saturating_add(guard).min(height);
    PixelWindow {
        x,
        y,
        width: end_x - x,
        height: end_y - y,
    }
}

/// Appends the decoded samples whose pixel lies in `region`, with their channel values, to
/// `part`.
fn keep_inside(part: &mut SampleBuffer, decoded: records::Decoded, region: PixelWindow) {
    let inside = |s: &Sample| {
        s.pixel_in(part.width, part.height).is_some_and(|(px, py)| {
            px >= region.x
                && py >= region.y
                && px < region.x + region.width
                && py < region.y + region.height
        })
    };
    let kept: Vec<usize> = (0..decoded.samples.len())
        .filter(|&i| inside(&decoded.samples[i]))
        .collect();
    part.samples
        .extend(kept.iter().map(|&i| decoded.samples[i]));
    for (channel, values) in part.channels.iter_mut().zip(&decoded.extras) {
        let n = channel.components as usize;
        for &i in &kept {
            channel.data.extend_from_slice(&values[i * n..(i + 1) * n]);
        }
    }
}

/// The extra channels of `section`'s records, as the record decoder reads them.
fn extra_fields(section: &SamplesSection) -> Vec<ExtraField> {
    section
        .channels()
        .scan(CORE_BYTES / 4, |offset, (name, components)| {
            let field = ExtraField {
                float_offset: *offset,
                components: components as usize,
                field: "extra channel",
                label: Some(name.to_string()),
            };
            *offset += components as usize;
            Some(field)
        })
        .collect()
}

/// Decodes and validates the records `range` (sample indices) of `section` from the mapped
/// file; the error for an invalid sample gives its index in the section.
fn decode_range(
    path: &Path,
    map: &Mmap,
    section: &SamplesSection,
    range: std::ops::Range<u64>,
) -> Result<records::Decoded> {
    let too_many = || Error::format(path, format!("sample range {range:?} is too large"));
    let count = usize::try_from(range.end - range.start).map_err(|_| too_many())?;
    let offset = range
        .start
        .checked_mul(section.record_bytes)
        .and_then(|bytes| bytes.checked_add(section.data_offset))
        .and_then(|offset| usize::try_from(offset).ok())
        .ok_or_else(too_many)?;
    let extras = extra_fields(section);
    let layout = RecordLayout {
        stride: section.record_bytes as usize,
        core: decode_record,
        extras: &extras,
        checksum: true,
    };
    let data = MappedData { map, offset, count };
    let mut decoded = records::decode(&data, &layout, section.width, section.height);
    if let Some((index, _, _)) = &mut decoded.first_invalid {
        *index += range.start;
    }
    Ok(decoded)
}

/// Refuses data whose CRC-32 `computed` is not the one `section` records.
fn check_data_crc(path: &Path, section: &SamplesSection, computed: u32) -> Result<()> {
    let stored = section.data_crc32.unwrap_or(0);
    if computed != stored {
        return Err(Error::format(
            path,
            format!(
                "data checksum mismatch (stored {stored:08x}, computed {computed:08x}): the \
                 sample data is corrupt"
            ),
        ));
    }
    Ok(())
}

/// The error for the first invalid sample of `decoded`, if any.
fn first_invalid(path: &Path, decoded: &records::Decoded) -> Result<()> {
    match &decoded.first_invalid {
        Some((index, field, problem)) => Err(Error::Sample {
            path: path.to_path_buf(),
            index: *index,
            field,
            problem: problem.clone(),
        }),
        None => Ok(()),
    }
}

/// Decodes and validates the records of `section` from the mapped file.
fn decode_section(path: &Path, map: &Mmap, section: SamplesSection) -> Result<SampleBuffer> {
    let count = section.sample_count.unwrap_or(0);
    usize::try_from(count)
        .map_err(|_| Error::format(path, format!("header claims {count} samples, too many")))?;
    let decoded = decode_range(path, map, &section, 0..count)?;
    check_data_crc(path, &section, decoded.crc32)?;
    first_invalid(path, &decoded)?;
    let channels = section
        .channels()
        .zip(decoded.extras)
        .map(|((name, components), data)| Channel {
            name: name.to_string(),
            components,
            data,
        })
        .collect();
    Ok(SampleBuffer {
        width: section.width,
        height: section.height,
        camera: section.camera,
        samples: decoded.samples,
        channels,
    })
}

/// The section holding the light-space samples: a samples section plus the light's projection.
#[derive(Serialize, Deserialize)]
struct ShadowSection {
    #[serde(flatten)]
    samples: SamplesSection,
    light_projection: LightProjection,
}

/// A complete samples section for `buffer`, named `name`, its data at `data_offset`.
fn full_section(
    name: &str,
    buffer: &SampleBuffer,
    data: &[u8],
    data_offset: u64,
) -> SamplesSection {
    let channels: Vec<(&str, u32)> = buffer
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c.components))
        .collect();
    let mut section = SamplesSection::new(buffer.width, buffer.height, &buffer.camera, &channels);
    section.name = name.into();
    section.sample_count = Some(buffer.len() as u64);
    section.data_offset = data_offset;
    section.data_bytes = Some(data.len() as u64);
    section.data_crc32 = Some(crc32fast::hash(data));
    section
}

/// The records of `buffer`, each sample and channel checked first.
fn encode_buffer(buffer: &SampleBuffer, path: &Path) -> Result<Vec<u8>> {
    let channels: Vec<(&str, u32)> = buffer
        .channels
        .iter()
        .map(|c| (c.name.as_str(), c.components))
        .collect();
    check_layout(buffer.width, buffer.height, &channels)
        .and_then(|_| check_display_window(buffer.width, buffer.height, &buffer.camera))
        .and_then(|_| buffer.check_size().map_err(|m| format!("cannot write {m}")))
        .map_err(|m| Error::format(path, m))?;
    check_channel_lengths(buffer)?;
    let mut out = Vec::with_capacity(buffer.len() * (CORE_BYTES + 4 * channels.len()));
    let mut extra = Vec::new();
    for (index, sample) in buffer.samples.iter().enumerate() {
        extra.clear();
        for channel in &buffer.channels {
            extra.extend_from_slice(channel.get(index));
        }
        let invalid = validate_sample(sample, buffer.width, buffer.height).or_else(|| {
            extra
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| ("extra channel", format!("value {i} is not finite")))
        });
        if let Some((field, problem)) = invalid {
            return Err(Error::Sample {
                path: path.to_path_buf(),
                index: index as u64,
                field,
                problem,
            });
        }
        encode_record(sample, &extra, &mut out);
    }
    Ok(out)
}

/// Writes `buffer` to `path` as a `.tlfr` file with, when given, the shadow light field of
/// its area light as a second section named [`SHADOW_SECTION`] (readers that know only the
/// camera section ignore it).
pub fn write_with_shadow(
    buffer: &SampleBuffer,
    shadow: Option<&ShadowBuffer>,
    path: &Path,
) -> Result<()> {
    let Some(shadow) = shadow else {
        return write(buffer, path);
    };
    shadow.validate()?;
    let camera_data = encode_buffer(buffer, path)?;
    let shadow_data = encode_buffer(&shadow.samples, path)?;
    let header_for = |header_len: usize| -> Result<Vec<u8>> {
        let camera_offset = (PREFIX_BYTES + header_len) as u64;
        let shadow_offset = (camera_offset + camera_data.len() as u64).next_multiple_of(64);
        let sections = serde_json::json!({
            "sections": [
                full_section(CAMERA_SECTION, buffer, &camera_data, camera_offset),
                ShadowSection {
                    samples: full_section(SHADOW_SECTION, &shadow.samples, &shadow_data, shadow_offset),
                    light_projection: shadow.projection,
                },
            ]
        });
        serde_json::to_vec(&sections)
            .map_err(|e| Error::Invalid(format!("cannot encode the .tlfr header: {e}")))
    };
    // The offsets depend on the header's length: grow the reserved room until it fits.
    let mut header_len = ALIGNMENT - PREFIX_BYTES;
    let header = loop {
        let mut bytes = header_for(header_len)?;
        if bytes.len() < header_len {
            bytes.resize(header_len - 1, b' ');
            bytes.push(b'\n');
            break bytes;
        }
        header_len = (PREFIX_BYTES + bytes.len() + 1).next_multiple_of(ALIGNMENT) - PREFIX_BYTES;
    };
    let camera_end = PREFIX_BYTES + header.len() + camera_data.len();
    let padding = vec![0u8; camera_end.next_multiple_of(64) - camera_end];
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    [
        &prefix(&header)[..],
        &header,
        &camera_data,
        &padding,
        &shadow_data,
    ]
    .iter()
    .try_for_each(|part| out.write_all(part))
    .and_then(|()| out.flush())
    .map_err(|e| Error::io(path, e))
}

/// Reads and validates the `.tlfr` file at `path`, with its shadow light field when it has
/// a [`SHADOW_SECTION`] section.
pub fn read_with_shadow(path: &Path) -> Result<(SampleBuffer, Option<ShadowBuffer>)> {
    let buffer = read(path)?;
    let mut file = files::open_input(path)?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let (_, header) = read_header(path, &mut file, file_len)?;
    let Some(value) = find_section(&header, SHADOW_SECTION) else {
        return Ok((buffer, None));
    };
    let section = samples_section(path, value, SHADOW_SECTION)?;
    let projection: LightProjection = value
        .get("light_projection")
        .cloned()
        .map(serde_json::from_value)
        .transpose()
        .map_err(|e| Error::format(path, format!("malformed light projection: {e}")))?
        .ok_or_else(|| {
            Error::format(
                path,
                "section `shadow` has no `light_projection`".to_string(),
            )
        })?;
    // SAFETY: as in `read`.
    let map = unsafe { Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
    let samples = decode_section(path, &map, section)?;
    let shadow = ShadowBuffer {
        projection,
        samples,
    };
    shadow
        .validate()
        .map_err(|e| Error::format(path, e.to_string()))?;
    Ok((buffer, Some(shadow)))
}

/// Names of the sections of the `.tlfr` file at `path`, in header order.
pub fn section_names(path: &Path) -> Result<Vec<String>> {
    let mut file = files::open_input(path)?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let (_, header) = read_header(path, &mut file, file_len)?;
    Ok(header
        .sections
        .iter()
        .filter_map(|s| s.get("name").and_then(|n| n.as_str()).map(String::from))
        .collect())
}
