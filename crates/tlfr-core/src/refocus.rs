//! Refocusing a sample buffer after the fact: new focus distance and aperture, same samples.
//!
//! A sample's pinhole position `xy - coc(w) (u, v)` depends only on its surface point, so the
//! sample seen through the same lens point under a new lens lands at
//! `xy - coc(w) (u, v) + coc'(w) (u, v)`. Replacing [`SampleBuffer::camera`] alone is not
//! enough: reconstruction pre-processes samples with the buffer's own coefficients, so the
//! samples must be moved to where the new lens puts them, as [`refocus_buffer`] does.

use crate::camera::{Camera, Refocus};
use crate::error::Result;
use crate::sample::{validate_sample, SampleBuffer};

/// Whether samples moved by [`with_camera`] from a buffer of camera `from` to camera `to`
/// stay exact samples of the new lens's light field: when only the focus changes (the same
/// C0, the lens radius times the pixel scale), each sample's ray through its lens point
/// reaches its new pixel. A new aperture moves samples to rays through other lens points,
/// which see past occluders differently, so box integration of the moved samples is then
/// biased at silhouettes (and is not blended into the reconstruction).
pub fn keeps_rays(from: &Camera, to: &Camera) -> bool {
    let (a, b) = (from.coc.c0, to.coc.c0);
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// The farthest, in pixels, that seeing `buffer`'s samples through lens `to` instead of
/// `from` moves a sample ([`with_camera`]): `|coc_to(w) - coc_from(w)|` over the samples'
/// depths, the move of a sample seen through the lens edge.
pub fn largest_shift(buffer: &SampleBuffer, from: &Camera, to: &Camera) -> f64 {
    buffer
        .samples
        .iter()
        .filter(|s| s.w > 0.0)
        .map(|s| (to.coc.coc(s.w) - from.coc.coc(s.w)).abs() as f64)
        .fold(0.0, f64::max)
}

/// The narrowest margin, in pixels, between `buffer`'s display window and the edge of the
/// film its samples cover: the guard band `tlfr render --overscan` leaves (0 without a
/// display window). Refocusing moves samples; past this margin the image's border lacks the
/// rays that would have come from beyond the film.
pub fn guard_band(buffer: &SampleBuffer) -> u32 {
    buffer.camera.display_window.map_or(0, |w| {
        let right = buffer.width.saturating_sub(w.x + w.width);
        let bottom = buffer.height.saturating_sub(w.y + w.height);
        w.x.min(w.y).min(right).min(bottom)
    })
}

/// `buffer` as seen through `camera`'s lens: every sample moved to where the new circle of
/// confusion puts it, samples that leave the image dropped (with their channel values).
pub fn with_camera(buffer: &SampleBuffer, camera: Camera) -> SampleBuffer {
    let (old, new) = (buffer.camera.coc, camera.coc);
    let mut keep = Vec::with_capacity(buffer.len());
    let mut out = SampleBuffer::new(buffer.width, buffer.height, camera);
    out.samples.reserve(buffer.len());
    for (index, sample) in buffer.samples.iter().enumerate() {
        let mut moved = *sample;
        if sample.w > 0.0 {
            let shift = (new.coc(sample.w) - old.coc(sample.w)) as f64;
            moved.x = (sample.x as f64 + shift * sample.u as f64) as f32;
            moved.y = (sample.y as f64 + shift * sample.v as f64) as f32;
        }
        if validate_sample(&moved, buffer.width, buffer.height).is_none() {
            out.samples.push(moved);
            keep.push(index);
        }
    }
    out.channels = buffer
        .channels
        .iter()
        .map(|channel| {
            let mut kept = channel.clone();
            kept.data = keep
                .iter()
                .flat_map(|&i| channel.get(i).iter().copied())
                .collect();
            kept
        })
        .collect();
    out
}

/// `buffer` refocused as `focus` asks (see [`Camera::refocused`]).
pub fn refocus_buffer(buffer: &SampleBuffer, focus: Refocus) -> Result<SampleBuffer> {
    let camera = buffer
        .camera
        .refocused(buffer.width, buffer.height, focus)?;
    Ok(with_camera(buffer, camera))
}

/// `buffer` focused at `distance`, with lens radius `aperture` when given (see
/// [`Camera::focused_at`]).
pub fn focus_buffer_at(
    buffer: &SampleBuffer,
    distance: f64,
    aperture: Option<f64>,
) -> Result<SampleBuffer> {
    let camera = buffer
        .camera
        .focused_at(buffer.width, buffer.height, distance, aperture)?;
    Ok(with_camera(buffer, camera))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::ThinLens;
    use crate::sample::{Channel, Sample};

    fn buffer() -> SampleBuffer {
        let lens = ThinLens {
            fov_y: 0.7,
            focus_distance: 5.0,
            lens_radius: 0.1,
        };
        let camera = Camera {
            coc: lens.coc(64, 64),
            thin_lens: Some(lens),
            ..Camera::default()
        };
        let mut b = SampleBuffer::new(64, 64, camera);
        let at = |x, u, w| Sample {
            x,
            y: 32.0,
            u,
            v: 0.0,
            t: 0.5,
            w,
            ..Default::default()
        };
        b.samples = vec![at(32.0, 0.5, 2.0), at(63.5, 1.0, 1.0), at(10.0, -0.5, 5.0)];
        b.channels = vec![Channel {
            name: "id".into(),
            components: 1,
            data: vec![0.0, 1.0, 2.0],
        }];
        b
    }

    #[test]
    fn samples_keep_their_pinhole_position() {
        let b = buffer();
        let out = focus_buffer_at(&b, 2.0, None).unwrap();
        let (old, new) = (b.camera.coc, out.camera.coc);
        // The first sample is now in focus: it sits at its pinhole position.
        let s = out.samples[0];
        let pinhole = b.samples[0].x - old.coc(2.0) * 0.5;
        assert!((s.x - pinhole).abs() < 1e-4 && new.coc(2.0).abs() < 1e-6);
        // The sample in focus before moves by the new CoC.
        let moved = out.samples.last().unwrap();
        assert!((moved.x - (10.0 - 0.5 * new.coc(5.0))).abs() < 1e-4);
    }

    #[test]
    fn the_largest_shift_is_the_change_of_coc_over_the_depths() {
        let b = buffer();
        let to = b.camera.focused_at(64, 64, 2.0, None).unwrap();
        let shift = |w: f32| (to.coc.coc(w) - b.camera.coc.coc(w)).abs() as f64;
        let expected = shift(1.0).max(shift(2.0)).max(shift(5.0));
        assert_eq!(largest_shift(&b, &b.camera, &to), expected);
        assert_eq!(largest_shift(&b, &b.camera, &b.camera), 0.0);
    }

    #[test]
    fn the_guard_band_is_the_display_windows_narrowest_margin() {
        let mut b = buffer();
        assert_eq!(guard_band(&b), 0);
        b.camera.display_window = Some(crate::camera::PixelWindow {
            x: 6,
            y: 5,
            width: 52,
            height: 50,
        });
        assert_eq!(guard_band(&b), 5);
    }

    #[test]
    fn samples_leaving_the_image_are_dropped_with_their_channels() {
        let b = buffer();
        let out = focus_buffer_at(&b, 1.5, None).unwrap();
        assert_eq!(out.len(), 2);
        assert_eq!(out.channels[0].data, vec![0.0, 2.0]);
        let same = refocus_buffer(
            &b,
            Refocus::Scale {
                focus_scale: 1.0,
                aperture_scale: 1.0,
            },
        )
        .unwrap();
        assert_eq!(same, b);
    }

    #[test]
    fn only_a_change_of_focus_keeps_the_samples_rays() {
        let b = buffer();
        let refocus = |focus_scale, aperture_scale| {
            let focus = Refocus::Scale {
                focus_scale,
                aperture_scale,
            };
            refocus_buffer(&b, focus).unwrap().camera
        };
        assert!(keeps_rays(&b.camera, &refocus(0.5, 1.0)));
        assert!(!keeps_rays(&b.camera, &refocus(1.0, 0.5)));
        assert!(!keeps_rays(&b.camera, &refocus(1.0, 0.0)));
    }
}
