//! Filtering: the colour of the covering surface at the query, from its samples.
//!
//! The method's filter is a tent of the gather radius over the covering surface's samples.

use super::gather::Hit;

/// The tent-weighted average of `colour(index)` over `surface` around the query, with
/// weights `1 - d / radius`; the nearest sample's colour when no sample has any weight.
#[inline(always)]
pub fn tent(surface: &[Hit], colour: impl Fn(u32) -> [f32; 3], radius: f32) -> [f32; 3] {
    let inv = 1.0 / radius;
    let mut sum = [0.0f32; 3];
    let mut total = 0.0f32;
    for h in surface {
        let weight = 1.0 - h.d2.sqrt() * inv;
        if weight > 0.0 {
            let rgb = colour(h.index);
            for c in 0..3 {
                sum[c] += weight * rgb[c];
            }
            total += weight;
        }
    }
    if total > 0.0 {
        sum.map(|s| s / total)
    } else {
        nearest(surface, colour)
    }
}

/// The colour of the sample of `surface` nearest the query (black for an empty surface).
pub fn nearest(surface: &[Hit], colour: impl Fn(u32) -> [f32; 3]) -> [f32; 3] {
    surface
        .iter()
        .min_by(|a, b| a.d2.total_cmp(&b.d2).then(a.index.cmp(&b.index)))
        .map_or([0.0; 3], |h| colour(h.index))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(index: u32, dx: f32) -> Hit {
        Hit {
            index,
            dx,
            dy: 0.0,
            d2: dx * dx,
            w: 1.0,
            coc: 0.0,
            mx: 0.0,
            my: 0.0,
        }
    }

    fn colours(values: &[f32]) -> impl Fn(u32) -> [f32; 3] + '_ {
        |i| [values[i as usize]; 3]
    }

    #[test]
    fn tent_weights_by_distance() {
        // Weights 0.75 and 0.25.
        let value = tent(&[hit(0, 0.25), hit(1, 0.75)], colours(&[1.0, 0.0]), 1.0);
        assert!((value[0] - 0.75).abs() < 1e-6);
    }

    #[test]
    fn no_weight_falls_back_to_nearest() {
        let value = tent(&[hit(0, 1.5), hit(1, -1.2)], colours(&[1.0, 0.5]), 1.0);
        assert_eq!(value, [0.5; 3]);
        assert_eq!(nearest(&[], colours(&[])), [0.0; 3]);
    }
}
