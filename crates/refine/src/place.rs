//! The reference's scans chosen by place: beyond the scans nearest a keyframe in time, those
//! whose view holds what the keyframe's lidar sees.
//!
//! A lidar looking down at the floor ahead sees ground that the reference, level and blind
//! below its lowest beam, passes over a second or two later and sees only from a few metres
//! away; a lidar looking forward sees a wall the reference saw from further back. The
//! reference's scans within half a second of the keyframe hold none of it (the simulated hall,
//! wheeled: 8 of 50 keyframes of the downward lidar registered). Here the reference's view is
//! learnt from its own scans (the directions its points come from, in bins of its sensor
//! frame, and the ranges they span), and each scan of the reference within the span is judged
//! by how many of the keyframe's points, placed in the world by the current guess, fall in
//! that view from where the reference was: the scans that add the most are taken, greedily,
//! until none adds a meaningful share. No scan is read to judge it; only the chosen are.

use lidarcal_core::{Pose, Vec3};

/// Azimuth bins of the view (10 deg).
const AZIMUTH_BINS: usize = 36;
/// Elevation bins of the view (2 deg, from -90 to 90 deg).
const ELEVATION_BINS: usize = 90;
/// The share of the keyframe's points a scan must add to be taken.
const MIN_GAIN: f64 = 0.03;

/// Where a lidar's points come from, in its own frame: the direction bins its points fill,
/// and the ranges between which most of them lie.
pub(crate) struct View {
    bins: Vec<bool>,
    range_m: (f64, f64),
}

fn bin(p: &Vec3) -> Option<usize> {
    let r = p.norm();
    if !(r > 1e-9) {
        return None;
    }
    let az = p.y.atan2(p.x); // -pi..pi
    let el = (p.z / r).clamp(-1.0, 1.0).asin(); // -pi/2..pi/2
    let a = (((az + std::f64::consts::PI) / std::f64::consts::TAU) * AZIMUTH_BINS as f64) as usize;
    let e = (((el + std::f64::consts::FRAC_PI_2) / std::f64::consts::PI) * ELEVATION_BINS as f64)
        as usize;
    Some(a.min(AZIMUTH_BINS - 1) * ELEVATION_BINS + e.min(ELEVATION_BINS - 1))
}

impl View {
    /// The view of a lidar from its scans' points (sensor frame); `None` without points.
    pub(crate) fn learn<'a>(scans: impl IntoIterator<Item = &'a [Vec3]>) -> Option<Self> {
        let mut filled = vec![false; AZIMUTH_BINS * ELEVATION_BINS];
        let mut ranges = Vec::new();
        for points in scans {
            for p in points {
                if let Some(b) = bin(p) {
                    filled[b] = true;
                    ranges.push(p.norm());
                }
            }
        }
        if ranges.len() < 10 {
            return None;
        }
        ranges.sort_by(f64::total_cmp);
        let at = |q: f64| ranges[((ranges.len() - 1) as f64 * q) as usize];
        // One bin either way: a ring of a sparse lidar lies on a bin's edge.
        let mut bins = filled.clone();
        for a in 0..AZIMUTH_BINS {
            for e in 0..ELEVATION_BINS {
                if !filled[a * ELEVATION_BINS + e] {
                    continue;
                }
                for de in [-1i64, 1] {
                    let e2 = e as i64 + de;
                    if (0..ELEVATION_BINS as i64).contains(&e2) {
                        bins[a * ELEVATION_BINS + e2 as usize] = true;
                    }
                }
            }
        }
        Some(Self {
            bins,
            range_m: (at(0.02), at(0.98)),
        })
    }

    /// Whether a point (sensor frame) lies in the view.
    pub(crate) fn sees(&self, p: &Vec3) -> bool {
        let r = p.norm();
        r >= self.range_m.0 && r <= self.range_m.1 && bin(p).is_some_and(|b| self.bins[b])
    }
}

/// Of `candidates` (an index and where the reference was, `world_from_a`), those to add to
/// the scans at `taken` so that the view covers the most of `points` (the keyframe's, in the
/// world), best first, at most `max`; a candidate is taken only while it adds at least
/// [`MIN_GAIN`] of the points.
pub(crate) fn chosen(
    view: &View,
    taken: &[Pose],
    candidates: &[(usize, Pose)],
    points: &[Vec3],
    max: usize,
) -> Vec<usize> {
    let seen_from = |pose: &Pose| -> Vec<bool> {
        let sensor_from_world = pose.inverse();
        points
            .iter()
            .map(|p| view.sees(&(sensor_from_world * nalgebra::Point3::from(*p)).coords))
            .collect()
    };
    let mut covered = vec![false; points.len()];
    for pose in taken {
        for (c, s) in covered.iter_mut().zip(seen_from(pose)) {
            *c |= s;
        }
    }
    let mut sights: Vec<(usize, Vec<bool>)> =
        candidates.iter().map(|(j, p)| (*j, seen_from(p))).collect();
    let need = ((MIN_GAIN * points.len() as f64).ceil() as usize).max(1);
    let mut out = Vec::new();
    while out.len() < max {
        let gain = |s: &[bool]| s.iter().zip(&covered).filter(|(s, c)| **s && !**c).count();
        let Some((i, g)) = sights
            .iter()
            .enumerate()
            .map(|(i, (_, s))| (i, gain(s)))
            .max_by_key(|(i, g)| (*g, std::cmp::Reverse(*i)))
        else {
            break;
        };
        if g < need {
            break;
        }
        let (j, s) = sights.swap_remove(i);
        for (c, s) in covered.iter_mut().zip(&s) {
            *c |= *s;
        }
        out.push(j);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    /// A level lidar blind below -15 deg and a floor patch 0.5-1 m ahead, 0.5 m below it: not in
    /// its view from where it is, in view from 3 m further on (looking back) and from 2 m
    /// behind; the scan from further on is chosen over one from where it is.
    #[test]
    fn the_scan_that_sees_the_patch_is_chosen() {
        let rings: Vec<Vec3> = (0..16)
            .flat_map(|ring| {
                let el = (-15.0 + 2.0 * ring as f64).to_radians();
                (0..360).map(move |k| {
                    let az = (k as f64).to_radians();
                    Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
                        * (1.0 + (k % 20) as f64)
                })
            })
            .collect();
        let view = View::learn([&rings[..]]).expect("a view");
        let patch: Vec<Vec3> = (0..100)
            .map(|k| Vec3::new(0.5 + 0.005 * k as f64, 0.1 * (k % 5) as f64, -0.5))
            .collect();
        let at = |x: f64| Pose::from_parts(Translation3::new(x, 0.0, 0.0), Default::default());
        assert!(patch.iter().all(|p| !view.sees(p)));
        let picked = chosen(&view, &[at(0.0)], &[(7, at(0.2)), (9, at(4.0))], &patch, 4);
        assert_eq!(picked, vec![9]);
        // Nothing to add: nothing taken.
        assert!(chosen(&view, &[at(4.0)], &[(9, at(4.0))], &patch, 4).is_empty());
    }
}
