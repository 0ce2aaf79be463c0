// Temporal light field reconstruction of one location per invocation: the per-location query
// of tlfr-core's `recon::location` (gather, apparent surfaces, coverage, filter) over the
// arrays of `recon::work`, with the same arithmetic in the same order, so that the hits of a
// location, and therefore its value, are the CPU's.
//
// Entry points:
// - `locate`: one location per invocation, its hits in private memory (`LOCAL_CAP`); a
//   location with more hits is queued for the host, which reconstructs it on the CPU.
// - `reduce`: each pixel's mean and the variance of that mean, over its locations in index
//   order.
// - `gather_slots`: the gather alone, for tests against the CPU's.

// ---- Bindings -------------------------------------------------------------------------------

// The samples, hierarchy and sharp samples of one set of sample buffers (the camera's, and
// for soft shadows the light's), as offsets into the shared arrays.
struct Source {
    node_base: u32,
    leaf_base: u32,
    // Plane p of slot s is planes[plane_base + p * slots + s].
    plane_base: u32,
    slots: u32,
    // Nodes (0 when only unbounded samples exist).
    nodes: u32,
    // Slots of the leaves; the unbounded samples follow.
    bounded: u32,
    // offsets[offsets_base + c * (sharp_w * sharp_h + 1) + p] is the first entry of pixel p of
    // the sharp rectangle for filtered quantity c.
    offsets_base: u32,
    sharp_x: u32,
    sharp_y: u32,
    sharp_w: u32,
    sharp_h: u32,
    radius: f32,
    c0: f32,
    c1: f32,
    lens: f32,
    time: f32,
    tolerance: f32,
    width: f32,
    height: f32,
    sharp_lens: f32,
}

struct Params {
    camera: Source,
    light: Source,
    // The tile: its first pixel and size.
    rect_x: u32,
    rect_y: u32,
    rect_w: u32,
    rect_h: u32,
    rps: u32,
    seed: u32,
    // 1 for a pinhole image at (at_u, at_v, at_t).
    has_at: u32,
    // 1 for soft shadows.
    shadows: u32,
    at_u: f32,
    at_v: f32,
    at_t: f32,
    max_doublings: u32,
    min_surface: u32,
    // First location of this dispatch, and the tile's number of locations.
    first: u32,
    count: u32,
    // Workgroups along x of this dispatch.
    groups_x: u32,
    // Unused.
    pad1: u32,
    pad2: u32,
    // Capacity of the queue.
    queue_cap: u32,
    // Whether the camera samples carry a velocity (soft shadows).
    velocity: u32,
    // The light (soft shadows): centre, axes, normal, grid and lens.
    light_centre: vec4<f32>,
    light_eu: vec4<f32>,
    light_ev: vec4<f32>,
    light_n: vec4<f32>,
    // Corner, edge u, edge v of the rectangle.
    light_corner: vec4<f32>,
    light_edge_u: vec4<f32>,
    light_edge_v: vec4<f32>,
    // pixels per unit (x, y), origin (x, y).
    light_grid: vec4<f32>,
    // coc c0, c1, 4 h_u h_v, unused.
    light_lens: vec4<f32>,
}

struct Hit {
    index: u32,
    dx: f32,
    dy: f32,
    d2: f32,
    w: f32,
    coc: f32,
    mx: f32,
    my: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Wide nodes, 12 vectors each: x0, y0, k, mx, my lower then upper bounds of the 4 children,
// their errors, their child references.
@group(0) @binding(1) var<storage, read> nodes: array<vec4<u32>>;
// Leaves, 12 vectors each: x0, y0, k, mx, my, err of 8 samples (two vectors per quantity).
@group(0) @binding(2) var<storage, read> leaves: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read> planes: array<f32>;
@group(0) @binding(4) var<storage, read> offsets: array<u32>;
// Two vectors per sharp sample: [depth, r, g, b], then [x, y, 0, 0].
@group(0) @binding(5) var<storage, read> entries: array<vec4<f32>>;
// The reversed Sobol byte tables of the locations (5 x 4 x 256), then the Sobol direction
// numbers (8 x 32).
@group(0) @binding(6) var<storage, read> tables: array<u32>;
// Each location's value and status (0: done, 1: queued for the host).
@group(0) @binding(7) var<storage, read_write> values: array<vec4<f32>>;
// [0]: locations queued for the host.
@group(0) @binding(8) var<storage, read_write> counts: array<atomic<u32>, 2>;
// The locations queued for the host.
@group(0) @binding(9) var<storage, read_write> queue: array<u32>;
// Each pixel's mean (rgb) and the variance of that mean.
@group(0) @binding(10) var<storage, read_write> estimates: array<vec4<f32>>;

// ---- Constants of the method ------------------------------------------------------------------

const LOCAL_CAP: u32 = 96u;
const LEAF_SIZE: u32 = 8u;
const LEAF_BIT: u32 = 0x80000000u;
const NO_CHILD: u32 = 0xffffffffu;
const MIN_DEPTH: f32 = 1e-6;
const MAX_TRIANGLE_VERTICES: u32 = 12u;
// `coverage::EDGE_SLACK`.
const EDGE_SLACK: f32 = 0.5;
const SHARP_REACH: f32 = 0.3;
const SHARP_DEPTH_TOLERANCE: f32 = 0.02;
const SHARP_NEIGHBOURS: u32 = 1u;
const SHARP_SUPPORT_SCALE: f32 = 2.0;
const SHARP_MAX_SUPPORT: i32 = 2;
const SHADOW_DEPTH_TOLERANCE: f32 = 0.02;
const SHADOW_HIDING_REACH: f32 = 0.25;
const SQRT_2: f32 = 1.4142135;
const FRAC_PI_4: f32 = 0.7853982;
const FRAC_PI_2: f32 = 1.5707964;
const LOCATION_STREAM: u32 = 0x6c6f6361u;
const SHADOW_STREAM: u32 = 0x7d5au;
const SOBOL_DIRECTIONS: u32 = 5120u;

// ---- Per-invocation state ---------------------------------------------------------------------

var<private> local_hits: array<Hit, LOCAL_CAP>;
var<private> hit_count: u32;
// Set when a gather found more hits than fit.
var<private> overflowed: bool;
var<private> stack: array<u32, 100>;
var<private> nearest: array<u32, MAX_TRIANGLE_VERTICES>;

fn hit(i: u32) -> Hit {
    return local_hits[i];
}

fn set_hit(i: u32, h: Hit) {
    local_hits[i] = h;
}

// ---- Gather -----------------------------------------------------------------------------------

struct Location {
    x: f32,
    y: f32,
    u: f32,
    v: f32,
    t: f32,
}

fn plane(src: Source, p: u32, slot: u32) -> f32 {
    return planes[src.plane_base + p * src.slots + slot];
}

// `Hit::new` and `keep_within`: the sample in `slot` reprojected to `q`, kept when in front of
// the camera and within a squared distance `r2`.
fn keep_within(src: Source, slot: u32, q: Location, r2: f32) {
    let hx = plane(src, 0u, slot);
    let hy = plane(src, 1u, slot);
    let hw = plane(src, 2u, slot);
    let vx = plane(src, 3u, slot);
    let vy = plane(src, 4u, slot);
    let vw = plane(src, 5u, slot);
    let s = q.t - 0.5;
    let w = hw + s * vw;
    if !(w > MIN_DEPTH) {
        return;
    }
    var inv = 1.0 / w;
    // One Newton step: the reciprocal correctly rounded where the division is not.
    inv = fma(inv, fma(-w, inv, 1.0), inv);
    let x = (hx + s * vx + src.c0 * q.u) * inv + src.c1 * q.u;
    let y = (hy + s * vy + src.c0 * q.v) * inv + src.c1 * q.v;
    let dx = x - q.x;
    let dy = y - q.y;
    let d2 = dx * dx + dy * dy;
    if !(d2 <= r2) {
        return;
    }
    let pin_x = (hx + s * vx) * inv;
    let pin_y = (hy + s * vy) * inv;
    let h = Hit(
        slot,
        dx,
        dy,
        d2,
        w,
        src.c0 * inv + src.c1,
        (vx - pin_x * vw) * inv,
        (vy - pin_y * vw) * inv,
    );
    if hit_count < LOCAL_CAP {
        set_hit(hit_count, h);
        hit_count += 1u;
    } else {
        overflowed = true;
    }
}

fn lesser4(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return select(b, a, a < b);
}

fn greater4(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return select(b, a, a > b);
}

fn node_vector(src: Source, node: u32, k: u32) -> vec4<f32> {
    return bitcast<vec4<f32>>(nodes[(src.node_base + node) * 12u + k]);
}

// `WideNode::reach_mask` for the point query of `q` at `radius`.
fn node_mask(src: Source, node: u32, q: Location, radius: f32) -> u32 {
    let s = q.t - 0.5;
    let rx = vec2<f32>(q.x - radius, q.x + radius);
    let ry = vec2<f32>(q.y - radius, q.y + radius);
    let e = node_vector(src, node, 10u);
    let ku_lo = node_vector(src, node, 4u) * q.u;
    let ku_hi = node_vector(src, node, 5u) * q.u;
    let kv_lo = node_vector(src, node, 4u) * q.v;
    let kv_hi = node_vector(src, node, 5u) * q.v;
    let mx_lo = node_vector(src, node, 6u) * s;
    let mx_hi = node_vector(src, node, 7u) * s;
    let my_lo = node_vector(src, node, 8u) * s;
    let my_hi = node_vector(src, node, 9u) * s;
    let x_lo = node_vector(src, node, 0u) + lesser4(ku_lo, ku_hi) + lesser4(mx_lo, mx_hi) - e;
    let x_hi = node_vector(src, node, 1u) + greater4(ku_lo, ku_hi) + greater4(mx_lo, mx_hi) + e;
    let y_lo = node_vector(src, node, 2u) + lesser4(kv_lo, kv_hi) + lesser4(my_lo, my_hi) - e;
    let y_hi = node_vector(src, node, 3u) + greater4(kv_lo, kv_hi) + greater4(my_lo, my_hi) + e;
    let children = nodes[(src.node_base + node) * 12u + 11u];
    let reach = (x_lo <= vec4<f32>(rx.y)) & (x_hi >= vec4<f32>(rx.x)) & (y_lo <= vec4<f32>(ry.y))
        & (y_hi >= vec4<f32>(ry.x)) & (children != vec4<u32>(NO_CHILD));
    return select(0u, 1u, reach.x) | select(0u, 2u, reach.y) | select(0u, 4u, reach.z)
        | select(0u, 8u, reach.w);
}

fn leaf_vector(src: Source, leaf: u32, k: u32) -> vec4<f32> {
    return bitcast<vec4<f32>>(leaves[(src.leaf_base + leaf) * 12u + k]);
}

// `ModelLanes::reach_mask` for the point query of `q` at `radius`, lanes 4 h .. 4 h + 3.
fn leaf_half_mask(src: Source, leaf: u32, h: u32, q: Location, radius: f32) -> u32 {
    let s = q.t - 0.5;
    let x0 = leaf_vector(src, leaf, h);
    let y0 = leaf_vector(src, leaf, 2u + h);
    let k = leaf_vector(src, leaf, 4u + h);
    let mx = leaf_vector(src, leaf, 6u + h) * s;
    let my = leaf_vector(src, leaf, 8u + h) * s;
    let e = abs(leaf_vector(src, leaf, 10u + h));
    let ku = k * q.u;
    let kv = k * q.v;
    let x_lo = x0 + ku + mx - e;
    let x_hi = x0 + ku + mx + e;
    let y_lo = y0 + kv + my - e;
    let y_hi = y0 + kv + my + e;
    let reach = (x_lo <= vec4<f32>(q.x + radius)) & (x_hi >= vec4<f32>(q.x - radius))
        & (y_lo <= vec4<f32>(q.y + radius)) & (y_hi >= vec4<f32>(q.y - radius));
    return select(0u, 1u, reach.x) | select(0u, 2u, reach.y) | select(0u, 4u, reach.z)
        | select(0u, 8u, reach.w);
}

// `gather_point`: every sample within `radius` of `q` into the hits (cleared first).
fn gather(src: Source, q: Location, radius: f32) {
    hit_count = 0u;
    let r2 = radius * radius;
    var depth = select(0u, 1u, src.nodes > 0u);
    stack[0] = 0u;
    while depth > 0u {
        depth -= 1u;
        let reference = stack[depth];
        if (reference & LEAF_BIT) != 0u {
            let leaf = reference & ~LEAF_BIT;
            var mask = leaf_half_mask(src, leaf, 0u, q, radius)
                | (leaf_half_mask(src, leaf, 1u, q, radius) << 4u);
            while mask != 0u {
                let j = firstTrailingBit(mask);
                keep_within(src, leaf * LEAF_SIZE + j, q, r2);
                mask &= mask - 1u;
            }
            continue;
        }
        var mask = node_mask(src, reference, q, radius);
        let children = nodes[(src.node_base + reference) * 12u + 11u];
        while mask != 0u {
            let lane = firstLeadingBit(mask);
            stack[depth] = children[lane];
            depth += 1u;
            mask &= ~(1u << lane);
        }
    }
    for (var slot = src.bounded; slot < src.slots; slot += 1u) {
        keep_within(src, slot, q, r2);
    }
}

// ---- Apparent surfaces ------------------------------------------------------------------------

// A float's bits as an unsigned integer in the float's order.
fn ordered_bits(x: f32) -> u32 {
    let bits = bitcast<u32>(x);
    return select(bits | 0x80000000u, ~bits, (bits >> 31u) == 1u);
}

// `surfaces::sort_front_to_back`'s order: depth, then the horizontal offset from the query,
// then the offsets' bits, then the slot.
fn before(a: Hit, b: Hit) -> bool {
    let wa = bitcast<u32>(a.w);
    let wb = bitcast<u32>(b.w);
    if wa != wb {
        return wa < wb;
    }
    let pa = ordered_bits(a.dx);
    let pb = ordered_bits(b.dx);
    if pa != pb {
        return pa < pb;
    }
    let ya = bitcast<u32>(a.dy);
    let yb = bitcast<u32>(b.dy);
    if ya != yb {
        return ya < yb;
    }
    return a.index < b.index;
}

// Front to back ([`before`]).
fn sort_hits() {
    for (var i = 1u; i < hit_count; i += 1u) {
        let h = hit(i);
        var j = i;
        while j > 0u {
            let prev = hit(j - 1u);
            if !before(h, prev) {
                break;
            }
            set_hit(j, prev);
            j -= 1u;
        }
        set_hit(j, h);
    }
}

struct SlopeRange {
    coc: vec2<f32>,
    mx: vec2<f32>,
    my: vec2<f32>,
    // Whether some members are sharp, and whether some are not.
    sharp: bool,
    blurred: bool,
}

fn lesser(a: f32, b: f32) -> f32 {
    return select(b, a, a < b);
}

fn greater(a: f32, b: f32) -> f32 {
    return select(b, a, a > b);
}

fn slopes_of(h: Hit) -> SlopeRange {
    let sharp = is_sharp(h);
    return SlopeRange(vec2<f32>(h.coc), vec2<f32>(h.mx), vec2<f32>(h.my), sharp, !sharp);
}

// `sharp::is_sharp`.
fn is_sharp(h: Hit) -> bool {
    return reach_of(h) < SHARP_REACH;
}

// `surfaces::lens_box`: the lens box of a pair, wide when its front sample is sharp and its
// back one is not.
fn lens_box(src: Source, front_sharp: bool, back_sharp: bool) -> f32 {
    return select(src.lens, src.sharp_lens, front_sharp && !back_sharp);
}

fn include(r: SlopeRange, h: Hit) -> SlopeRange {
    let sharp = is_sharp(h);
    return SlopeRange(
        vec2<f32>(lesser(h.coc, r.coc.x), greater(h.coc, r.coc.y)),
        vec2<f32>(lesser(h.mx, r.mx.x), greater(h.mx, r.mx.y)),
        vec2<f32>(lesser(h.my, r.my.x), greater(h.my, r.my.y)),
        r.sharp || sharp,
        r.blurred || !sharp,
    );
}

fn may_part(src: Source, r: SlopeRange) -> bool {
    let lens = (r.coc.y - r.coc.x) * select(src.lens, src.sharp_lens, r.sharp && r.blurred) * SQRT_2;
    let mx = r.mx.y - r.mx.x;
    let my = r.my.y - r.my.x;
    let left = src.tolerance - lens;
    return (left < 0.0) || ((mx * mx + my * my) * (src.time * src.time) > left * left);
}

fn spread(r: vec2<f32>, v: f32) -> f32 {
    let a = abs(v - r.x);
    let b = abs(v - r.y);
    return select(b, a, a > b);
}

fn may_cross(src: Source, r: SlopeRange, h: Hit) -> bool {
    let sharp = is_sharp(h);
    let mixed = (sharp && r.blurred) || (!sharp && r.sharp);
    let lens = spread(r.coc, h.coc) * select(src.lens, src.sharp_lens, mixed) * SQRT_2;
    let mx = spread(r.mx, h.mx);
    let my = spread(r.my, h.my);
    let left = src.tolerance - lens;
    return (left < 0.0) || ((mx * mx + my * my) * (src.time * src.time) > left * left);
}

fn crosses(src: Source, a: Hit, b: Hit) -> bool {
    let sx = b.dx - a.dx;
    let sy = b.dy - a.dy;
    let length2 = sx * sx + sy * sy;
    let coc = abs(b.coc - a.coc);
    let a_front = a.w <= b.w;
    let a_sharp = is_sharp(a);
    let b_sharp = is_sharp(b);
    let half = lens_box(src, select(b_sharp, a_sharp, a_front), select(a_sharp, b_sharp, a_front));
    let lens = coc * half * (abs(sx) + abs(sy));
    let time = abs(sx * (b.mx - a.mx) + sy * (b.my - a.my)) * src.time;
    let reach = lens + time;
    let parted = (reach > length2) && (length2 + src.tolerance * sqrt(length2) < reach);
    let coincident = coc * half + abs(b.mx - a.mx) * src.time > src.tolerance;
    let apart = length2 > 1e-12;
    return (apart && parted) || (!apart && coincident);
}

// The end of the surface starting at hit `start` (`Surfaces::next`).
fn surface_end(src: Source, start: u32) -> u32 {
    var range_all = slopes_of(hit(start));
    for (var i = start + 1u; i < hit_count; i += 1u) {
        range_all = include(range_all, hit(i));
    }
    if !may_part(src, range_all) {
        return hit_count;
    }
    var slopes = slopes_of(hit(start));
    var end = start + 1u;
    while end < hit_count {
        let b = hit(end);
        if may_cross(src, slopes, b) {
            var crossing = false;
            for (var i = start; i < end; i += 1u) {
                crossing = crossing || crosses(src, hit(i), b);
            }
            if crossing {
                break;
            }
        }
        slopes = include(slopes, b);
        end += 1u;
    }
    return end;
}

// `Surfaces::next_merged`: the end of the surface from `start` with at least `min_samples`.
fn merged_end(src: Source, start: u32, min_samples: u32) -> u32 {
    var end = surface_end(src, start);
    while end - start < min_samples && end < hit_count {
        end = surface_end(src, end);
    }
    return end;
}

// ---- Coverage ---------------------------------------------------------------------------------

fn quadrant(dx: f32, dy: f32) -> u32 {
    return 1u << (select(0u, 1u, dx >= 0.0) | (select(0u, 1u, dy >= 0.0) << 1u));
}

fn outside_quadrants(src: Source, q: Location, radius: f32) -> u32 {
    var mask = 0u;
    if q.x < radius {
        mask |= quadrant(-1.0, -1.0) | quadrant(-1.0, 1.0);
    }
    if q.x > src.width - radius {
        mask |= quadrant(1.0, -1.0) | quadrant(1.0, 1.0);
    }
    if q.y < radius {
        mask |= quadrant(-1.0, -1.0) | quadrant(1.0, -1.0);
    }
    if q.y > src.height - radius {
        mask |= quadrant(-1.0, 1.0) | quadrant(1.0, 1.0);
    }
    return mask;
}

fn fills_quadrants(start: u32, end: u32, prefilled: u32) -> bool {
    var mask = prefilled;
    for (var i = start; i < end && mask != 15u; i += 1u) {
        let h = hit(i);
        mask |= quadrant(h.dx, h.dy);
    }
    return mask == 15u;
}

fn contains_origin(a: vec2<f32>, b: vec2<f32>, c: vec2<f32>) -> bool {
    let ab = a.x * b.y - a.y * b.x;
    let bc = b.x * c.y - b.y * c.x;
    let ca = c.x * a.y - c.y * a.x;
    return (ab >= 0.0 && bc >= 0.0 && ca >= 0.0) || (ab <= 0.0 && bc <= 0.0 && ca <= 0.0);
}

fn dist2(p: vec2<f32>, q: vec2<f32>) -> f32 {
    let d = p - q;
    return d.x * d.x + d.y * d.y;
}

fn nearer(a: u32, b: u32) -> bool {
    let da = hit(a).d2;
    let db = hit(b).d2;
    return da < db || (da == db && a < b);
}

// `covering_triangle(..).is_some()`: a triangle of the surface's samples nearest the query
// contains it (or, where the nearest sample is sharp, the query moved by `EDGE_SLACK`), every
// edge at most `max_edge`, its nearest vertex within `anchor`.
fn covering_triangle(start: u32, end: u32, max_edge: f32, anchor: f32) -> bool {
    if end - start < 3u {
        return false;
    }
    var kept = 0u;
    for (var i = start; i < end; i += 1u) {
        if kept == MAX_TRIANGLE_VERTICES && !nearer(i, nearest[kept - 1u]) {
            continue;
        }
        var j = min(kept, MAX_TRIANGLE_VERTICES - 1u);
        while j > 0u && nearer(i, nearest[j - 1u]) {
            nearest[j] = nearest[j - 1u];
            j -= 1u;
        }
        nearest[j] = i;
        kept = min(kept + 1u, MAX_TRIANGLE_VERTICES);
    }
    if triangle_around(kept, max_edge, anchor, vec2<f32>(0.0)) {
        return true;
    }
    return is_sharp(hit(nearest[0])) && triangle_around(kept, max_edge, anchor, edge_shift(kept));
}

// `coverage::edge_shift`: the query moved towards the nearest sample by `EDGE_SLACK` times
// that sample's distance to the next nearest (at most onto it); none, (0, 0), when undefined.
fn edge_shift(kept: u32) -> vec2<f32> {
    let a = hit(nearest[0]);
    let pa = vec2<f32>(a.dx, a.dy);
    var spacing2 = 3.4e38;
    for (var i = 1u; i < kept; i += 1u) {
        let h = hit(nearest[i]);
        spacing2 = min(spacing2, dist2(pa, vec2<f32>(h.dx, h.dy)));
    }
    let distance = sqrt(a.d2);
    if !(distance > 0.0 && spacing2 < 3.4e38) {
        return vec2<f32>(0.0);
    }
    let step = min(EDGE_SLACK * sqrt(spacing2), distance) / distance;
    return pa * step;
}

// `coverage::triangle_around`: a triangle of the `kept` nearest samples contains the point
// `at` (an offset from the query).
fn triangle_around(kept: u32, max_edge: f32, anchor: f32, at: vec2<f32>) -> bool {
    let e2 = max_edge * max_edge;
    let a2 = anchor * anchor;
    for (var i = 0u; i < kept; i += 1u) {
        let a = hit(nearest[i]);
        if a.d2 > a2 {
            break;
        }
        let pa = vec2<f32>(a.dx, a.dy) - at;
        for (var j = i + 1u; j < kept; j += 1u) {
            let b = hit(nearest[j]);
            let pb = vec2<f32>(b.dx, b.dy) - at;
            if dist2(pa, pb) > e2 {
                continue;
            }
            for (var k = j + 1u; k < kept; k += 1u) {
                let c = hit(nearest[k]);
                let pc = vec2<f32>(c.dx, c.dy) - at;
                if dist2(pa, pc) <= e2 && dist2(pb, pc) <= e2 && contains_origin(pa, pb, pc) {
                    return true;
                }
            }
        }
    }
    return false;
}

fn covers(src: Source, start: u32, end: u32, radius: f32, outside: u32) -> bool {
    return fills_quadrants(start, end, outside)
        || covering_triangle(start, end, 2.0 * radius, src.radius);
}

struct Covering {
    found: bool,
    start: u32,
    end: u32,
    radius: f32,
}

// `location::cover_with`: the surface covering `q`, after regathers at doubled radii.
fn cover(src: Source, q: Location) -> Covering {
    var radius = src.radius;
    gather(src, q, radius);
    for (var round = 0u; round <= params.max_doublings; round += 1u) {
        if round > 0u {
            radius *= 2.0;
            gather(src, q, radius);
        }
        if overflowed {
            return Covering(false, 0u, 0u, radius);
        }
        if hit_count == 0u {
            continue;
        }
        sort_hits();
        let outside = outside_quadrants(src, q, radius);
        if round == 0u {
            let end = surface_end(src, 0u);
            if covers(src, 0u, end, radius, outside) {
                return Covering(true, 0u, end, radius);
            }
            continue;
        }
        var start = 0u;
        var last = Covering(true, 0u, 0u, radius);
        while start < hit_count {
            let end = merged_end(src, start, params.min_surface);
            if covers(src, start, end, radius, outside) {
                return Covering(true, start, end, radius);
            }
            last = Covering(true, start, end, radius);
            start = end;
        }
        if round == params.max_doublings {
            return last;
        }
    }
    return Covering(false, 0u, 0u, radius);
}

// ---- Filter -----------------------------------------------------------------------------------

fn colour(src: Source, channel: u32, slot: u32) -> vec3<f32> {
    let p = 6u + 3u * channel;
    return vec3<f32>(plane(src, p, slot), plane(src, p + 1u, slot), plane(src, p + 2u, slot));
}

fn reach_of(h: Hit) -> f32 {
    return abs(h.coc) + 0.5 * (abs(h.mx) + abs(h.my));
}

// `SharpIndex::footprint`: (rgb, weight), weight < 0 for none.
fn footprint(src: Source, channel: u32, c: Covering, q: Location) -> vec4<f32> {
    var farthest = 0.0;
    for (var i = c.start; i < c.end; i += 1u) {
        let r = reach_of(hit(i));
        if !(r < SHARP_REACH) {
            return vec4<f32>(-1.0);
        }
        farthest = max(farthest, r);
    }
    let weight = 1.0 - farthest / SHARP_REACH;
    if q.x < 0.0 || q.y < 0.0 {
        return vec4<f32>(-1.0);
    }
    let px = u32(q.x);
    let py = u32(q.y);
    if f32(px) >= src.width || f32(py) >= src.height {
        return vec4<f32>(-1.0);
    }
    if px < src.sharp_x || py < src.sharp_y || px - src.sharp_x >= src.sharp_w
        || py - src.sharp_y >= src.sharp_h {
        return vec4<f32>(-1.0);
    }
    var lo = 3.4028235e38;
    var hi = 0.0;
    for (var i = c.start; i < c.end; i += 1u) {
        let w = hit(i).w;
        lo = min(lo, w);
        hi = max(hi, w);
    }
    let margin = SHARP_DEPTH_TOLERANCE * hi + (hi - lo);
    lo = lo - margin;
    hi = hi + margin;
    let query = SharpQuery(q.x, q.y, i32(px), i32(py), lo, hi,
        src.offsets_base + channel * (src.sharp_w * src.sharp_h + 1u));
    // `SharpIndex::support`.
    var nearest = array<f32, SHARP_NEIGHBOURS>(3.4028235e38);
    var searched = Pixels(0, -1, 0, -1);
    var wanted = pixels_within(src, query, 0.0);
    for (var round = 0; round <= 2 * SHARP_MAX_SUPPORT; round += 1) {
        for (var y = wanted.y0; y <= wanted.y1; y += 1) {
            for (var x = wanted.x0; x <= wanted.x1; x += 1) {
                if holds(searched, x, y) {
                    continue;
                }
                let range = sharp_range(src, query, x, y);
                for (var e = range.x; e < range.y; e += 1u) {
                    let entry = entries[2u * e];
                    if entry.x < query.lo || entry.x > query.hi {
                        continue;
                    }
                    let d2 = sharp_distance2(query, e);
                    if d2 < nearest[SHARP_NEIGHBOURS - 1u] {
                        var at = SHARP_NEIGHBOURS - 1u;
                        while at > 0u && nearest[at - 1u] > d2 {
                            nearest[at] = nearest[at - 1u];
                            at -= 1u;
                        }
                        nearest[at] = d2;
                    }
                }
            }
        }
        searched = union_of(searched, wanted);
        let kth = nearest[SHARP_NEIGHBOURS - 1u];
        if kth < 3.4028235e38 {
            wanted = pixels_within(src, query, SHARP_SUPPORT_SCALE * sqrt(kth));
        } else {
            wanted = grown(searched, pixels_within(src, query, f32(SHARP_MAX_SUPPORT)));
        }
        if contains(searched, wanted) {
            break;
        }
    }
    var farthest_d2 = -1.0;
    for (var i = 0u; i < SHARP_NEIGHBOURS; i += 1u) {
        if nearest[i] < 3.4028235e38 {
            farthest_d2 = nearest[i];
        }
    }
    if farthest_d2 < 0.0 {
        return vec4<f32>(-1.0);
    }
    let radius = min(SHARP_SUPPORT_SCALE * sqrt(farthest_d2), f32(SHARP_MAX_SUPPORT));
    // `SharpIndex::tent`.
    let within = pixels_within(src, query, radius);
    var sum = vec3<f32>(0.0);
    var total = 0.0;
    var closest = 3.4028235e38;
    var closest_rgb = vec3<f32>(0.0);
    for (var y = within.y0; y <= within.y1; y += 1) {
        for (var x = within.x0; x <= within.x1; x += 1) {
            if !holds(searched, x, y) {
                continue;
            }
            let range = sharp_range(src, query, x, y);
            for (var e = range.x; e < range.y; e += 1u) {
                let entry = entries[2u * e];
                if entry.x < query.lo || entry.x > query.hi {
                    continue;
                }
                let d = sqrt(sharp_distance2(query, e));
                if d < closest {
                    closest = d;
                    closest_rgb = entry.yzw;
                }
                let w = 1.0 - d / radius;
                if w > 0.0 {
                    sum += w * entry.yzw;
                    total += w;
                }
            }
        }
    }
    if total > 0.0 {
        return vec4<f32>(sum / total, weight);
    }
    return vec4<f32>(closest_rgb, weight);
}

// Where the sharp filter is evaluated: the location, its pixel, the surface's depth range and
// the first offset of the quantity's sharp rectangle.
struct SharpQuery {
    x: f32,
    y: f32,
    px: i32,
    py: i32,
    lo: f32,
    hi: f32,
    offsets: u32,
}

// A rectangle of pixels, x0..=x1 by y0..=y1 (empty when x0 > x1).
struct Pixels {
    x0: i32,
    x1: i32,
    y0: i32,
    y1: i32,
}

fn is_empty(a: Pixels) -> bool {
    return a.x0 > a.x1 || a.y0 > a.y1;
}

fn holds(a: Pixels, x: i32, y: i32) -> bool {
    return x >= a.x0 && x <= a.x1 && y >= a.y0 && y <= a.y1;
}

fn contains(a: Pixels, b: Pixels) -> bool {
    return is_empty(b) || (!is_empty(a) && a.x0 <= b.x0 && b.x1 <= a.x1 && a.y0 <= b.y0
        && b.y1 <= a.y1);
}

fn union_of(a: Pixels, b: Pixels) -> Pixels {
    if is_empty(a) {
        return b;
    }
    if is_empty(b) {
        return a;
    }
    return Pixels(min(a.x0, b.x0), max(a.x1, b.x1), min(a.y0, b.y0), max(a.y1, b.y1));
}

fn grown(a: Pixels, bounds: Pixels) -> Pixels {
    return Pixels(max(a.x0 - 1, bounds.x0), min(a.x1 + 1, bounds.x1), max(a.y0 - 1, bounds.y0),
        min(a.y1 + 1, bounds.y1));
}

// `SharpIndex::pixels_within`.
fn pixels_within(src: Source, q: SharpQuery, radius: f32) -> Pixels {
    let x0 = max(clamp(i32(floor(q.x - radius)), q.px - SHARP_MAX_SUPPORT, q.px), 0);
    let x1 = min(clamp(i32(floor(q.x + radius)), q.px, q.px + SHARP_MAX_SUPPORT),
        i32(src.width) - 1);
    let y0 = max(clamp(i32(floor(q.y - radius)), q.py - SHARP_MAX_SUPPORT, q.py), 0);
    let y1 = min(clamp(i32(floor(q.y + radius)), q.py, q.py + SHARP_MAX_SUPPORT),
        i32(src.height) - 1);
    return Pixels(x0, x1, y0, y1);
}

// The entries of image pixel (x, y), which lies in the source's sharp rectangle.
fn sharp_range(src: Source, q: SharpQuery, x: i32, y: i32) -> vec2<u32> {
    let pixel = u32(y - i32(src.sharp_y)) * src.sharp_w + u32(x - i32(src.sharp_x));
    return vec2<u32>(offsets[q.offsets + pixel], offsets[q.offsets + pixel + 1u]);
}

fn sharp_distance2(q: SharpQuery, e: u32) -> f32 {
    let p = entries[2u * e + 1u];
    let dx = p.x - q.x;
    let dy = p.y - q.y;
    return dx * dx + dy * dy;
}

// `filter::tent`, the nearest sample's value where no sample has weight.
fn tent(src: Source, channel: u32, c: Covering) -> vec3<f32> {
    let inv = 1.0 / c.radius;
    var sum = vec3<f32>(0.0);
    var total = 0.0;
    for (var i = c.start; i < c.end; i += 1u) {
        let h = hit(i);
        let weight = 1.0 - sqrt(h.d2) * inv;
        if weight > 0.0 {
            sum += weight * colour(src, channel, h.index);
            total += weight;
        }
    }
    if total > 0.0 {
        return sum / total;
    }
    var best = c.start;
    for (var i = c.start + 1u; i < c.end; i += 1u) {
        let a = hit(i);
        let b = hit(best);
        if a.d2 < b.d2 || (a.d2 == b.d2 && a.index < b.index) {
            best = i;
        }
    }
    return colour(src, channel, hit(best).index);
}

// `Covering::filter` of quantity `channel`.
fn filtered(src: Source, channel: u32, c: Covering, q: Location) -> vec3<f32> {
    let f = footprint(src, channel, c, q);
    if f.w >= 1.0 {
        return f.xyz;
    }
    if f.w >= 0.0 {
        let t = tent(src, channel, c);
        return f.w * f.xyz + (1.0 - f.w) * t;
    }
    return tent(src, channel, c);
}

// `location::reconstruct_location`.
fn reconstruct(src: Source, q: Location) -> vec3<f32> {
    let c = cover(src, q);
    if !c.found {
        return vec3<f32>(0.0);
    }
    return filtered(src, 0u, c, q);
}

// ---- Soft shadows -----------------------------------------------------------------------------

fn light_point(u: f32, v: f32) -> vec3<f32> {
    let a = 0.5 * (u + 1.0);
    let b = 0.5 * (v + 1.0);
    return params.light_corner.xyz + a * params.light_edge_u.xyz + b * params.light_edge_v.xyz;
}

// `AreaLight::mean_geometry`, the angles of Lambert's formula from atan2 (the same angle as the
// arc cosine of the clamped cosine).
fn mean_geometry(p: vec3<f32>, n: vec3<f32>) -> f32 {
    if dot(p - params.light_centre.xyz, params.light_n.xyz) <= 0.0 {
        return 0.0;
    }
    var corners = array<vec3<f32>, 4>(
        light_point(-1.0, -1.0) - p,
        light_point(1.0, -1.0) - p,
        light_point(1.0, 1.0) - p,
        light_point(-1.0, 1.0) - p,
    );
    var polygon: array<vec3<f32>, 5>;
    var count = 0u;
    for (var i = 0u; i < 4u; i += 1u) {
        let a = corners[i];
        let b = corners[(i + 1u) % 4u];
        let da = dot(n, a);
        let db = dot(n, b);
        if da >= 0.0 {
            polygon[count] = a;
            count += 1u;
        }
        if (da >= 0.0) != (db >= 0.0) {
            let s = da / (da - db);
            polygon[count] = a + s * (b - a);
            count += 1u;
        }
    }
    if count < 3u {
        return 0.0;
    }
    var sum = 0.0;
    for (var i = 0u; i < count; i += 1u) {
        let a = polygon[i];
        let b = polygon[(i + 1u) % count];
        let ua = a / length(a);
        let ub = b / length(b);
        let edge_normal = cross(ua, ub);
        let sine = length(edge_normal);
        if sine > 0.0 {
            let angle = atan2(sine, dot(ua, ub));
            sum += angle * dot(n, edge_normal) / sine;
        }
    }
    return abs(0.5 * sum) / params.light_lens.z;
}

fn geometry(p: vec3<f32>, n: vec3<f32>, q: vec3<f32>) -> f32 {
    let d = q - p;
    let d2 = dot(d, d);
    let cos_surface = dot(n, d);
    let cos_light = -dot(params.light_n.xyz, d);
    if cos_surface <= 0.0 || cos_light <= 0.0 || d2 <= 0.0 {
        return 0.0;
    }
    return cos_surface * cos_light / (d2 * d2);
}

fn light_weight(p: vec3<f32>, normal: vec3<f32>, lu: f32, lv: f32) -> f32 {
    let len = sqrt(dot(normal, normal));
    if !(len > 0.0) {
        return 1.0;
    }
    let n = normal / len;
    let mean = mean_geometry(p, n);
    if !(mean > 0.0) {
        return 0.0;
    }
    return geometry(p, n, light_point(lu, lv)) / mean;
}

fn lit_fraction(receiver: f32, mean: f32, square: f32) -> f32 {
    let tolerance = SHADOW_DEPTH_TOLERANCE * receiver;
    let gap = receiver - mean;
    if gap <= tolerance {
        return 1.0;
    }
    let occluder = (receiver * receiver - square) / gap - receiver;
    let depth_gap = receiver - occluder;
    if !(depth_gap > tolerance) {
        return 1.0;
    }
    return clamp(1.0 - gap / depth_gap, 0.0, 1.0);
}

// `ShadowReconstructor::visibility`.
fn visibility(p: vec3<f32>, lu: f32, lv: f32, t: f32) -> f32 {
    let d = p - params.light_centre.xyz;
    let x = dot(d, params.light_eu.xyz);
    let y = dot(d, params.light_ev.xyz);
    let z = dot(d, params.light_n.xyz);
    if !(z > 0.0) {
        return 0.0;
    }
    let gx = params.light_grid.x * (x / z - params.light_grid.z);
    let gy = params.light_grid.y * (y / z - params.light_grid.w);
    let slope = params.light_lens.x / z + params.light_lens.y;
    let q = Location(gx + slope * lu, gy + slope * lv, lu, lv, t);
    let src = params.light;
    if !(q.x >= 0.0 && q.x < src.width && q.y >= 0.0 && q.y < src.height) {
        return 1.0;
    }
    let m = visible_depth_moments(src, q);
    return lit_fraction(z, m.x, m.y);
}

// `shadow::hidden_from`: whether hit `h` lies within `sqrt(reach2)` of one of the hits
// `start..end` before it that is nearer the light by the depth tolerance.
fn hidden_from(h: Hit, start: u32, end: u32, reach2: f32) -> bool {
    let depth = h.w * (1.0 - SHADOW_DEPTH_TOLERANCE);
    for (var i = start; i < end; i += 1u) {
        let o = hit(i);
        if !(o.w < depth) {
            return false;
        }
        if dist2(vec2<f32>(o.dx, o.dy), vec2<f32>(h.dx, h.dy)) < reach2 {
            return true;
        }
    }
    return false;
}

// `ShadowReconstructor::visible_depth_moments`.
fn visible_depth_moments(src: Source, q: Location) -> vec2<f32> {
    let c = cover(src, q);
    if !c.found {
        return vec2<f32>(0.0);
    }
    let reach = SHADOW_HIDING_REACH * src.radius;
    let inv = 1.0 / c.radius;
    var sum = vec2<f32>(0.0);
    var total = 0.0;
    var any_hidden = false;
    for (var k = c.start; k < c.end; k += 1u) {
        let h = hit(k);
        let weight = 1.0 - sqrt(h.d2) * inv;
        if weight <= 0.0 {
            continue;
        }
        if hidden_from(h, c.start, k, reach * reach) {
            any_hidden = true;
            continue;
        }
        sum += weight * colour(src, 0u, h.index).xy;
        total += weight;
    }
    if any_hidden && total > 0.0 {
        return sum / total;
    }
    return filtered(src, 0u, c, q).xy;
}

// `ShadowReconstructor::reconstruct_location`.
fn reconstruct_shadowed(q: Location, lu: f32, lv: f32) -> vec3<f32> {
    let src = params.camera;
    let c = cover(src, q);
    if !c.found {
        return vec3<f32>(0.0);
    }
    let indirect = filtered(src, 1u, c, q);
    let direct = filtered(src, 0u, c, q);
    if all(direct <= vec3<f32>(0.0)) {
        return indirect;
    }
    let total = direct.x + direct.y + direct.z;
    var position = filtered(src, 2u, c, q) / total;
    if params.velocity != 0u {
        let v = filtered(src, 4u, c, q);
        position += (q.t - 0.5) * v / total;
    }
    let normal = filtered(src, 3u, c, q);
    let weight = light_weight(position, normal, lu, lv);
    if !(weight > 0.0) {
        return indirect;
    }
    let lit = visibility(position, lu, lv, q.t);
    return indirect + lit * weight * direct;
}

// ---- Locations --------------------------------------------------------------------------------

fn hash_u32(value: u32) -> u32 {
    var x = value;
    x ^= x >> 16u;
    x *= 0x21f0aaadu;
    x ^= x >> 15u;
    x *= 0x735a2d97u;
    x ^= x >> 15u;
    return x;
}

fn hash_step(h: u32, w: u32) -> u32 {
    return hash_u32(h ^ (w + 0x7f4a7c15u + (h << 6u)));
}

fn hash2(a: u32, b: u32) -> u32 {
    return hash_step(hash_step(0x9e3779b9u, a), b);
}

fn hash4(a: u32, b: u32, c: u32, d: u32) -> u32 {
    return hash_step(hash_step(hash2(a, b), c), d);
}

fn owen_hash(reversed: u32, seed: u32) -> u32 {
    var x = reversed + seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

fn bits_to_unit(bits: u32) -> f32 {
    return f32(bits >> 8u) * (1.0 / 16777216.0);
}

fn square_to_disk(a: f32, b: f32) -> vec2<f32> {
    let sx = 2.0 * a - 1.0;
    let sy = 2.0 * b - 1.0;
    if sx == 0.0 && sy == 0.0 {
        return vec2<f32>(0.0);
    }
    var r: f32;
    var theta: f32;
    if abs(sx) > abs(sy) {
        r = sx;
        theta = FRAC_PI_4 * (sy / sx);
    } else {
        r = sy;
        theta = FRAC_PI_2 - FRAC_PI_4 * (sx / sy);
    }
    return clamp(vec2<f32>(r * cos(theta), r * sin(theta)), vec2<f32>(-1.0), vec2<f32>(1.0));
}

// `Pattern::location`: location `index` of pixel (px, py).
fn pattern_location(px: u32, py: u32, index: u32) -> Location {
    let seed = hash4(px, py, params.seed, LOCATION_STREAM);
    let hashed = owen_hash(reverseBits(index), hash_u32(seed));
    var bits: array<u32, 5>;
    for (var dim = 0u; dim < 5u; dim += 1u) {
        let table = dim * 1024u;
        let reversed = tables[table + (hashed & 0xffu)]
            ^ tables[table + 256u + ((hashed >> 8u) & 0xffu)]
            ^ tables[table + 512u + ((hashed >> 16u) & 0xffu)]
            ^ tables[table + 768u + (hashed >> 24u)];
        bits[dim] = reverseBits(owen_hash(reversed, hash2(seed, dim)));
    }
    let x = f32(px) + bits_to_unit(bits[0]);
    let y = f32(py) + bits_to_unit(bits[1]);
    if params.has_at != 0u {
        return Location(x, y, params.at_u, params.at_v, params.at_t);
    }
    let uv = square_to_disk(bits_to_unit(bits[2]), bits_to_unit(bits[3]));
    return Location(x, y, uv.x, uv.y, bits_to_unit(bits[4]));
}

fn sobol_bits(index: u32, dim: u32) -> u32 {
    var result = 0u;
    var i = index;
    var bit = 0u;
    while i != 0u {
        if (i & 1u) != 0u {
            result ^= tables[SOBOL_DIRECTIONS + dim * 32u + bit];
        }
        i >>= 1u;
        bit += 1u;
    }
    return result;
}

fn owen_scramble(x: u32, seed: u32) -> u32 {
    return reverseBits(owen_hash(reverseBits(x), seed));
}

// `sampling::sample`.
fn sample(index: u32, dim: u32, seed: u32) -> f32 {
    let shuffled = owen_scramble(index, hash_u32(seed));
    return bits_to_unit(owen_scramble(sobol_bits(shuffled, dim), hash2(seed, dim)));
}

fn pixel_coordinate(pixel: u32, offset: f32) -> f32 {
    let end = f32(pixel + 1u);
    let largest_inside = bitcast<f32>(bitcast<u32>(end) - 1u);
    return min(f32(pixel) + offset, largest_inside);
}

// The value of location `id` of the tile (pixel id / rps, index id % rps).
fn locate_one(id: u32) -> vec3<f32> {
    let pixel = id / params.rps;
    let index = id % params.rps;
    let px = params.rect_x + pixel % params.rect_w;
    let py = params.rect_y + pixel / params.rect_w;
    if params.shadows == 0u {
        return reconstruct(params.camera, pattern_location(px, py, index));
    }
    let seed = hash4(px, py, params.seed, SHADOW_STREAM);
    var u: f32;
    var v: f32;
    var t: f32;
    if params.has_at != 0u {
        u = params.at_u;
        v = params.at_v;
        t = params.at_t;
    } else {
        let uv = square_to_disk(sample(index, 2u, seed), sample(index, 3u, seed));
        u = uv.x;
        v = uv.y;
        t = sample(index, 4u, seed);
    }
    let q = Location(
        pixel_coordinate(px, sample(index, 0u, seed)),
        pixel_coordinate(py, sample(index, 1u, seed)),
        u,
        v,
        t,
    );
    let lu = 2.0 * sample(index, 5u, seed) - 1.0;
    let lv = 2.0 * sample(index, 6u, seed) - 1.0;
    return reconstruct_shadowed(q, lu, lv);
}

fn invocation(group: vec3<u32>, local: u32) -> u32 {
    return (group.y * params.groups_x + group.x) * 64u + local;
}

@compute @workgroup_size(64)
fn locate(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let id = params.first + invocation(group, local);
    if id >= params.count {
        return;
    }
    overflowed = false;
    let value = locate_one(id);
    if overflowed {
        let at = atomicAdd(&counts[0], 1u);
        if at < params.queue_cap {
            queue[at] = id;
        }
        values[id] = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    } else {
        values[id] = vec4<f32>(value, 0.0);
    }
}

@compute @workgroup_size(64)
fn reduce(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let pixel = invocation(group, local);
    if pixel >= params.rect_w * params.rect_h {
        return;
    }
    let first = pixel * params.rps;
    let half = max(params.rps / 2u, 1u);
    var sum = vec3<f32>(0.0);
    var half_sum = vec3<f32>(0.0);
    for (var i = 0u; i < params.rps; i += 1u) {
        sum += values[first + i].xyz;
        if i < half {
            half_sum += values[first + i].xyz;
        }
    }
    let n = f32(params.rps);
    let mean = sum / n;
    var spread = 0.0;
    for (var i = 0u; i < params.rps; i += 1u) {
        let d = values[first + i].xyz - mean;
        spread += d.x * d.x + d.y * d.y + d.z * d.z;
    }
    var variance = 0.0;
    if params.rps > 1u {
        variance = spread / (3.0 * n * (n - 1.0));
    }
    estimates[2u * pixel] = vec4<f32>(mean, variance);
    estimates[2u * pixel + 1u] = vec4<f32>(half_sum / f32(half), 0.0);
}

// The slots location i gathers, for tests of the gather against the CPU's: the location and
// radius from values[2 i] (x, y, u, v) and values[2 i + 1] (t, radius); the number of hits to
// estimates[i].x (or -1 past LOCAL_CAP), their slots to queue[LOCAL_CAP i ..].
@compute @workgroup_size(64)
fn gather_slots(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = invocation(group, local);
    if i >= params.count {
        return;
    }
    let a = values[2u * i];
    let b = values[2u * i + 1u];
    overflowed = false;
    gather(params.camera, Location(a.x, a.y, a.z, a.w, b.x), b.y);
    if overflowed {
        estimates[i] = vec4<f32>(-1.0);
        return;
    }
    estimates[i] = vec4<f32>(f32(hit_count), 0.0, 0.0, 0.0);
    for (var j = 0u; j < hit_count; j += 1u) {
        queue[LOCAL_CAP * i + j] = hit(j).index;
    }
}
