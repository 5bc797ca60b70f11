//! Pictures of point clouds: points projected onto a plane and counted per pixel, each
//! source in its colour, shaded by the count (a wall seen edge-on is dark, a scattered point
//! faint), blended where sources share a pixel; a scale bar of known length in the corner.
//! Encoded as PNG by the `png` crate.

use crate::ReportError;

/// One source's points, already projected: `(u, v)` in metres (u to the right, v up).
#[derive(Clone, Debug)]
pub struct Layer {
    /// The points.
    pub points: Vec<[f64; 2]>,
    /// Its colour.
    pub colour: [u8; 3],
}

/// The picture's frame: what region of the plane, and how wide in pixels.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Lower-left corner `(u, v)` [m].
    pub min: [f64; 2],
    /// Upper-right corner [m].
    pub max: [f64; 2],
    /// Width in pixels (the height follows the region's aspect).
    pub width_px: u32,
    /// The longest side in pixels is at most this.
    pub max_side_px: u32,
}

/// A rendered picture.
#[derive(Clone, Debug)]
pub struct Picture {
    /// The PNG.
    pub png: Vec<u8>,
    /// Its size in pixels.
    pub size: (u32, u32),
    /// Metres per pixel.
    pub metres_per_px: f64,
    /// The scale bar's length [m].
    pub scale_bar_m: f64,
}

/// The frame that holds the middle `keep` share of every layer's points along each axis,
/// padded by `pad_m`.
pub fn frame_of(layers: &[Layer], keep: f64, pad_m: f64, width_px: u32, max_side_px: u32) -> Frame {
    let mut us: Vec<f64> = Vec::new();
    let mut vs: Vec<f64> = Vec::new();
    for l in layers {
        for p in &l.points {
            if p[0].is_finite() && p[1].is_finite() {
                us.push(p[0]);
                vs.push(p[1]);
            }
        }
    }
    let range = |v: &mut Vec<f64>| -> (f64, f64) {
        if v.is_empty() {
            return (-1.0, 1.0);
        }
        v.sort_by(f64::total_cmp);
        let cut = ((1.0 - keep.clamp(0.0, 1.0)) * 0.5 * v.len() as f64) as usize;
        let lo = v[cut.min(v.len() - 1)];
        let hi = v[(v.len() - 1 - cut.min(v.len() - 1)).max(cut.min(v.len() - 1))];
        (lo - pad_m, hi + pad_m)
    };
    let (u0, u1) = range(&mut us);
    let (v0, v1) = range(&mut vs);
    Frame {
        min: [u0, v0],
        max: [u1.max(u0 + 1e-3), v1.max(v0 + 1e-3)],
        width_px,
        max_side_px,
    }
}

/// A round length for a scale bar about a fifth of `width_m`.
fn scale_bar(width_m: f64) -> f64 {
    let target = 0.2 * width_m;
    let p = 10f64.powf(target.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .filter(|l| *l <= target)
        .fold(p, f64::max)
}

/// Render `layers` in `frame`.
pub fn render(layers: &[Layer], frame: &Frame) -> Result<Picture, ReportError> {
    let span = [frame.max[0] - frame.min[0], frame.max[1] - frame.min[1]];
    if !(span[0] > 0.0 && span[1] > 0.0) || frame.width_px == 0 {
        return Err(ReportError::Picture(format!(
            "an empty frame ({:.3} x {:.3} m, {} px)",
            span[0], span[1], frame.width_px
        )));
    }
    let mut w = frame.width_px.min(frame.max_side_px.max(16));
    let mut m_per_px = span[0] / w as f64;
    let mut h = (span[1] / m_per_px).ceil() as u32;
    if h > frame.max_side_px.max(16) {
        h = frame.max_side_px.max(16);
        m_per_px = span[1] / h as f64;
        w = (span[0] / m_per_px).ceil() as u32;
    }
    let (w, h) = (w.max(1), h.max(1));
    let n = (w * h) as usize;
    // Per pixel and layer, the count of points.
    let mut counts = vec![0u32; n * layers.len()];
    for (li, l) in layers.iter().enumerate() {
        for p in &l.points {
            let x = (p[0] - frame.min[0]) / m_per_px;
            let y = (frame.max[1] - p[1]) / m_per_px;
            if x >= 0.0 && y >= 0.0 && x < w as f64 && y < h as f64 {
                let i = y as usize * w as usize + x as usize;
                counts[i * layers.len() + li] += 1;
            }
        }
    }
    // The shade saturates at a count well above a pixel's typical one.
    let mut nonzero: Vec<u32> = counts.iter().copied().filter(|c| *c > 0).collect();
    nonzero.sort_unstable();
    let full = nonzero
        .get(nonzero.len() * 9 / 10)
        .copied()
        .unwrap_or(1)
        .max(2) as f64;
    let mut rgb = vec![255u8; n * 3];
    for i in 0..n {
        let cs = &counts[i * layers.len()..(i + 1) * layers.len()];
        let total: u32 = cs.iter().sum();
        if total == 0 {
            continue;
        }
        // Each source present counts alike, however many points it has there: a dense
        // lidar does not hide a sparse one, and a pixel both share is their blend.
        let mut mix = [0.0f64; 3];
        let present = cs.iter().filter(|c| **c > 0).count() as f64;
        for (c, l) in cs.iter().zip(layers) {
            if *c > 0 {
                for (m, v) in mix.iter_mut().zip(l.colour) {
                    *m += v as f64 / present;
                }
            }
        }
        // From a light tint at one point to the full colour at `full`.
        let a = 0.35 + 0.65 * ((total as f64).ln_1p() / full.ln_1p()).min(1.0);
        for k in 0..3 {
            rgb[i * 3 + k] = (255.0 * (1.0 - a) + mix[k] * a).round() as u8;
        }
    }
    // The scale bar: black, 4 px high, 10 px from the lower-left corner.
    let bar_m = scale_bar(span[0]);
    let bar_px = (bar_m / m_per_px).round() as u32;
    for y in h.saturating_sub(14)..h.saturating_sub(10) {
        for x in 10..(10 + bar_px).min(w) {
            let i = (y * w + x) as usize * 3;
            rgb[i..i + 3].copy_from_slice(&[0, 0, 0]);
        }
    }
    let mut png = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let mut writer = enc
            .write_header()
            .map_err(|e| ReportError::Picture(e.to_string()))?;
        writer
            .write_image_data(&rgb)
            .map_err(|e| ReportError::Picture(e.to_string()))?;
    }
    Ok(Picture {
        png,
        size: (w, h),
        metres_per_px: m_per_px,
        scale_bar_m: bar_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_is_a_png_of_the_frame_aspect() {
        let layers = vec![
            Layer {
                points: (0..1000).map(|i| [i as f64 * 0.01, 0.0]).collect(),
                colour: [255, 0, 0],
            },
            Layer {
                points: (0..1000).map(|i| [i as f64 * 0.01, 5.0]).collect(),
                colour: [0, 0, 255],
            },
        ];
        let f = frame_of(&layers, 1.0, 0.5, 400, 2000);
        let p = render(&layers, &f).unwrap();
        assert_eq!(&p.png[1..4], b"PNG");
        assert_eq!(p.size.0, 400);
        // 11 m wide, 6 m high.
        assert!(
            (p.size.1 as f64 - 400.0 * 6.0 / 10.99).abs() < 2.0,
            "{:?}",
            p.size
        );
        assert!((p.scale_bar_m - 2.0).abs() < 1e-9);
    }

    #[test]
    fn an_empty_frame_is_an_error_not_a_panic() {
        let f = Frame {
            min: [0.0, 0.0],
            max: [0.0, 1.0],
            width_px: 100,
            max_side_px: 100,
        };
        assert!(render(&[], &f).is_err());
        let f = frame_of(&[], 1.0, 0.0, 100, 100);
        assert!(render(&[], &f).is_ok());
    }

    #[test]
    fn scale_bars_are_round() {
        assert_eq!(scale_bar(10.0), 2.0);
        assert_eq!(scale_bar(60.0), 10.0);
        assert!((scale_bar(0.8) - 0.1).abs() < 1e-12);
    }
}
