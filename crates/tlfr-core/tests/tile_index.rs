//! The spatial index of the native format: samples stored tile by tile, regions read through
//! the index, files without an index still read, and corrupt indexes refused.

use std::path::Path;
use tlfr_core::format::{native, tile_index};
use tlfr_core::{Camera, Channel, PixelWindow, Sample, SampleBuffer};

/// A buffer of `width` x `height` pixels holding 0 to 3 samples per pixel, visited in a
/// scrambled order, with a three-component channel that tells the samples apart.
fn scrambled_buffer(width: u32, height: u32) -> SampleBuffer {
    let mut buffer = SampleBuffer::new(width, height, Camera::default());
    let mut values = Vec::new();
    let pixels = width * height;
    for i in 0..3 * pixels {
        let pixel = (i * 7919) % pixels;
        let (px, py) = (pixel % width, pixel / width);
        for k in 0..(i % 4) {
            let f = (i * 4 + k) as f32;
            buffer.samples.push(Sample {
                x: px as f32 + 0.25 + 0.1 * k as f32,
                y: py as f32 + 0.5,
                u: 0.0,
                v: 0.0,
                t: 0.5,
                w: 1.0 + f,
                radiance: [f, 0.0, 1.0],
                motion: [0.0; 3],
                dwdx: 0.0,
                dwdy: 0.0,
            });
            values.extend_from_slice(&[f, -f, 2.0]);
        }
    }
    buffer.channels.push(Channel {
        name: "albedo".into(),
        components: 3,
        data: values,
    });
    buffer
}

/// The samples of `buffer` whose pixel lies in `rect`, in order, with their channel values.
fn inside(buffer: &SampleBuffer, rect: PixelWindow) -> (Vec<Sample>, Vec<f32>) {
    let mut samples = Vec::new();
    let mut values = Vec::new();
    for (i, s) in buffer.samples.iter().enumerate() {
        let (px, py) = s.pixel_in(buffer.width, buffer.height).unwrap();
        if px >= rect.x && py >= rect.y && px < rect.x + rect.width && py < rect.y + rect.height {
            samples.push(*s);
            values.extend_from_slice(buffer.channels[0].get(i));
        }
    }
    (samples, values)
}

fn window(x: u32, y: u32, width: u32, height: u32) -> PixelWindow {
    PixelWindow {
        x,
        y,
        width,
        height,
    }
}

#[test]
fn an_indexed_file_stores_tiles_in_order_and_reads_back_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("indexed.tlfr");
    let buffer = scrambled_buffer(37, 21);
    native::write_indexed(&buffer, &path, 8).unwrap();
    assert!(!dir.path().join("indexed.tlfr.unsorted").exists());
    let read = native::read(&path).unwrap();
    assert_eq!(read, native::sorted_by_tile(&buffer, 8).unwrap());
    assert_ne!(
        read.samples, buffer.samples,
        "the scrambled order was sorted"
    );
    let index = native::read_index(&path).unwrap().expect("an index");
    assert_eq!((index.grid.tiles_x, index.grid.tiles_y), (5, 3));
    assert_eq!(*index.starts.last().unwrap(), buffer.len() as u64);
    for tile in 0..index.grid.count() {
        for i in index.samples_of(tile) {
            let s = &read.samples[i as usize];
            assert_eq!(index.grid.tile_of(s.x, s.y), Some(tile));
        }
    }
    assert_eq!(
        native::section_names(&path).unwrap(),
        ["camera", tile_index::INDEX_SECTION]
    );
}

#[test]
fn a_region_holds_exactly_its_pixels_samples_with_or_without_an_index() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scrambled_buffer(37, 21);
    let indexed = dir.path().join("indexed.tlfr");
    let plain = dir.path().join("plain.tlfr");
    native::write_indexed(&buffer, &indexed, 8).unwrap();
    native::write(&buffer, &plain).unwrap();
    assert!(native::read_index(&plain).unwrap().is_none());
    let sorted = native::sorted_by_tile(&buffer, 8).unwrap();
    for (tile, guard) in [
        (window(9, 5, 10, 4), 3),
        (window(0, 0, 37, 21), 0),
        (window(36, 20, 1, 1), 100),
    ] {
        let region = {
            let (x, y) = (tile.x.saturating_sub(guard), tile.y.saturating_sub(guard));
            let end_x = (tile.x + tile.width + guard).min(37);
            let end_y = (tile.y + tile.height + guard).min(21);
            window(x, y, end_x - x, end_y - y)
        };
        let part = native::read_region(&indexed, tile, guard).unwrap();
        assert_eq!((part.width, part.height), (37, 21));
        assert_eq!(part.camera.display_window, Some(tile));
        let (samples, values) = inside(&sorted, region);
        assert!(!samples.is_empty());
        assert_eq!(part.samples, samples);
        assert_eq!(part.channels[0].data, values);
        // The file in the samples' own order gives the same region in that order.
        let part = native::read_region(&plain, tile, guard).unwrap();
        assert_eq!(part.samples, inside(&buffer, region).0);
    }
    let error = native::read_region(&indexed, window(30, 0, 8, 1), 0).unwrap_err();
    assert!(error.to_string().contains("indexed.tlfr"), "{error}");
}

/// Rewrites the JSON header of the file at `path` with `edit`, keeping its length and fixing
/// its checksum.
fn edit_header(path: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let mut bytes = std::fs::read(path).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let range = native::PREFIX_BYTES..native::PREFIX_BYTES + len;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[range.clone()]).unwrap();
    edit(&mut header);
    let mut json = serde_json::to_vec(&header).unwrap();
    assert!(json.len() < len);
    json.resize(len - 1, b' ');
    json.push(b'\n');
    bytes[16..20].copy_from_slice(&crc32fast::hash(&json).to_le_bytes());
    bytes[range].copy_from_slice(&json);
    std::fs::write(path, bytes).unwrap();
}

/// The header entry of the section called `name`.
fn section<'a>(header: &'a mut serde_json::Value, name: &str) -> &'a mut serde_json::Value {
    header["sections"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|s| s["name"] == name)
        .unwrap()
}

#[test]
fn corrupt_indexes_and_tiles_are_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let buffer = scrambled_buffer(20, 12);
    let good = dir.path().join("good.tlfr");
    native::write_indexed(&buffer, &good, 4).unwrap();
    let index = native::read_index(&good).unwrap().unwrap();
    let tile = window(4, 4, 4, 4);

    // A tile's start moved (the index's checksum fixed): samples land in the wrong tile.
    let moved = dir.path().join("moved.tlfr");
    std::fs::copy(&good, &moved).unwrap();
    let mut bytes = std::fs::read(&moved).unwrap();
    let data_offset = {
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let header: serde_json::Value =
            serde_json::from_slice(&bytes[native::PREFIX_BYTES..native::PREFIX_BYTES + len])
                .unwrap();
        let sections = header["sections"].as_array().unwrap();
        sections[1]["data_offset"].as_u64().unwrap() as usize
    };
    let tiles = index.grid.count();
    let start = data_offset + 8 * 6;
    let moved_start = index.starts[6] + 1;
    bytes[start..start + 8].copy_from_slice(&moved_start.to_le_bytes());
    let index_bytes = (tiles + 1) * 8 + tiles * 4;
    let crc = crc32fast::hash(&bytes[data_offset..data_offset + index_bytes]);
    std::fs::write(&moved, &bytes).unwrap();
    edit_header(&moved, |h| {
        section(h, tile_index::INDEX_SECTION)["data_crc32"] = crc.into()
    });
    for error in [
        native::read(&moved).unwrap_err(),
        native::read_region(&moved, tile, 0).unwrap_err(),
    ] {
        let text = error.to_string();
        assert!(
            text.contains("moved.tlfr") && text.contains("index"),
            "{text}"
        );
    }

    // A record of tile 6 corrupted: the region holding it is refused, one that does not
    // read that tile still reads.
    let corrupt = dir.path().join("corrupt.tlfr");
    let mut bytes = std::fs::read(&good).unwrap();
    let camera_offset = {
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        native::PREFIX_BYTES + len
    };
    let record = camera_offset + index.starts[6] as usize * 68;
    bytes[record + 24] ^= 0x40;
    std::fs::write(&corrupt, &bytes).unwrap();
    let error = native::read_region(&corrupt, tile, 0).unwrap_err();
    assert!(
        error.to_string().contains("corrupt.tlfr") && error.to_string().contains("tile 6"),
        "{error}"
    );
    assert!(native::read_region(&corrupt, window(0, 8, 4, 4), 0).is_ok());
    assert!(native::read(&corrupt).is_err());

    // An index whose tile size contradicts its tile counts.
    let sized = dir.path().join("sized.tlfr");
    std::fs::copy(&good, &sized).unwrap();
    edit_header(&sized, |h| {
        section(h, tile_index::INDEX_SECTION)["tile_size"] = 5.into()
    });
    let error = native::read_region(&sized, tile, 0)
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("sized.tlfr") && error.contains("tiles"),
        "{error}"
    );
}

#[test]
fn the_streaming_writer_sorts_any_order_into_tiles() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stream.tlfr");
    let buffer = scrambled_buffer(50, 9);
    let mut writer =
        native::NativeWriter::create_indexed(&path, 50, 9, &buffer.camera, &[("albedo", 3)], 16)
            .unwrap();
    let spill = dir.path().join("stream.tlfr.unsorted");
    assert!(!spill.exists());
    for (i, s) in buffer.samples.iter().enumerate() {
        writer.push(s, buffer.channels[0].get(i)).unwrap();
    }
    // The scrambled order leaves tile order: the records wait beside the output.
    assert!(spill.exists());
    writer.finish().unwrap();
    assert!(!spill.exists());
    let sorted = native::sorted_by_tile(&buffer, 16).unwrap();
    assert_eq!(native::read(&path).unwrap(), sorted);
    // Samples that come tile by tile go straight into place, with the same file.
    let in_order = dir.path().join("in_order.tlfr");
    let mut writer = native::NativeWriter::create_indexed(
        &in_order,
        50,
        9,
        &buffer.camera,
        &[("albedo", 3)],
        16,
    )
    .unwrap();
    for (i, s) in sorted.samples.iter().enumerate() {
        writer.push(s, sorted.channels[0].get(i)).unwrap();
        assert!(!dir.path().join("in_order.tlfr.unsorted").exists());
    }
    writer.finish().unwrap();
    let (direct, spilled) = (
        std::fs::read(&in_order).unwrap(),
        std::fs::read(&path).unwrap(),
    );
    assert!(direct == spilled, "the files differ");
    // A writer dropped unfinished leaves no temporary file, and an incomplete output.
    let dropped = dir.path().join("dropped.tlfr");
    let mut writer =
        native::NativeWriter::create_indexed(&dropped, 4, 4, &Camera::default(), &[], 2).unwrap();
    writer.push(&buffer.samples[0], &[]).unwrap_or(());
    drop(writer);
    assert!(!dir.path().join("dropped.tlfr.unsorted").exists());
    assert!(native::read(&dropped).is_err());
}
