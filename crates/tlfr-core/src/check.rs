//! Convention check: tests a buffer's slopes and sample coordinates against its own samples.
//!
//! The most likely fault of a new renderer integration is a sign or scale error in the motion
//! vectors or the circle of confusion, or a flipped y axis: the buffer reads, and the image
//! just comes out wrong. Such errors are visible in the samples themselves. Under the right
//! slopes, every sample moved back to the lens centre at mid-shutter (its *canonical*
//! position) lands where the other samples of its surface point land, whatever lens position
//! and time they were taken at, so samples close together in canonical space agree in
//! colour. Under wrong slopes, samples taken at distant lens positions or times land apart,
//! and their canonical neighbours come from other points of the surface's texture.
//!
//! [`check`] measures that agreement under the buffer's own slopes and under the plausible
//! mistakes undone (motion negated, halved or doubled; CoC negated, halved or doubled; y
//! flipped), searching one field at a time from the given slopes for the reading that fits
//! best, and names a field whose alternative fits clearly better.
//! A field whose effect is too small in the samples (little motion, little defocus) cannot
//! be tested and is reported as such rather than guessed. Lens coordinates and times are
//! checked by their distribution: (u, v) must cover the unit disk, t the whole shutter.

use crate::sample::SampleBuffer;
use crate::sampling::hash_words;
use rayon::prelude::*;

/// The parts of a buffer the check judges, each reported once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// Lens coordinates `u`, `v`: distribution over the unit disk.
    Lens,
    /// Time `t`: distribution over the shutter.
    Time,
    /// Circle-of-confusion coefficients `C0`, `C1`: sign and scale.
    Coc,
    /// Motion vectors `mv_x`, `mv_y`, `mv_w`: sign and scale.
    Motion,
    /// Orientation of the y axis (row 0 at the top), with `v` and `mv_y` following it.
    YAxis,
}

impl Field {
    /// The name used in reports and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Field::Lens => "lens",
            Field::Time => "time",
            Field::Coc => "coc",
            Field::Motion => "motion",
            Field::YAxis => "y",
        }
    }
}

/// The verdict on one field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The samples agree with the field as given, and clearly less with every alternative.
    Consistent,
    /// An alternative fits the samples clearly better: the field is probably wrong.
    Suspect,
    /// The samples cannot tell (too little motion, too little defocus, too few samples).
    NotTestable,
}

impl Status {
    /// The name used in reports and JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Consistent => "consistent",
            Status::Suspect => "suspect",
            Status::NotTestable => "not testable",
        }
    }
}

/// How well one interpretation of a field fits the samples, relative to the field as given.
#[derive(Clone, Debug, PartialEq)]
pub struct Evidence {
    /// The interpretation, e.g. `"negated"`, `"2x too large"`.
    pub alternative: &'static str,
    /// Mean colour disagreement of canonical neighbours under it, over that under the field
    /// as given (below 1: the alternative fits better); where one of the two leaves far
    /// fewer samples with a neighbour at all, the fraction of samples with one under the
    /// field as given over that under the alternative.
    pub ratio: f64,
    /// The difference in units of its standard error (positive: the given field fits better).
    pub z: f64,
}

/// The finding on one field.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldReport {
    /// Which field.
    pub field: Field,
    /// The verdict.
    pub status: Status,
    /// One line for a user: what was found and, for a suspect field, what fits better.
    pub message: String,
    /// For a suspect field, the alternative that fits better (`"negated"`, ...).
    pub alternative: Option<&'static str>,
    /// The comparisons behind the verdict (empty for the distribution checks).
    pub evidence: Vec<Evidence>,
}

/// What [`check`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckReport {
    /// One report per field, in the order of [`Field`].
    pub fields: Vec<FieldReport>,
    /// Samples the slope comparisons used as candidates (a subset for large buffers).
    pub samples_used: usize,
    /// Samples whose neighbours were compared.
    pub samples_tested: usize,
}

impl CheckReport {
    /// Whether no field is suspect.
    pub fn consistent(&self) -> bool {
        self.fields.iter().all(|f| f.status != Status::Suspect)
    }

    /// The report as one JSON object: `consistent`, `samples_used`, `samples_tested` and
    /// `fields`, a list of `{field, status, message, alternative, evidence}` (evidence: a list
    /// of `{alternative, ratio, z}`), as `tlfr check --json` and `tlfr.check` give it.
    pub fn to_json(&self) -> serde_json::Value {
        let fields: Vec<serde_json::Value> = self
            .fields
            .iter()
            .map(|f| {
                let evidence: Vec<serde_json::Value> = f
                    .evidence
                    .iter()
                    .map(|e| serde_json::json!({"alternative": e.alternative, "ratio": e.ratio, "z": e.z}))
                    .collect();
                serde_json::json!({
                    "field": f.field.name(),
                    "status": f.status.name(),
                    "message": f.message,
                    "alternative": f.alternative,
                    "evidence": evidence,
                })
            })
            .collect();
        serde_json::json!({
            "consistent": self.consistent(),
            "samples_used": self.samples_used,
            "samples_tested": self.samples_tested,
            "fields": fields,
        })
    }

    /// The report on `field`.
    pub fn field(&self, field: Field) -> &FieldReport {
        self.fields
            .iter()
            .find(|f| f.field == field)
            .expect("every field is reported")
    }
}

/// How much of a buffer the slope comparisons use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CheckOptions {
    /// Candidate samples kept; larger buffers keep whole 32x32-pixel tiles up to about this
    /// many samples, since the statistics need density, not every sample.
    pub max_candidates: usize,
    /// Samples whose neighbours are compared, at most.
    pub max_tested: usize,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            max_candidates: 2_000_000,
            max_tested: 120_000,
        }
    }
}

/// Side in pixels of the tiles large buffers are subsampled by.
const TILE: u32 = 32;
/// Most cells of the canonical grid.
const MAX_CELLS: f32 = 16.0e6;
/// Fewer samples per pixel than this leave the slopes not testable.
const MIN_DENSITY: f64 = 0.5;
/// Fewer informative samples than this leave a slope field not testable.
const MIN_INFORMATIVE: usize = 400;
/// An alternative must beat the given field by this many standard errors...
const DECISIVE_Z: f64 = 6.0;
/// ... and by this fraction of the disagreement, to count.
const DECISIVE_GAIN: f64 = 0.08;
/// Pairs compared for the defocus slope differ at least this much in lens position.
const LENS_SEPARATION: f32 = 0.8;
/// Pairs compared for the motion slope differ at least this much in time.
const TIME_SEPARATION: f32 = 0.4;
/// Samples on one surface agree in depth to this fraction.
const DEPTH_TOLERANCE: f32 = 0.05;

/// Tests `buffer`'s conventions against its own samples, with the default
/// [`CheckOptions`]; deterministic and independent of the thread count.
pub fn check(buffer: &SampleBuffer) -> CheckReport {
    check_with(buffer, &CheckOptions::default())
}

/// [`check`] with the given share of the buffer.
pub fn check_with(buffer: &SampleBuffer, options: &CheckOptions) -> CheckReport {
    let points = Points::new(buffer, options);
    let time = check_time(buffer);
    let time_suspect = time.status == Status::Suspect;
    let mut fields = vec![check_lens(buffer), time];
    fields.extend(check_slopes(buffer, &points, time_suspect));
    fields.sort_by_key(|f| f.field as u8);
    CheckReport {
        fields,
        samples_used: points.len(),
        samples_tested: points.tested.len(),
    }
}

fn report(field: Field, status: Status, message: String) -> FieldReport {
    FieldReport {
        field,
        status,
        message,
        alternative: None,
        evidence: Vec::new(),
    }
}

/// Lens coordinates must cover the unit disk: none outside it, and out to its rim.
fn check_lens(buffer: &SampleBuffer) -> FieldReport {
    let n = buffer.len();
    if n < 100 {
        let message = "not testable (fewer than 100 samples)".to_string();
        return report(Field::Lens, Status::NotTestable, message);
    }
    if buffer.camera.coc.is_pinhole() {
        let message = "not testable (a pinhole camera: the CoC is 0, so (u, v) do not matter)";
        return report(Field::Lens, Status::NotTestable, message.into());
    }
    let mut outside = 0usize;
    let mut largest = 0f32;
    for s in &buffer.samples {
        let r2 = s.u * s.u + s.v * s.v;
        outside += usize::from(r2 > 1.0 + 1e-4);
        largest = largest.max(r2);
    }
    let largest = largest.sqrt();
    let fraction = outside as f64 / n as f64;
    let (alternative, message) = if fraction > 0.01 {
        (
            "square",
            format!(
                "lens coordinates cover the square, not the disk ({:.1}% of samples lie outside \
                 the unit disk; map the lens sample to the disk, e.g. concentrically, and store \
                 that point)",
                100.0 * fraction
            ),
        )
    } else if largest == 0.0 {
        (
            "all zero",
            "lens coordinates are all 0 while the CoC is not: store each sample's lens \
             position on the unit disk"
                .to_string(),
        )
    } else if largest < 0.9 {
        (
            "not normalised",
            format!(
                "lens coordinates reach only radius {largest:.3}: divide the lens position by \
                 the lens radius so that it covers the unit disk"
            ),
        )
    } else {
        let message =
            format!("consistent: (u, v) covers the unit disk (largest radius {largest:.3})");
        return report(Field::Lens, Status::Consistent, message);
    };
    suspect(Field::Lens, alternative, message)
}

fn suspect(field: Field, alternative: &'static str, message: String) -> FieldReport {
    FieldReport {
        alternative: Some(alternative),
        ..report(field, Status::Suspect, message)
    }
}

/// Shutter intervals this long without a sample mean the times do not cover the shutter.
const LARGEST_TIME_GAP: f32 = 0.2;

/// Times must cover the shutter [0, 1]: no long interval of it without a sample. (Their
/// density may vary, as under a shaped shutter.)
fn check_time(buffer: &SampleBuffer) -> FieldReport {
    let n = buffer.len();
    if n < 100 {
        let message = "not testable (fewer than 100 samples)".to_string();
        return report(Field::Time, Status::NotTestable, message);
    }
    if buffer.samples.iter().all(|s| s.motion == [0.0; 3]) {
        let message = "not testable (no motion: the times do not matter)".to_string();
        return report(Field::Time, Status::NotTestable, message);
    }
    let step = n.div_ceil(200_000);
    let mut times: Vec<f32> = buffer.samples.iter().step_by(step).map(|s| s.t).collect();
    times.sort_by(f32::total_cmp);
    let bounds = std::iter::once(0.0)
        .chain(times.iter().copied())
        .chain(std::iter::once(1.0));
    let (gap, start) = bounds
        .clone()
        .zip(bounds.skip(1))
        .map(|(a, b)| (b - a, a))
        .fold((0.0, 0.0), |best, g| if g.0 > best.0 { g } else { best });
    if gap > LARGEST_TIME_GAP {
        let message = format!(
            "t outside the shutter: no sample has t in [{start:.3}, {:.3}] (the samples span \
             [{:.3}, {:.3}]); t must be the fraction of the shutter interval, 0 when it opens \
             and 1 when it closes",
            start + gap,
            times[0],
            times[times.len() - 1]
        );
        return suspect(Field::Time, "not normalised", message);
    }
    let message = format!("consistent: t covers the shutter [0, 1] (largest gap {gap:.3})");
    report(Field::Time, Status::Consistent, message)
}

/// One reading of the slopes: the given ones with every plausible mistake undone.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Reading {
    /// Factor on the motion vectors.
    motion: f32,
    /// Factor on the CoC.
    coc: f32,
    /// Whether y (with v and mv_y) is flipped.
    flip_y: bool,
}

const GIVEN: Reading = Reading {
    motion: 1.0,
    coc: 1.0,
    flip_y: false,
};

/// Factors of a slope field and what each says about the field as given.
const SCALES: [(f32, &str); 4] = [
    (1.0, "as given"),
    (-1.0, "negated"),
    (0.5, "2x too large"),
    (2.0, "2x too small"),
];

fn scale_name(factor: f32) -> &'static str {
    SCALES
        .iter()
        .find(|(f, _)| *f == factor)
        .map_or("as given", |(_, n)| n)
}

/// A sample whose canonical neighbours are compared.
#[derive(Clone, Copy)]
struct Tested {
    index: u32,
    /// Whether its defocus is large enough to tell the CoC alternatives apart.
    lens: bool,
    /// Whether its motion is large enough to tell the motion alternatives apart.
    time: bool,
}

/// The samples of the slope comparisons, compact, plus which of them are tested.
struct Points {
    x: Vec<f32>,
    y: Vec<f32>,
    u: Vec<f32>,
    v: Vec<f32>,
    t: Vec<f32>,
    w: Vec<f32>,
    motion: Vec<[f32; 3]>,
    colour: Vec<[f32; 3]>,
    /// The tested samples.
    tested: Vec<Tested>,
    /// Neighbour radius in pixels.
    radius: f32,
    /// Width of the cells canonical positions are binned in (at least the radius).
    cell: f32,
    /// Whether there are enough samples per pixel for neighbours to be close.
    dense_enough: bool,
    /// Counts of samples with enough defocus and with enough motion.
    informative: (usize, usize),
}

impl Points {
    fn new(buffer: &SampleBuffer, options: &CheckOptions) -> Points {
        let n = buffer.len();
        // Large buffers keep whole tiles of pixels, so that the density of samples (and with
        // it the neighbour radius) stays that of the buffer.
        let keep = (options.max_candidates as f64 / n.max(1) as f64).min(1.0);
        let threshold = (keep * u32::MAX as f64) as u32;
        let kept_tile = |s: &crate::Sample| {
            let (px, py) = s.pixel_in(buffer.width, buffer.height).unwrap_or((0, 0));
            keep >= 1.0 || hash_words(&[px / TILE, py / TILE, 0x5bd1_e995]) <= threshold
        };
        let chosen: Vec<usize> = (0..n)
            .filter(|&i| buffer.samples[i].w > 0.0 && kept_tile(&buffer.samples[i]))
            .collect();
        let pixels = (buffer.width as f64 * buffer.height as f64 * keep).max(1.0);
        let density = chosen.len() as f64 / pixels;
        // About four samples within reach of each point.
        let radius = (0.5 * (16.0 / density.max(1e-6)).sqrt()).clamp(0.35, 2.5) as f32;
        let cell = radius.max((buffer.width as f32 * buffer.height as f32 / MAX_CELLS).sqrt());
        let coc = buffer.camera.coc;
        let mut p = Points {
            x: Vec::with_capacity(chosen.len()),
            y: Vec::with_capacity(chosen.len()),
            u: Vec::with_capacity(chosen.len()),
            v: Vec::with_capacity(chosen.len()),
            t: Vec::with_capacity(chosen.len()),
            w: Vec::with_capacity(chosen.len()),
            motion: Vec::with_capacity(chosen.len()),
            colour: Vec::with_capacity(chosen.len()),
            tested: Vec::new(),
            radius,
            cell,
            informative: (0, 0),
            dense_enough: density >= MIN_DENSITY,
        };
        let mut informative = Vec::new();
        for &i in &chosen {
            let s = &buffer.samples[i];
            let index = p.x.len() as u32;
            p.x.push(s.x);
            p.y.push(s.y);
            p.u.push(s.u);
            p.v.push(s.v);
            p.t.push(s.t);
            p.w.push(s.w);
            p.motion.push(s.motion);
            p.colour
                .push(s.radiance.map(|c| c.max(0.0) / (1.0 + c.max(0.0))));
            let defocus = coc.coc(s.w);
            let pin_x = s.x - defocus * s.u;
            let pin_y = s.y - defocus * s.v;
            let dx = (s.motion[0] - pin_x * s.motion[2]) / s.w;
            let dy = (s.motion[1] - pin_y * s.motion[2]) / s.w;
            let moves = (dx * dx + dy * dy).sqrt();
            let lens = defocus.abs() >= (2.0 * radius).max(1.0);
            let time = moves >= (3.0 * radius).max(1.5);
            if lens || time {
                informative.push(Tested { index, lens, time });
            }
            p.informative.0 += usize::from(lens);
            p.informative.1 += usize::from(time);
        }
        let step = informative.len().div_ceil(options.max_tested.max(1)).max(1);
        p.tested = informative.into_iter().step_by(step).collect();
        p
    }

    /// Colour disagreement of points `a` and `b`.
    fn difference(&self, a: usize, b: usize) -> f32 {
        let (a, b) = (self.colour[a], self.colour[b]);
        (a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs()
    }

    fn len(&self) -> usize {
        self.x.len()
    }
}

/// A point in canonical space, stored in cell order so that a neighbourhood is read in
/// three contiguous runs.
#[derive(Clone, Copy)]
struct Placed {
    x: f32,
    y: f32,
    depth: f32,
    u: f32,
    v: f32,
    t: f32,
    index: u32,
}

/// Canonical positions of every point under one reading, binned on a grid of cells as wide
/// as the neighbour radius.
struct Canonical {
    /// The points that landed on the grid, sorted by cell.
    placed: Vec<Placed>,
    /// Start of each cell's points in `placed` (one more entry than cells).
    starts: Vec<u32>,
    /// Each point's `(x, y, depth)`; depth 0 when unusable.
    position: Vec<[f32; 3]>,
    columns: i64,
    rows: i64,
    /// Margin of the grid around the image, in pixels.
    pad: f32,
    /// Cell width in pixels.
    cell: f32,
}

impl Canonical {
    fn new(points: &Points, reading: Reading, coc: (f64, f64), size: (u32, u32)) -> Canonical {
        let height = size.1 as f32;
        let position: Vec<[f32; 3]> = (0..points.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let w = points.w[i];
                let k = reading.coc * (coc.0 / w as f64 + coc.1) as f32;
                let [mx, my, mw] = points.motion[i];
                let (v, my) = if reading.flip_y {
                    (-points.v[i], height * mw - my)
                } else {
                    (points.v[i], my)
                };
                let m = reading.motion;
                let dt = 0.5 - points.t[i];
                let depth = w + dt * m * mw;
                if depth <= 1e-4 * w {
                    return [0.0; 3];
                }
                let px = points.x[i] - k * points.u[i];
                let py = points.y[i] - k * v;
                [
                    (px * w + dt * m * mx) / depth,
                    (py * w + dt * m * my) / depth,
                    depth,
                ]
            })
            .collect();
        let cell = points.cell;
        let pad = 4.0 * cell;
        let columns = ((size.0 as f32 + 2.0 * pad) / cell).ceil() as i64;
        let rows = ((size.1 as f32 + 2.0 * pad) / cell).ceil() as i64;
        let mut grid = Canonical {
            placed: Vec::new(),
            starts: Vec::new(),
            position,
            columns,
            rows,
            pad,
            cell,
        };
        let cells: Vec<u32> = grid
            .position
            .par_iter()
            .with_min_len(4096)
            .map(|p| grid.cell_of(p))
            .collect();
        let cell_count = (columns * rows) as usize;
        let mut starts = vec![0u32; cell_count + 1];
        for &c in &cells {
            if c != u32::MAX {
                starts[c as usize + 1] += 1;
            }
        }
        for i in 0..cell_count {
            starts[i + 1] += starts[i];
        }
        let mut fill = starts.clone();
        let empty = Placed {
            x: 0.0,
            y: 0.0,
            depth: 0.0,
            u: 0.0,
            v: 0.0,
            t: 0.0,
            index: 0,
        };
        let mut placed = vec![empty; starts[cell_count] as usize];
        for (i, &c) in cells.iter().enumerate() {
            if c != u32::MAX {
                let p = grid.position[i];
                placed[fill[c as usize] as usize] = Placed {
                    x: p[0],
                    y: p[1],
                    depth: p[2],
                    u: points.u[i],
                    v: points.v[i],
                    t: points.t[i],
                    index: i as u32,
                };
                fill[c as usize] += 1;
            }
        }
        grid.placed = placed;
        grid.starts = starts;
        grid
    }

    fn cell_xy(&self, p: &[f32; 3]) -> Option<(i64, i64)> {
        if p[2] <= 0.0 || !p[0].is_finite() || !p[1].is_finite() {
            return None;
        }
        let cx = ((p[0] + self.pad) / self.cell).floor();
        let cy = ((p[1] + self.pad) / self.cell).floor();
        let inside = cx >= 0.0 && cy >= 0.0 && cx < self.columns as f32 && cy < self.rows as f32;
        inside.then_some((cx as i64, cy as i64))
    }

    fn cell_of(&self, p: &[f32; 3]) -> u32 {
        self.cell_xy(p)
            .map_or(u32::MAX, |(x, y)| (y * self.columns + x) as u32)
    }

    /// Colour disagreement of tested point `q` with its nearest canonical neighbour taken at a
    /// distant lens position (first) and at a distant time (second); infinite where it has no
    /// such neighbour, NaN where the point is not informative about that slope.
    fn disagreement(&self, points: &Points, q: Tested) -> [f32; 2] {
        let qi = q.index as usize;
        let pq = self.position[qi];
        let r = points.radius;
        let none = |informative: bool| if informative { f32::INFINITY } else { f32::NAN };
        let Some((cx, cy)) = self.cell_xy(&pq) else {
            return [none(q.lens), none(q.time)];
        };
        let (qu, qv, qt) = (points.u[qi], points.v[qi], points.t[qi]);
        let mut lens = (r * r, u32::MAX);
        let mut time = (r * r, u32::MAX);
        let first = (cx - 1).max(0);
        let last = (cx + 1).min(self.columns - 1);
        for y in (cy - 1).max(0)..=(cy + 1).min(self.rows - 1) {
            let row = y * self.columns;
            let range = self.starts[(row + first) as usize] as usize
                ..self.starts[(row + last) as usize + 1] as usize;
            for s in &self.placed[range] {
                let d2 = (s.x - pq[0]).powi(2) + (s.y - pq[1]).powi(2);
                if d2 > lens.0.max(time.0)
                    || s.index == q.index
                    || (s.depth - pq[2]).abs() > DEPTH_TOLERANCE * pq[2]
                {
                    continue;
                }
                let du = s.u - qu;
                let dv = s.v - qv;
                if q.lens && d2 <= lens.0 && du * du + dv * dv >= LENS_SEPARATION * LENS_SEPARATION
                {
                    lens = (d2, s.index);
                }
                if q.time && d2 <= time.0 && (s.t - qt).abs() >= TIME_SEPARATION {
                    time = (d2, s.index);
                }
            }
        }
        let colour = |informative: bool, si: u32| {
            if si == u32::MAX {
                return none(informative);
            }
            points.difference(qi, si as usize)
        };
        [colour(q.lens, lens.1), colour(q.time, time.1)]
    }
}

/// Per tested point, its disagreements under `reading` (see [`Canonical::disagreement`]).
fn disagreements(points: &Points, reading: Reading, buffer: &SampleBuffer) -> Vec<[f32; 2]> {
    let coc = (buffer.camera.coc.c0, buffer.camera.coc.c1);
    let grid = Canonical::new(points, reading, coc, (buffer.width, buffer.height));
    points
        .tested
        .par_iter()
        .with_min_len(256)
        .map(|&q| grid.disagreement(points, q))
        .collect()
}

/// A reading that leaves fewer than this fraction of the informative samples with a
/// neighbour, of those another reading leaves with one, fits worse whatever the colours.
const COVERAGE_LOSS: f64 = 0.5;

/// `a` against `b`: `(ratio, z)` with `ratio` the mean disagreement under `a` over that
/// under `b` on the entries both have, and `z` the difference in standard errors; or, when
/// one of them leaves far fewer samples with a neighbour (see [`COVERAGE_LOSS`]), `ratio`
/// the fraction of samples with one under `b` over that under `a`, and `z` the difference in
/// binomial standard errors. `None` with fewer than [`MIN_INFORMATIVE`] entries to compare.
fn compare(a: &[f32], b: &[f32]) -> Option<(f64, f64)> {
    let informative = a.iter().filter(|x| !x.is_nan()).count() as f64;
    let found = |d: &[f32]| d.iter().filter(|x| x.is_finite()).count() as f64;
    let (found_a, found_b) = (found(a), found(b));
    if informative < MIN_INFORMATIVE as f64 {
        return None;
    }
    if found_a < COVERAGE_LOSS * found_b || found_b < COVERAGE_LOSS * found_a {
        let (pa, pb) = (found_a / informative, found_b / informative);
        let p = 0.5 * (pa + pb);
        let error = (p * (1.0 - p) * 2.0 / informative).sqrt().max(1e-12);
        return Some((pb / pa.max(1e-12), (pb - pa) / error));
    }
    let (mut n, mut sa, mut sb, mut sd, mut sd2) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for (&x, &y) in a.iter().zip(b) {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let (x, y) = (x as f64, y as f64);
        n += 1.0;
        sa += x;
        sb += y;
        sd += x - y;
        sd2 += (x - y) * (x - y);
    }
    if n < MIN_INFORMATIVE as f64 || sb <= 0.0 {
        return None;
    }
    let mean = sd / n;
    let variance = (sd2 / n - mean * mean).max(0.0) * n / (n - 1.0);
    let error = (variance / n).sqrt();
    let z = if error > 0.0 { mean / error } else { 0.0 };
    Some((sa / sb, z))
}

/// Which disagreements a field is judged by: lens pairs, time pairs or both.
#[derive(Clone, Copy)]
enum Pairs {
    Lens,
    Time,
    Both,
}

fn compare_by(pairs: Pairs, a: &[[f32; 2]], b: &[[f32; 2]]) -> Option<(f64, f64)> {
    let take = |d: &[[f32; 2]]| -> Vec<f32> {
        match pairs {
            Pairs::Lens => d.iter().map(|e| e[0]).collect(),
            Pairs::Time => d.iter().map(|e| e[1]).collect(),
            Pairs::Both => d.iter().flatten().copied().collect(),
        }
    };
    compare(&take(a), &take(b))
}

/// The readings of the slopes that can be tested, and their disagreements once evaluated.
struct Search<'a> {
    points: &'a Points,
    buffer: &'a SampleBuffer,
    motions: &'static [f32],
    cocs: &'static [f32],
    flips: &'static [bool],
    evaluated: Vec<(Reading, Vec<[f32; 2]>)>,
}

impl Search<'_> {
    /// The disagreements under `reading`, evaluated on first use.
    fn scores(&mut self, reading: Reading) -> &[[f32; 2]] {
        let at = match self.evaluated.iter().position(|(r, _)| *r == reading) {
            Some(at) => at,
            None => {
                let d = disagreements(self.points, reading, self.buffer);
                self.evaluated.push((reading, d));
                self.evaluated.len() - 1
            }
        };
        &self.evaluated[at].1
    }

    /// `reading` against `base` by the given kind of pairs: (ratio, z).
    fn compare(&mut self, pairs: Pairs, reading: Reading, base: Reading) -> Option<(f64, f64)> {
        self.scores(reading);
        self.scores(base);
        let get = |r: Reading| {
            &self
                .evaluated
                .iter()
                .find(|(e, _)| *e == r)
                .expect("evaluated")
                .1
        };
        compare_by(pairs, get(reading), get(base))
    }

    /// The readings one field away from `centre`.
    fn neighbours(&self, centre: Reading) -> Vec<Reading> {
        let mut out = Vec::new();
        out.extend(
            self.motions
                .iter()
                .map(|&motion| Reading { motion, ..centre }),
        );
        out.extend(self.cocs.iter().map(|&coc| Reading { coc, ..centre }));
        out.extend(
            self.flips
                .iter()
                .map(|&flip_y| Reading { flip_y, ..centre }),
        );
        out.retain(|r| *r != centre);
        out
    }

    /// How `reading` fits relative to the given slopes: the sum over both kinds of pairs of
    /// its disagreement over the given one.
    fn cost(&mut self, reading: Reading) -> f64 {
        [Pairs::Lens, Pairs::Time]
            .iter()
            .filter_map(|&p| self.compare(p, reading, GIVEN))
            .map(|(ratio, _)| ratio)
            .sum()
    }

    /// The best-fitting reading, found one field at a time from the given slopes.
    fn best(&mut self) -> Reading {
        let mut centre = GIVEN;
        for _ in 0..4 {
            let mut best = (self.cost(centre), centre);
            for r in self.neighbours(centre) {
                let cost = self.cost(r);
                if cost < best.0 {
                    best = (cost, r);
                }
            }
            if best.1 == centre {
                break;
            }
            centre = best.1;
        }
        centre
    }

    /// For `field`: the best reading with that field as given, and the readings that change
    /// only that field, each with what it says about the field.
    fn alternatives(&self, field: Field, best: Reading) -> (Reading, Vec<(Reading, &'static str)>) {
        match field {
            Field::Motion => {
                let given = Reading {
                    motion: 1.0,
                    ..best
                };
                let others = self.motions[1..]
                    .iter()
                    .map(|&m| (Reading { motion: m, ..given }, scale_name(m)))
                    .collect();
                (given, others)
            }
            Field::Coc => {
                let given = Reading { coc: 1.0, ..best };
                let others = self.cocs[1..]
                    .iter()
                    .map(|&c| (Reading { coc: c, ..given }, scale_name(c)))
                    .collect();
                (given, others)
            }
            _ => {
                let given = Reading {
                    flip_y: false,
                    ..best
                };
                (
                    given,
                    vec![(
                        Reading {
                            flip_y: true,
                            ..given
                        },
                        "flipped",
                    )],
                )
            }
        }
    }
}

/// The motion, CoC and y-axis verdicts, from the best-fitting reading of the testable
/// slopes and the readings one field away from it.
fn check_slopes(buffer: &SampleBuffer, points: &Points, time_suspect: bool) -> Vec<FieldReport> {
    const ALL: [f32; 4] = [1.0, -1.0, 0.5, 2.0];
    let lens_testable = points.dense_enough && points.informative.0 >= MIN_INFORMATIVE;
    let time_testable = points.dense_enough && points.informative.1 >= MIN_INFORMATIVE;
    let mut search = Search {
        points,
        buffer,
        motions: if time_testable { &ALL } else { &ALL[..1] },
        cocs: if lens_testable { &ALL } else { &ALL[..1] },
        flips: if lens_testable || time_testable {
            &[false, true]
        } else {
            &[false]
        },
        evaluated: Vec::new(),
    };
    let best = search.best();
    let families = [
        (
            Field::Motion,
            time_testable,
            "too little motion",
            Pairs::Time,
        ),
        (Field::Coc, lens_testable, "too little defocus", Pairs::Lens),
        (
            Field::YAxis,
            lens_testable || time_testable,
            "too little motion and defocus",
            Pairs::Both,
        ),
    ];
    let mut out = Vec::new();
    for (field, testable, lacking, pairs) in families {
        let untestable = if !points.dense_enough {
            Some("not testable (fewer than 0.5 samples per pixel)".to_string())
        } else if !testable {
            Some(format!("not testable ({lacking})"))
        } else if field == Field::Motion && time_suspect {
            Some("not testable while t looks wrong (see time)".to_string())
        } else {
            None
        };
        if let Some(message) = untestable {
            out.push(report(field, Status::NotTestable, message));
            continue;
        }
        let (given, alternatives) = search.alternatives(field, best);
        let evidence = alternatives
            .iter()
            .map(|&(reading, alternative)| {
                let (ratio, z) = search.compare(pairs, reading, given).unwrap_or((1.0, 0.0));
                Evidence {
                    alternative,
                    ratio,
                    z,
                }
            })
            .collect();
        out.push(verdict(field, evidence, points.tested.len()));
    }
    out
}

fn verdict(field: Field, evidence: Vec<Evidence>, tested: usize) -> FieldReport {
    let better = evidence
        .iter()
        .filter(|e| e.z <= -DECISIVE_Z && e.ratio <= 1.0 - DECISIVE_GAIN)
        .min_by(|a, b| a.ratio.total_cmp(&b.ratio));
    let subject = match field {
        Field::Motion => "motion vectors look",
        Field::Coc => "CoC looks",
        _ => "y looks",
    };
    if let Some(e) = better {
        let message = format!(
            "{subject} {}: undone, neighbouring samples disagree {:.0}% less in colour \
             ({:.0} standard errors)",
            e.alternative,
            100.0 * (1.0 - e.ratio),
            -e.z
        );
        return FieldReport {
            field,
            status: Status::Suspect,
            message,
            alternative: Some(e.alternative),
            evidence,
        };
    }
    let rejected = |e: &Evidence| e.z >= DECISIVE_Z && e.ratio >= 1.0 + DECISIVE_GAIN;
    let (status, message) = if evidence.iter().all(rejected) {
        let closest = evidence
            .iter()
            .min_by(|a, b| a.ratio.total_cmp(&b.ratio))
            .expect("alternatives exist");
        (
            Status::Consistent,
            format!(
                "consistent: over {tested} samples, the closest alternative ({}) fits {:.0}% worse",
                closest.alternative,
                100.0 * (closest.ratio - 1.0)
            ),
        )
    } else {
        let undecided: Vec<&str> = evidence
            .iter()
            .filter(|e| !rejected(e))
            .map(|e| e.alternative)
            .collect();
        (
            Status::NotTestable,
            format!(
                "not testable (the samples cannot tell it from {})",
                undecided.join(", ")
            ),
        )
    };
    FieldReport {
        field,
        status,
        message,
        alternative: None,
        evidence,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, CocCoefficients};
    use crate::sampling::{hash_u32, square_to_disk};
    use crate::Sample;

    const DEPTH: f32 = 4.0;

    fn unit(seed: u32) -> f32 {
        (hash_u32(seed) >> 8) as f32 / (1u32 << 24) as f32
    }

    /// A textured plane facing the camera at depth 4, moving by `motion` pixels over the
    /// shutter, with a circle of confusion of `defocus` pixels; colours are exact.
    fn plane(motion: (f32, f32), defocus: f32) -> SampleBuffer {
        let (width, height, spp) = (96u32, 64u32, 4u32);
        let coc = CocCoefficients {
            c0: 0.0,
            c1: defocus as f64,
        };
        let camera = Camera {
            coc,
            ..Camera::default()
        };
        let mut buffer = SampleBuffer::new(width, height, camera);
        let texture = |x: f32, y: f32| {
            let checker = ((x / 3.0).floor() + (y / 3.0).floor()).rem_euclid(2.0);
            0.2 + 0.6 * checker + 0.1 * (0.7 * x + 0.3 * y).sin()
        };
        for py in 0..height {
            for px in 0..width {
                for i in 0..spp {
                    let seed = ((py * width + px) * spp + i) * 5;
                    let (u, v) = square_to_disk(unit(seed + 2), unit(seed + 3));
                    let (x, y, t) = (
                        px as f32 + unit(seed) * 0.999,
                        py as f32 + unit(seed + 1) * 0.999,
                        unit(seed + 4),
                    );
                    let cx = x - defocus * u - motion.0 * (t - 0.5);
                    let cy = y - defocus * v - motion.1 * (t - 0.5);
                    let c = texture(cx, cy);
                    buffer.samples.push(Sample {
                        x,
                        y,
                        u,
                        v,
                        t,
                        w: DEPTH,
                        radiance: [c, c, c],
                        motion: [motion.0 * DEPTH, motion.1 * DEPTH, 0.0],
                        ..Default::default()
                    });
                }
            }
        }
        buffer
    }

    #[test]
    fn exact_slopes_are_consistent() {
        let report = check(&plane((9.0, 4.0), 5.0));
        for f in &report.fields {
            assert_eq!(f.status, Status::Consistent, "{f:?}");
        }
        assert!(report.consistent());
    }

    #[test]
    fn wrong_slopes_are_named() {
        let mut buffer = plane((9.0, 4.0), 5.0);
        buffer
            .samples
            .iter_mut()
            .for_each(|s| s.motion = s.motion.map(|m| -m));
        let report = check(&buffer);
        assert_eq!(report.field(Field::Motion).alternative, Some("negated"));
        assert_eq!(report.field(Field::Coc).status, Status::Consistent);

        let mut buffer = plane((9.0, 4.0), 5.0);
        buffer.camera.coc.c1 *= 0.5;
        let report = check(&buffer);
        assert_eq!(report.field(Field::Coc).alternative, Some("2x too small"));
        assert!(!report.consistent());
    }

    #[test]
    fn absent_effects_are_not_testable() {
        let report = check(&plane((0.0, 0.0), 0.0));
        for field in [Field::Motion, Field::Coc, Field::YAxis] {
            assert_eq!(report.field(field).status, Status::NotTestable);
        }
        assert!(report
            .field(Field::Motion)
            .message
            .contains("too little motion"));
        assert!(report.consistent());
    }

    #[test]
    fn lens_and_time_distributions() {
        let mut buffer = plane((9.0, 0.0), 5.0);
        buffer.samples.iter_mut().for_each(|s| s.u = s.u.signum());
        assert!(report_on(&buffer, Field::Lens)
            .message
            .contains("cover the square"));
        let mut buffer = plane((9.0, 0.0), 5.0);
        buffer
            .samples
            .iter_mut()
            .for_each(|s| (s.u, s.v) = (0.1 * s.u, 0.1 * s.v));
        assert_eq!(report_on(&buffer, Field::Lens).status, Status::Suspect);
        let mut buffer = plane((9.0, 0.0), 5.0);
        buffer.samples.iter_mut().for_each(|s| s.t = 0.5);
        assert_eq!(report_on(&buffer, Field::Time).status, Status::Suspect);
        let mut buffer = plane((9.0, 0.0), 5.0);
        buffer.samples.iter_mut().for_each(|s| s.t *= 0.6);
        let time = report_on(&buffer, Field::Time);
        assert!(time.message.contains("t outside the shutter"), "{time:?}");
        // A shaped shutter: times denser mid-shutter, but covering it.
        let mut buffer = plane((9.0, 0.0), 5.0);
        buffer
            .samples
            .iter_mut()
            .for_each(|s| s.t = 0.5 + 0.5 * (2.0 * s.t - 1.0).powi(3));
        assert_eq!(report_on(&buffer, Field::Time).status, Status::Consistent);
        // A pinhole's lens coordinates do not matter.
        let mut buffer = plane((0.0, 0.0), 0.0);
        buffer.samples.iter_mut().for_each(|s| s.u = s.u.signum());
        assert_eq!(report_on(&buffer, Field::Lens).status, Status::NotTestable);
    }

    fn report_on(buffer: &SampleBuffer, field: Field) -> FieldReport {
        check(buffer).field(field).clone()
    }

    #[test]
    fn empty_and_sparse_buffers_do_not_fail() {
        let report = check(&SampleBuffer::new(4, 4, Camera::default()));
        assert!(report.consistent());
        let mut sparse = SampleBuffer::new(1 << 20, 1 << 20, Camera::default());
        sparse.samples = plane((9.0, 4.0), 5.0).samples;
        let report = check(&sparse);
        assert_eq!(report.field(Field::Motion).status, Status::NotTestable);
    }

    #[test]
    fn report_is_deterministic_across_thread_counts() {
        let buffer = plane((9.0, 4.0), 5.0);
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| check(&buffer))
        };
        assert_eq!(run(1), run(3));
    }
}
