//! Bilinear interpolation of a channel-first feature map at a continuous point.

/// Samples a `channels x height x width` feature map (row-major, row 0 at the
/// origin) at continuous pixel coordinates `(u, v)`, where pixel `(i, j)` has its
/// centre at `(i + 0.5, j + 0.5)`. Points outside are clamped to the border.
/// Writes `channels` values into `out`.
pub fn bilinear(
    features: &[f32],
    channels: usize,
    height: usize,
    width: usize,
    u: f64,
    v: f64,
    out: &mut [f32],
) {
    debug_assert_eq!(features.len(), channels * height * width);
    if width == 0 || height == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    let fx = (u - 0.5).clamp(0.0, (width - 1) as f64);
    let fy = (v - 0.5).clamp(0.0, (height - 1) as f64);
    let x0 = fx.floor() as usize;
    let y0 = fy.floor() as usize;
    let x1 = (x0 + 1).min(width - 1);
    let y1 = (y0 + 1).min(height - 1);
    let tx = (fx - x0 as f64) as f32;
    let ty = (fy - y0 as f64) as f32;
    let plane = height * width;
    for (c, o) in out.iter_mut().enumerate().take(channels) {
        let base = c * plane;
        let at = |x: usize, y: usize| features[base + y * width + x];
        let bottom = at(x0, y0) * (1.0 - tx) + at(x1, y0) * tx;
        let top = at(x0, y1) * (1.0 - tx) + at(x1, y1) * tx;
        *o = bottom * (1.0 - ty) + top * ty;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_centres_and_clamps() {
        // One channel, 2 x 2: values 0 1 / 2 3 (row 0 first).
        let f = [0.0, 1.0, 2.0, 3.0];
        let mut out = [0.0];
        bilinear(&f, 1, 2, 2, 0.5, 0.5, &mut out);
        assert_eq!(out[0], 0.0);
        bilinear(&f, 1, 2, 2, 1.0, 1.0, &mut out);
        assert!((out[0] - 1.5).abs() < 1e-6);
        bilinear(&f, 1, 2, 2, 1.5, 0.5, &mut out);
        assert!((out[0] - 1.0).abs() < 1e-6);
        bilinear(&f, 1, 2, 2, -10.0, 10.0, &mut out);
        assert!((out[0] - 2.0).abs() < 1e-6);
    }
}
