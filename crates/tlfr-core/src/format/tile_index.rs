//! The spatial index of a `.tlfr` file: its camera samples stored tile by tile, and a table of
//! where each tile's samples start, so that the samples of any image region are read without
//! scanning the file.
//!
//! The image is cut into square tiles of `tile_size` pixels, row-major from the top-left
//! corner (the last column and row of tiles may be narrower). The records of the `camera`
//! section are stored tile after tile, each tile's in the order they were written. The index
//! section, `camera_index` of kind `tile_index`, holds `tiles + 1` little-endian u64 sample
//! indices (the first sample of each tile, then the sample count) followed by the CRC-32 of
//! each tile's records as `tiles` u32.

use super::records;
use crate::camera::PixelWindow;
use crate::error::{Error, Result};
use crate::sample::pixel_of;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::Path;

/// The name of the index section of the camera samples.
pub const INDEX_SECTION: &str = "camera_index";

/// The kind of a section holding a tile index.
pub const INDEX_KIND: &str = "tile_index";

/// Pixels per side of the index's tiles when the writer is not told otherwise: a tile of
/// 64 x 64 pixels at 16 spp holds 65,536 samples (4.5 MB), small beside any region read.
pub const DEFAULT_TILE_SIZE: u32 = 64;

/// The largest tile size accepted.
pub const MAX_TILE_SIZE: u32 = 1 << 16;

/// The header entry of an index section.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct IndexSection {
    pub name: String,
    pub kind: String,
    /// The samples section it indexes.
    pub section: String,
    pub tile_size: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub data_offset: u64,
    pub data_bytes: Option<u64>,
    pub data_crc32: Option<u32>,
}

impl IndexSection {
    /// The entry for an index of `grid`, its data still unknown.
    pub fn new(grid: &TileGrid) -> IndexSection {
        IndexSection {
            name: INDEX_SECTION.into(),
            kind: INDEX_KIND.into(),
            section: super::native::CAMERA_SECTION.into(),
            tile_size: grid.tile_size,
            tiles_x: grid.tiles_x,
            tiles_y: grid.tiles_y,
            data_offset: 0,
            data_bytes: None,
            data_crc32: None,
        }
    }
}

/// How an image is cut into tiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileGrid {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Pixels per side of a tile.
    pub tile_size: u32,
    /// Tiles per row.
    pub tiles_x: u32,
    /// Rows of tiles.
    pub tiles_y: u32,
}

impl TileGrid {
    /// The grid of `tile_size`-pixel tiles over a `width` x `height` image; the error is a
    /// message.
    pub fn new(width: u32, height: u32, tile_size: u32) -> std::result::Result<TileGrid, String> {
        if tile_size == 0 || tile_size > MAX_TILE_SIZE {
            return Err(format!(
                "index tile size {tile_size} is outside [1, {MAX_TILE_SIZE}]"
            ));
        }
        Ok(TileGrid {
            width,
            height,
            tile_size,
            tiles_x: width.div_ceil(tile_size),
            tiles_y: height.div_ceil(tile_size),
        })
    }

    /// Number of tiles.
    pub fn count(&self) -> usize {
        self.tiles_x as usize * self.tiles_y as usize
    }

    /// The tile of a sample at `(x, y)`, `None` outside the image.
    #[inline]
    pub fn tile_of(&self, x: f32, y: f32) -> Option<usize> {
        let (px, py) = pixel_of(x, y, self.width, self.height)?;
        let (tx, ty) = (px / self.tile_size, py / self.tile_size);
        Some(ty as usize * self.tiles_x as usize + tx as usize)
    }

    /// The tiles that hold pixels of `rect` (inside the image), row-major.
    pub fn tiles_in(&self, rect: PixelWindow) -> impl Iterator<Item = usize> + '_ {
        let t = self.tile_size;
        let (x0, x1) = (rect.x / t, (rect.x + rect.width).div_ceil(t));
        let (y0, y1) = (rect.y / t, (rect.y + rect.height).div_ceil(t));
        (y0..y1).flat_map(move |ty| {
            (x0..x1).map(move |tx| ty as usize * self.tiles_x as usize + tx as usize)
        })
    }
}

/// A decoded, checked tile index.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TileIndex {
    /// The tiles.
    pub grid: TileGrid,
    /// The first sample of each tile, then the sample count.
    pub starts: Vec<u64>,
    /// The CRC-32 of each tile's records.
    pub crcs: Vec<u32>,
}

impl TileIndex {
    /// The samples of tile `tile`, as a range of sample indices.
    pub fn samples_of(&self, tile: usize) -> Range<u64> {
        self.starts[tile]..self.starts[tile + 1]
    }

    /// Bytes of the index data for `tiles` tiles.
    pub fn data_bytes(tiles: usize) -> u64 {
        (tiles as u64 + 1) * 8 + tiles as u64 * 4
    }

    /// The index data: starts, then checksums.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::data_bytes(self.crcs.len()) as usize);
        for start in &self.starts {
            out.extend_from_slice(&start.to_le_bytes());
        }
        for crc in &self.crcs {
            out.extend_from_slice(&crc.to_le_bytes());
        }
        out
    }

    /// Decodes and checks the index `section` of the `width` x `height` camera samples of
    /// `path` (`count` of them), whose data is `data`.
    pub(super) fn decode(
        path: &Path,
        section: &IndexSection,
        data: &[u8],
        (width, height, count): (u32, u32, u64),
    ) -> Result<TileIndex> {
        let fail = |m: String| Error::format(path, format!("section `{INDEX_SECTION}`: {m}"));
        if section.kind != INDEX_KIND || section.section != super::native::CAMERA_SECTION {
            return Err(fail(format!(
                "expected kind `{INDEX_KIND}` indexing section `{}`",
                super::native::CAMERA_SECTION
            )));
        }
        let grid = TileGrid::new(width, height, section.tile_size).map_err(&fail)?;
        if (grid.tiles_x, grid.tiles_y) != (section.tiles_x, section.tiles_y) {
            return Err(fail(format!(
                "{}x{} tiles recorded, but {}-pixel tiles cut the {width}x{height} image into \
                 {}x{}",
                section.tiles_x, section.tiles_y, grid.tile_size, grid.tiles_x, grid.tiles_y
            )));
        }
        let tiles = grid.count();
        let expected = Self::data_bytes(tiles);
        if data.len() as u64 != expected {
            return Err(fail(format!(
                "{} bytes of data, {tiles} tiles need {expected}",
                data.len()
            )));
        }
        let stored = section.data_crc32.unwrap_or(0);
        let computed = crc32fast::hash(data);
        if section.data_crc32.is_none() || computed != stored {
            return Err(fail(format!(
                "checksum mismatch (stored {stored:08x}, computed {computed:08x}): the index \
                 is corrupt"
            )));
        }
        let word = |i: usize| u64::from_le_bytes(data[8 * i..8 * i + 8].try_into().unwrap());
        let starts: Vec<u64> = (0..=tiles).map(word).collect();
        let crc_at = |i: usize| {
            let at = 8 * (tiles + 1) + 4 * i;
            u32::from_le_bytes(data[at..at + 4].try_into().unwrap())
        };
        let crcs = (0..tiles).map(crc_at).collect();
        if starts[0] != 0 || starts[tiles] != count {
            return Err(fail(format!(
                "the tiles hold samples {} to {}, the section holds {count}",
                starts[0], starts[tiles]
            )));
        }
        if let Some(t) = starts.windows(2).position(|w| w[0] > w[1]) {
            return Err(fail(format!(
                "tile {t} ends at sample {} before it starts at sample {}",
                starts[t + 1],
                starts[t]
            )));
        }
        Ok(TileIndex { grid, starts, crcs })
    }
}

/// Checks that every sample of `samples`, the records of tile `tile` from sample `first` on,
/// lies in that tile; the error names the first that does not.
pub(super) fn check_tile_members(
    path: &Path,
    grid: &TileGrid,
    tile: usize,
    first: u64,
    positions: impl Iterator<Item = (f32, f32)>,
) -> Result<()> {
    for (i, (x, y)) in positions.enumerate() {
        if grid.tile_of(x, y) != Some(tile) {
            return Err(Error::format(
                path,
                format!(
                    "sample {} at ({x}, {y}) is stored in tile {tile} of the index but lies \
                     outside it: the index is corrupt",
                    first + i as u64
                ),
            ));
        }
    }
    Ok(())
}

/// The tile of a native record (whose first two floats are x and y), for the writer's sort;
/// `None` for a record outside the image.
pub(super) fn tile_of_record(grid: &TileGrid, record: &[u8]) -> Option<usize> {
    grid.tile_of(records::f32_at(record, 0), records::f32_at(record, 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_of_a_region_are_those_it_overlaps() {
        let grid = TileGrid::new(100, 70, 32).unwrap();
        assert_eq!((grid.tiles_x, grid.tiles_y), (4, 3));
        let rect = PixelWindow {
            x: 31,
            y: 32,
            width: 2,
            height: 32,
        };
        assert_eq!(grid.tiles_in(rect).collect::<Vec<_>>(), [4, 5]);
        assert_eq!(grid.tiles_in(PixelWindow::full(100, 70)).count(), 12);
        // The far edges belong to the last column and row.
        assert_eq!(grid.tile_of(100.0, 70.0), Some(11));
        assert_eq!(grid.tile_of(100.5, 0.0), None);
        assert!(TileGrid::new(4, 4, 0).is_err());
    }

    #[test]
    fn index_data_round_trips_and_bad_starts_are_refused() {
        let grid = TileGrid::new(4, 4, 2).unwrap();
        let index = TileIndex {
            grid,
            starts: vec![0, 3, 3, 5, 9],
            crcs: vec![1, 2, 3, 4],
        };
        let data = index.encode();
        let mut section = IndexSection::new(&grid);
        section.data_bytes = Some(data.len() as u64);
        section.data_crc32 = Some(crc32fast::hash(&data));
        let path = Path::new("x.tlfr");
        let decoded = TileIndex::decode(path, &section, &data, (4, 4, 9)).unwrap();
        assert_eq!(decoded, index);
        assert_eq!(decoded.samples_of(2), 3..5);
        let error = TileIndex::decode(path, &section, &data, (4, 4, 8)).unwrap_err();
        assert!(error.to_string().contains("x.tlfr"), "{error}");
        let unsorted = TileIndex {
            starts: vec![0, 5, 3, 5, 9],
            ..index
        };
        let data = unsorted.encode();
        section.data_crc32 = Some(crc32fast::hash(&data));
        let error = TileIndex::decode(path, &section, &data, (4, 4, 9)).unwrap_err();
        assert!(error.to_string().contains("tile 1 ends"), "{error}");
    }
}
