//! Gather radius: the dispersion (largest empty circle) of the input sampling pattern.

use crate::sample::SampleBuffer;

/// Dispersion in pixels of the input pattern for 1, 2, 4, ... 256 samples per pixel.
const DISPERSION: [(u32, f32); 9] = [
    (1, 2.00),
    (2, 1.34),
    (4, 1.10),
    (8, 0.80),
    (16, 0.50),
    (32, 0.37),
    (64, 0.27),
    (128, 0.18),
    (256, 0.14),
];

/// The input rate the method assumes: mean samples per pixel rounded up to a power of two
/// (at least 1).
pub fn nominal_spp(buffer: &SampleBuffer) -> u32 {
    nominal_spp_of(buffer.width, buffer.height, buffer.len() as u64)
}

/// [`nominal_spp`] of a `width` x `height` buffer of `samples` samples.
pub fn nominal_spp_of(width: u32, height: u32, samples: u64) -> u32 {
    let pixels = (width as u64 * height as u64).max(1);
    let mean = samples.div_ceil(pixels).max(1);
    u32::try_from(mean.next_power_of_two()).unwrap_or(1 << 31)
}

/// The gather radius in pixels for `spp` samples per pixel (a power of two).
///
/// Rates beyond the table keep shrinking as `1 / sqrt(spp)`, as dispersion does.
pub fn dispersion(spp: u32) -> f32 {
    match DISPERSION.iter().find(|(rate, _)| *rate >= spp) {
        Some(&(_, radius)) => radius,
        None => {
            let (last_rate, last_radius) = DISPERSION[DISPERSION.len() - 1];
            last_radius * (last_rate as f32 / spp as f32).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::sample::Sample;

    #[test]
    fn table_values_and_extrapolation() {
        assert_eq!(dispersion(1), 2.0);
        assert_eq!(dispersion(4), 1.1);
        assert_eq!(dispersion(16), 0.5);
        assert_eq!(dispersion(256), 0.14);
        assert!((dispersion(1024) - 0.07).abs() < 1e-6);
    }

    #[test]
    fn spp_is_mean_rounded_up_to_power_of_two() {
        let mut buffer = SampleBuffer::new(2, 2, Camera::default());
        buffer.samples = vec![Sample::default(); 4 * 3];
        assert_eq!(nominal_spp(&buffer), 4);
        buffer.samples.push(Sample::default());
        assert_eq!(nominal_spp(&buffer), 4);
        buffer.samples = vec![Sample::default(); 4 * 5];
        assert_eq!(nominal_spp(&buffer), 8);
        buffer.samples.clear();
        assert_eq!(nominal_spp(&buffer), 1);
    }
}
