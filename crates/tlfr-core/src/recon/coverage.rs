//! Coverage: whether an apparent surface covers the query location.
//!
//! No geometry survives in the samples, so a surface covers the location when some triangle
//! of its reprojected samples contains it. Triangles must be small (every edge at most twice
//! the gather radius) and anchored near the query (a vertex within the base radius), so that
//! a surface seen only beyond a gap does not claim the location. A surface with samples in
//! all four quadrants around the query covers it at once.
//!
//! The triangles of a surface end at its outermost samples, short of its edge by about half
//! their spacing. A blurred surface's samples, reprojected from many lens positions, lie
//! densely; a sharp surface's are the pixels' own samples, and the strip its triangles miss
//! would go to the surface behind. A surface whose sample nearest the query is sharp
//! therefore also covers the query when the query, moved towards that sample by
//! [`EDGE_SLACK`] times the sample's distance to the next one, lies in one of its triangles.

use super::gather::Hit;
use super::sharp::is_sharp;

/// At most this many of a surface's samples nearest the query take part in triangle tests.
pub const MAX_TRIANGLE_VERTICES: usize = 12;

/// How far a sharp surface's triangle test moves the query towards the nearest sample, in
/// units of that sample's distance to the next nearest of the tested samples. Chosen on
/// `defocus_spheres` and `defocus_pebbles` among 0.25, 0.5, 0.75 and 1.
pub const EDGE_SLACK: f32 = 0.5;

/// Bit of the quadrant `(dx >= 0) | (dy >= 0) << 1` of an offset from the query.
#[inline]
fn quadrant(dx: f32, dy: f32) -> u8 {
    1 << ((dx >= 0.0) as u8 | (((dy >= 0.0) as u8) << 1))
}

/// The quadrants around `(x, y)` that reach outside the `width` x `height` image within
/// `radius`: no sample can lie there, so they count as filled.
pub fn outside_quadrants(x: f32, y: f32, radius: f32, width: f32, height: f32) -> u8 {
    let mut mask = 0;
    if x < radius {
        mask |= quadrant(-1.0, -1.0) | quadrant(-1.0, 1.0);
    }
    if x > width - radius {
        mask |= quadrant(1.0, -1.0) | quadrant(1.0, 1.0);
    }
    if y < radius {
        mask |= quadrant(-1.0, -1.0) | quadrant(1.0, -1.0);
    }
    if y > height - radius {
        mask |= quadrant(-1.0, 1.0) | quadrant(1.0, 1.0);
    }
    mask
}

/// Whether samples lie in all four quadrants around the query, quadrants in `prefilled`
/// (outside the image) counting as filled.
#[inline]
pub fn fills_quadrants(surface: &[Hit], prefilled: u8) -> bool {
    let mut mask = prefilled;
    if mask == 15 {
        return true;
    }
    for h in surface {
        mask |= quadrant(h.dx, h.dy);
        if mask == 15 {
            return true;
        }
    }
    false
}

/// Whether the triangle of offsets `a`, `b`, `c` (query at the origin) contains the origin,
/// boundary included.
#[inline]
pub fn contains_origin(a: (f32, f32), b: (f32, f32), c: (f32, f32)) -> bool {
    let ab = a.0 * b.1 - a.1 * b.0;
    let bc = b.0 * c.1 - b.1 * c.0;
    let ca = c.0 * a.1 - c.1 * a.0;
    (ab >= 0.0 && bc >= 0.0 && ca >= 0.0) || (ab <= 0.0 && bc <= 0.0 && ca <= 0.0)
}

/// The vertices (indices into `surface`) of a triangle that covers the query, if any: every
/// edge at most `max_edge`, a vertex within `anchor` of the query. Only the
/// [`MAX_TRIANGLE_VERTICES`] samples nearest the query are tried; `nearest` is scratch space.
/// Where the sample nearest the query is sharp, a triangle that holds the query moved by the
/// [`EDGE_SLACK`] covers too.
#[inline(always)]
pub fn covering_triangle(
    surface: &[Hit],
    max_edge: f32,
    anchor: f32,
    nearest: &mut Vec<u16>,
) -> Option<[usize; 3]> {
    if surface.len() < 3 {
        return None;
    }
    nearest.clear();
    nearest.extend(0..surface.len().min(u16::MAX as usize) as u16);
    let keep = nearest.len().min(MAX_TRIANGLE_VERTICES);
    if nearest.len() > keep {
        nearest.select_nth_unstable_by(keep, |&a, &b| {
            surface[a as usize].d2.total_cmp(&surface[b as usize].d2)
        });
        nearest.truncate(keep);
    }
    nearest.sort_unstable_by(|&a, &b| surface[a as usize].d2.total_cmp(&surface[b as usize].d2));
    let found = triangle_around(surface, nearest, max_edge, anchor, (0.0, 0.0));
    if found.is_some() || !is_sharp(&surface[nearest[0] as usize]) {
        return found;
    }
    let shift = edge_shift(surface, nearest)?;
    triangle_around(surface, nearest, max_edge, anchor, shift)
}

/// The query moved towards the nearest of the `nearest` samples (sorted by distance) by
/// [`EDGE_SLACK`] times that sample's distance to the next nearest of them, at most onto it.
#[inline(always)]
fn edge_shift(surface: &[Hit], nearest: &[u16]) -> Option<(f32, f32)> {
    let (&first, rest) = nearest.split_first()?;
    let a = &surface[first as usize];
    let spacing2 = rest
        .iter()
        .map(|&i| {
            let h = &surface[i as usize];
            (h.dx - a.dx).powi(2) + (h.dy - a.dy).powi(2)
        })
        .fold(f32::INFINITY, f32::min);
    let distance = a.d2.sqrt();
    if !(distance > 0.0 && spacing2.is_finite()) {
        return None;
    }
    let step = (EDGE_SLACK * spacing2.sqrt()).min(distance) / distance;
    Some((a.dx * step, a.dy * step))
}

/// The first triangle of the `nearest` samples (sorted by distance from the query) that
/// contains the point `at` (an offset from the query), every edge at most `max_edge` and
/// its nearest vertex within `anchor` of the query.
#[inline(always)]
fn triangle_around(
    surface: &[Hit],
    nearest: &[u16],
    max_edge: f32,
    anchor: f32,
    at: (f32, f32),
) -> Option<[usize; 3]> {
    let e2 = max_edge * max_edge;
    let a2 = anchor * anchor;
    let point = |i: u16| (surface[i as usize].dx - at.0, surface[i as usize].dy - at.1);
    let dist2 = |p: (f32, f32), q: (f32, f32)| (p.0 - q.0).powi(2) + (p.1 - q.1).powi(2);
    // Sorted by distance, so the first vertex of a triangle is its nearest: the anchor test
    // needs only it.
    for (i, &a) in nearest.iter().enumerate() {
        if surface[a as usize].d2 > a2 {
            break;
        }
        let pa = point(a);
        for (j, &b) in nearest.iter().enumerate().skip(i + 1) {
            let pb = point(b);
            if dist2(pa, pb) > e2 {
                continue;
            }
            for &c in &nearest[j + 1..] {
                let pc = point(c);
                if dist2(pa, pc) <= e2 && dist2(pb, pc) <= e2 && contains_origin(pa, pb, pc) {
                    return Some([a as usize, b as usize, c as usize]);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(dx: f32, dy: f32) -> Hit {
        Hit {
            index: 0,
            dx,
            dy,
            d2: dx * dx + dy * dy,
            w: 1.0,
            coc: 0.0,
            mx: 0.0,
            my: 0.0,
        }
    }

    #[test]
    fn triangle_containment() {
        assert!(contains_origin((1.0, 0.0), (-1.0, 1.0), (-1.0, -1.0)));
        assert!(contains_origin((-1.0, -1.0), (-1.0, 1.0), (1.0, 0.0)));
        assert!(!contains_origin((1.0, 0.2), (2.0, 1.0), (1.0, 1.0)));
        // On an edge counts as inside.
        assert!(contains_origin((-1.0, 0.0), (1.0, 0.0), (0.0, 1.0)));
    }

    #[test]
    fn quadrants() {
        let three = [hit(0.1, 0.1), hit(-0.1, 0.1), hit(-0.1, -0.1)];
        assert!(!fills_quadrants(&three, 0));
        // The missing quadrant (dx >= 0, dy < 0) is outside the image's top edge.
        let top = outside_quadrants(5.0, 0.2, 0.5, 10.0, 10.0);
        assert!(fills_quadrants(&three, top));
        assert!(!fills_quadrants(
            &three,
            outside_quadrants(0.2, 5.0, 0.5, 10.0, 10.0)
        ));
        let four = [
            hit(0.1, 0.1),
            hit(-0.1, 0.1),
            hit(-0.1, -0.1),
            hit(0.2, -0.3),
        ];
        assert!(fills_quadrants(&four, 0));
    }

    #[test]
    fn covering_triangle_respects_edges_and_anchor() {
        let mut scratch = Vec::new();
        let surface = [
            hit(0.4, 0.0),
            hit(-0.4, 0.4),
            hit(-0.4, -0.4),
            hit(3.0, 3.0),
        ];
        let tri = covering_triangle(&surface, 1.0, 0.5, &mut scratch).unwrap();
        let mut sorted = tri;
        sorted.sort();
        assert_eq!(sorted, [0, 1, 2]);
        // Edges too long.
        assert_eq!(covering_triangle(&surface, 0.7, 0.5, &mut scratch), None);
        // No vertex near enough.
        assert_eq!(covering_triangle(&surface, 1.0, 0.3, &mut scratch), None);
        // A surface entirely on one side never covers.
        let side = [hit(0.4, 0.0), hit(0.5, 0.4), hit(0.3, -0.4)];
        assert_eq!(covering_triangle(&side, 2.0, 1.0, &mut scratch), None);
    }

    #[test]
    fn a_sharp_surface_covers_the_strip_along_its_edge() {
        let mut scratch = Vec::new();
        // Samples 0.5 px apart from x = 0.25 on: the query at x = 0 lies in the strip their
        // triangles miss, the query at x = -0.3 beyond it.
        let grid = |offset: f32, coc: f32| -> Vec<Hit> {
            let mut hits = Vec::new();
            for x in [0.25, 0.75] {
                for y in [-0.5, 0.0, 0.5] {
                    hits.push(Hit {
                        coc,
                        ..hit(x + offset, y)
                    });
                }
            }
            hits
        };
        assert!(covering_triangle(&grid(0.0, 0.0), 1.0, 1.0, &mut scratch).is_some());
        assert_eq!(
            covering_triangle(&grid(0.3, 0.0), 1.0, 1.0, &mut scratch),
            None
        );
        // A blurred surface's samples are dense: its triangles end where it does.
        assert_eq!(
            covering_triangle(&grid(0.0, 1.0), 1.0, 1.0, &mut scratch),
            None
        );
    }
}
