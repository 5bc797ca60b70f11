//! The evidence about one lidar's extrinsic and clock offset against the reference, each
//! piece at its time: the motion pairs (their shares of the hand-eye's normal equations,
//! [`lidarcal_handeye::shares`]) and the map's keyframes (their measurements). Any span of
//! the recording is fitted from the pieces inside it, about the whole recording's estimate.
//!
//! The state is `(x, d)`: the extrinsic (right perturbation, x y z rx ry rz) and b's clock
//! offset. A keyframe placed with the offset `d_k` measures `x Exp(j (d - d_k))` at the
//! offset `d` (`j` its offset column); a pair formed at `d_p` moves with `d - d_p` as the
//! hand-eye's joint offset step has it. Directions the whole recording held are held here
//! too, at the whole's value.

use lidarcal_core::{se3, Mat6, Mat7, Pose, Vec6, Vec7};
use lidarcal_handeye::shares::{Normal, PairShares};
use lidarcal_refine::KeyframeMeasurement;

/// Information that holds a direction [1/m^2 or 1/rad^2, 1/s^2].
const HOLD: f64 = 1e12;
/// Information that keeps the fit solvable without moving it (a std of 1 km, 1000 rad, 10 s).
const WEAK: [f64; 7] = [1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-2];
/// Median of chi-square with 6 degrees of freedom.
const CHI2_6_MEDIAN: f64 = 5.348;
/// Huber's threshold on a keyframe's scale-normalised squared residual (chi-square(6) 95%).
const HUBER_CHI2: f64 = 12.59;
/// Gauss-Newton steps of a fit at most ...
const MAX_STEPS: usize = 6;
/// ... ending when a step is below this (rad or m).
const STEP_TOLERANCE: f64 = 1e-9;
/// A span's keyframes' scale is taken from their median when at least this many.
const MIN_KEYFRAMES_FOR_SCALE: usize = 5;

/// How a pair is counted in a span.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Counted {
    /// When it lies wholly inside (estimates of a span).
    Inside,
    /// When its middle does (blocks that tile the recording).
    ByMiddle,
}

/// One lidar's evidence.
#[derive(Clone)]
pub(crate) struct Units {
    pairs: PairShares,
    spans: Vec<(f64, f64)>,
    /// The offset the pairs were formed at [s].
    pair_offset_s: f64,
    keyframes: Vec<(KeyframeMeasurement, Mat6)>,
    /// Directions held (unit, right perturbation), and whether the offset is.
    held: Vec<Vec6>,
    offset_held: bool,
    /// Those of `held` held only because the offset was (translations along the travel).
    tied: Vec<Vec6>,
    /// Whether the offset was held for want of information (not given by the user).
    pub(crate) offset_released: bool,
    /// The whole recording's estimate.
    pub(crate) x0: Pose,
    pub(crate) d0: f64,
}

/// A span's estimate.
#[derive(Clone, Debug)]
pub(crate) struct Fit {
    pub(crate) a_from_b: Pose,
    pub(crate) offset_s: f64,
    /// Its covariance as the pieces' information states it (x y z rx ry rz dt, right
    /// perturbation of `a_from_b`).
    pub(crate) covariance: Mat7,
    pub(crate) pairs: usize,
    pub(crate) keyframes: usize,
}

impl Units {
    /// The evidence: `pairs` at the offset `pair_offset_s`, the keyframes, the whole's
    /// estimate `(x0, d0)` and what it held.
    pub(crate) fn new(
        (pairs, pair_offset_s): (PairShares, f64),
        keyframes: &[KeyframeMeasurement],
        (x0, d0): (Pose, f64),
        (held, offset_held, tied): (Vec<Vec6>, bool, Vec<Vec6>),
    ) -> Self {
        let spans = pairs.spans();
        let scale = keyframe_scale(keyframes);
        let keyframes = keyframes
            .iter()
            .filter_map(|m| {
                let c = (m.covariance + m.covariance.transpose()) * (0.5 * scale);
                c.try_inverse()
                    .filter(|w| w.iter().all(|v| v.is_finite()))
                    .map(|w| (m.clone(), w))
            })
            .collect();
        Self {
            pairs,
            spans,
            pair_offset_s,
            keyframes,
            held,
            offset_held,
            tied,
            offset_released: true,
            x0,
            d0,
        }
    }

    /// The time the evidence covers [s].
    pub(crate) fn extent(&self) -> Option<(f64, f64)> {
        let times = self
            .spans
            .iter()
            .flat_map(|&(a, b)| [a, b])
            .chain(self.keyframes.iter().map(|(m, _)| m.t_s));
        times.fold(None, |acc, t| match acc {
            None => Some((t, t)),
            Some((lo, hi)) => Some((f64::min(lo, t), f64::max(hi, t))),
        })
    }

    /// The same evidence with the offset free, and the translations held only because it was
    /// (`None` where the offset was not held for that reason): where the whole recording could
    /// not tell the offset because its mount changed, each side of the change may.
    pub(crate) fn released(&self) -> Option<Units> {
        if !self.offset_held || !self.offset_released {
            return None;
        }
        let mut out = self.clone();
        out.offset_held = false;
        out.held
            .retain(|u| !self.tied.iter().any(|t| (t - u).norm() < 1e-12));
        Some(out)
    }

    /// The motion pairs' median span [s] (0 without pairs).
    pub(crate) fn median_pair_span_s(&self) -> f64 {
        let mut spans: Vec<f64> = self.spans.iter().map(|(a, b)| b - a).collect();
        if spans.is_empty() {
            return 0.0;
        }
        spans.sort_by(f64::total_cmp);
        spans[spans.len() / 2]
    }

    /// Whether the map's keyframes are among the evidence.
    pub(crate) fn has_keyframes(&self) -> bool {
        !self.keyframes.is_empty()
    }

    /// The directions the whole recording determines (an orthonormal basis, right
    /// perturbation, 6 x k) and whether it determines the offset.
    pub(crate) fn determined(&self) -> (nalgebra::DMatrix<f64>, bool) {
        let mut projector = Mat6::identity();
        for u in &self.held {
            let n = u.norm();
            if n > 0.0 {
                let v = u / n;
                projector -= v * v.transpose();
            }
        }
        let eig = nalgebra::SymmetricEigen::new(projector);
        let columns: Vec<nalgebra::DVector<f64>> = (0..6)
            .filter(|&i| eig.eigenvalues[i] > 0.5)
            .map(|i| nalgebra::DVector::from_column_slice(eig.eigenvectors.column(i).as_slice()))
            .collect();
        let basis = if columns.is_empty() {
            nalgebra::DMatrix::zeros(6, 0)
        } else {
            nalgebra::DMatrix::from_columns(&columns)
        };
        (basis, !self.offset_held)
    }

    /// The prior every span's fit carries: the held directions and offset at the whole's
    /// value, a weak pull elsewhere (information at `(x0, d0)`).
    pub(crate) fn prior(&self) -> Mat7 {
        let mut h = Mat7::from_diagonal(&Vec7::from_row_slice(&WEAK));
        for u in &self.held {
            let n = u.norm();
            if n > 0.0 {
                let v = u / n;
                let mut v7 = Vec7::zeros();
                v7.fixed_rows_mut::<6>(0).copy_from(&v);
                h += v7 * v7.transpose() * HOLD;
            }
        }
        if self.offset_held {
            h[(6, 6)] += HOLD;
        }
        h
    }

    /// The normal equations of the pieces in `[lo, hi)` at `(x, d)`, the keyframes weighted
    /// by `weights` (one per keyframe of the span, in order; `None`: all 1), without the prior.
    pub(crate) fn normal(
        &self,
        (lo, hi): (f64, f64),
        counted: Counted,
        (x, d): (&Pose, f64),
        weights: Option<&[f64]>,
    ) -> (Normal, usize) {
        let inside = |i: usize| {
            let (t0, t1) = self.spans[i];
            match counted {
                Counted::Inside => t0 >= lo && t1 <= hi,
                Counted::ByMiddle => (lo..hi).contains(&(0.5 * (t0 + t1))),
            }
        };
        let mut n = self.pairs.system(inside, x, d - self.pair_offset_s);
        let mut used = 0;
        for (m, w) in self.keyframes_in((lo, hi)) {
            let (h, b, _) = keyframe_system(m, w, (x, d));
            let k = weights.map_or(1.0, |ws| ws.get(used).copied().unwrap_or(1.0));
            n.h += h * k;
            n.b += b * k;
            used += 1;
        }
        (n, used)
    }

    fn keyframes_in(
        &self,
        (lo, hi): (f64, f64),
    ) -> impl Iterator<Item = (&KeyframeMeasurement, &Mat6)> + '_ {
        self.keyframes
            .iter()
            .filter(move |(m, _)| (lo..hi).contains(&m.t_s))
            .map(|(m, w)| (m, w))
    }

    /// The Huber weights of the span's keyframes at `(x, d)`, their scale from their median
    /// (never below the matches' own).
    fn keyframe_weights(&self, span: (f64, f64), (x, d): (&Pose, f64)) -> Vec<f64> {
        let d2: Vec<f64> = self
            .keyframes_in(span)
            .map(|(m, w)| keyframe_system(m, w, (x, d)).2)
            .collect();
        let scale2 = if d2.len() >= MIN_KEYFRAMES_FOR_SCALE {
            let mut sorted = d2.clone();
            sorted.sort_by(f64::total_cmp);
            (sorted[sorted.len() / 2] / CHI2_6_MEDIAN).max(1.0)
        } else {
            1.0
        };
        d2.iter()
            .map(|v| {
                let z2 = v / scale2;
                if z2 <= HUBER_CHI2 {
                    1.0
                } else {
                    (HUBER_CHI2 / z2).sqrt()
                }
            })
            .collect()
    }

    /// The estimate of the span `[lo, hi)` from the pieces wholly inside it, from the whole's;
    /// `None` when its system is singular.
    pub(crate) fn fit(&self, span: (f64, f64)) -> Option<Fit> {
        let (mut x, mut d) = (self.x0, self.d0);
        let mut weights: Option<Vec<f64>> = None;
        let mut last = None;
        for step in 0..MAX_STEPS {
            let (n, keyframes) = self.side_system(span, (&x, d), weights.as_deref());
            let chol = n.h.cholesky()?;
            let delta = chol.solve(&n.b);
            x *= se3::exp(&delta.fixed_rows::<6>(0).into_owned());
            d += delta[6];
            last = Some((chol.inverse(), n.count, keyframes));
            if step >= 1 && delta.norm() < STEP_TOLERANCE {
                break;
            }
            weights = Some(self.keyframe_weights(span, (&x, d)));
        }
        let (covariance, pairs, keyframes) = last?;
        Some(Fit {
            a_from_b: x,
            offset_s: d,
            covariance: (covariance + covariance.transpose()) * 0.5,
            pairs,
            keyframes,
        })
    }

    /// The mounts of the spans `before` and `after` (a change between them), each from the
    /// pieces wholly inside it, with one clock offset for both: a knock moves the mount, not
    /// the clock, and an offset freed on each side would blur the translation along the
    /// travel, which it mixes with at a steady speed. `None` when the system is singular.
    pub(crate) fn fit_sides(&self, before: (f64, f64), after: (f64, f64)) -> Option<(Fit, Fit)> {
        type Mat13 = nalgebra::SMatrix<f64, 13, 13>;
        type Vec13 = nalgebra::SVector<f64, 13>;
        let spans = [before, after];
        let (mut xs, mut d) = ([self.x0, self.x0], self.d0);
        let mut weights: [Option<Vec<f64>>; 2] = [None, None];
        let mut last = None;
        for step in 0..MAX_STEPS {
            // State (x_before, x_after, d): each side's 7x7 system placed on its mount's rows
            // and the shared offset's.
            let (mut h, mut b) = (Mat13::zeros(), Vec13::zeros());
            let mut counts = [(0, 0); 2];
            for side in 0..2 {
                let (n, keyframes) =
                    self.side_system(spans[side], (&xs[side], d), weights[side].as_deref());
                counts[side] = (n.count, keyframes);
                let rows: Vec<usize> = (0..6).map(|i| 6 * side + i).chain([12]).collect();
                for (i, &ri) in rows.iter().enumerate() {
                    b[ri] += n.b[i];
                    for (j, &rj) in rows.iter().enumerate() {
                        h[(ri, rj)] += n.h[(i, j)];
                    }
                }
            }
            let chol = h.cholesky()?;
            let delta = chol.solve(&b);
            for (side, x) in xs.iter_mut().enumerate() {
                *x *= se3::exp(&delta.fixed_rows::<6>(6 * side).into_owned());
            }
            d += delta[12];
            last = Some((chol.inverse(), counts));
            if step >= 1 && delta.norm() < STEP_TOLERANCE {
                break;
            }
            for side in 0..2 {
                weights[side] = Some(self.keyframe_weights(spans[side], (&xs[side], d)));
            }
        }
        let (covariance, counts) = last?;
        let covariance = (covariance + covariance.transpose()) * 0.5;
        let side = |k: usize| {
            let rows: Vec<usize> = (0..6).map(|i| 6 * k + i).chain([12]).collect();
            Fit {
                a_from_b: xs[k],
                offset_s: d,
                covariance: Mat7::from_fn(|i, j| covariance[(rows[i], rows[j])]),
                pairs: counts[k].0,
                keyframes: counts[k].1,
            }
        };
        Some((side(0), side(1)))
    }

    /// The normal equations of the pieces wholly inside `span` at `(x, d)` (keyframes weighted
    /// by `weights`), with the prior about the whole's estimate; and how many keyframes.
    fn side_system(
        &self,
        span: (f64, f64),
        (x, d): (&Pose, f64),
        weights: Option<&[f64]>,
    ) -> (Normal, usize) {
        let (mut n, keyframes) = self.normal(span, Counted::Inside, (x, d), weights);
        // The prior about the whole's estimate, at the current state.
        let e = se3::log(&(x.inverse() * self.x0));
        let mut r = Vec7::zeros();
        r.fixed_rows_mut::<6>(0).copy_from(&e);
        r[6] = self.d0 - d;
        let prior = self.prior();
        n.h += prior;
        n.b += prior * r;
        (n, keyframes)
    }
}

/// How much larger the keyframes' errors are than their matches' covariances say (never
/// below 1): neighbouring keyframes' differences against their summed covariance, the
/// median over chi-square(6)'s (a change of the mount moves one difference only; an error
/// every keyframe shares, the map's bias, cancels, as it does in a change).
fn keyframe_scale(keyframes: &[KeyframeMeasurement]) -> f64 {
    let mut ratios: Vec<f64> = keyframes
        .windows(2)
        .filter_map(|w| {
            let d = se3::log(&(w[0].a_from_b.inverse() * w[1].a_from_b));
            let c = w[0].covariance + w[1].covariance;
            let info = ((c + c.transpose()) * 0.5).try_inverse()?;
            Some(d.dot(&(info * d)))
        })
        .filter(|v| v.is_finite())
        .collect();
    if ratios.len() < MIN_KEYFRAMES_FOR_SCALE {
        return 1.0;
    }
    ratios.sort_by(f64::total_cmp);
    (ratios[ratios.len() / 2] / CHI2_6_MEDIAN).max(1.0)
}

/// A keyframe's normal equations at `(x, d)` (information `w`), and its squared Mahalanobis
/// residual there.
fn keyframe_system(m: &KeyframeMeasurement, w: &Mat6, (x, d): (&Pose, f64)) -> (Mat7, Vec7, f64) {
    let j = m.offset_column(x);
    let r = se3::log(&(x.inverse() * m.a_from_b)) - j * (d - m.offset_s);
    let mut design = nalgebra::SMatrix::<f64, 6, 7>::zeros();
    design
        .fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&Mat6::identity());
    design.set_column(6, &j);
    let dw = design.transpose() * w;
    (dw * design, dw * r, r.dot(&(w * r)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Keyframes a second apart for 60 s, the mount `before` until 30 s and `after` from it,
    /// each measured with noise `noise` times its stated std (1 mm, 0.01 deg).
    fn keyframes(before: &Pose, after: &Pose, noise: f64) -> Vec<KeyframeMeasurement> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (st, sr) = (1e-3, 0.01f64.to_radians());
        let n = Normal::new(0.0, 1.0).unwrap();
        (0..60)
            .map(|i| {
                let t_s = i as f64 + 0.5;
                let truth = if t_s < 30.0 { before } else { after };
                let e =
                    Vec6::from_fn(|r, _| n.sample(&mut rng) * noise * if r < 3 { st } else { sr });
                KeyframeMeasurement {
                    t_s,
                    a_from_b: truth * se3::exp(&e),
                    covariance: Mat6::from_diagonal(
                        &Vec6::new(st, st, st, sr, sr, sr).map(|v| v * v),
                    ),
                    velocity: Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.1),
                    offset_s: 0.0,
                    group: i,
                }
            })
            .collect()
    }

    fn units(kf: &[KeyframeMeasurement], x0: Pose) -> Units {
        Units::new(
            (PairShares::none(), 0.0),
            kf,
            (x0, 0.0),
            (Vec::new(), true, Vec::new()),
        )
    }

    /// Each side of a knock is fitted to its own mount, within its stated covariance.
    #[test]
    fn each_side_of_a_knock_finds_its_own_mount() {
        let before = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let after = before * se3::exp(&Vec6::new(0.002, -0.001, 0.0, 0.01, -0.008, 0.009));
        let kf = keyframes(&before, &after, 1.0);
        let u = units(
            &kf,
            before * se3::exp(&Vec6::new(0.001, 0.0, 0.0, 0.005, -0.004, 0.004)),
        );
        for (span, truth) in [((0.0, 30.0), before), ((30.0, 60.0), after)] {
            let f = u.fit(span).expect("determined");
            assert_eq!(f.keyframes, 30);
            let e = se3::log(&(truth.inverse() * f.a_from_b));
            let c = f.covariance.fixed_view::<6, 6>(0, 0).into_owned();
            let nees = e.dot(&(c.try_inverse().unwrap() * e));
            assert!(nees < 22.5, "{span:?}: NEES {nees}, error {e:?}");
            // The offset was held: it stays where it was.
            assert!(f.offset_s.abs() < 1e-9);
        }
    }

    /// One offset for both sides of a knock: pooled, it is pinned better than either side
    /// pins its own, and so is the translation along the travel it mixes with; each side
    /// stays within its stated covariance.
    #[test]
    fn both_sides_share_one_offset() {
        let before = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let after = before * se3::exp(&Vec6::new(0.002, -0.001, 0.0, 0.01, -0.008, 0.009));
        // The speed along x varies by a tenth, so that each side holds a little of the
        // offset (with a steady speed it and x are one direction).
        let kf: Vec<KeyframeMeasurement> = keyframes(&before, &after, 1.0)
            .into_iter()
            .enumerate()
            .map(|(i, mut m)| {
                m.velocity[0] = if i % 2 == 0 { 0.9 } else { 1.1 };
                m
            })
            .collect();
        let u = Units::new(
            (PairShares::none(), 0.0),
            &kf,
            (before, 0.0),
            (Vec::new(), false, Vec::new()),
        );
        let spans = [(0.0, 30.0), (30.0, 60.0)];
        let (joint_before, joint_after) = u.fit_sides(spans[0], spans[1]).expect("determined");
        assert_eq!(joint_before.offset_s, joint_after.offset_s);
        for ((span, truth), joint) in spans
            .into_iter()
            .zip([before, after])
            .zip([joint_before, joint_after])
        {
            let alone = u.fit(span).expect("determined");
            let (sd, sd_alone) = (
                joint.covariance[(6, 6)].sqrt(),
                alone.covariance[(6, 6)].sqrt(),
            );
            assert!(
                sd < sd_alone / 1.3,
                "{span:?}: offset std {sd} against {sd_alone}"
            );
            assert!(
                joint.covariance[(0, 0)] < alone.covariance[(0, 0)],
                "{span:?}"
            );
            let e = se3::log(&(truth.inverse() * joint.a_from_b));
            let c = joint.covariance.fixed_view::<6, 6>(0, 0).into_owned();
            let nees = e.dot(&(c.try_inverse().unwrap() * e));
            assert!(nees < 22.5, "{span:?}: NEES {nees}, error {e:?}");
        }
    }

    /// The keyframes' scale is what their neighbours' differences show, not their stated
    /// covariance; a knock between two of them does not move it.
    #[test]
    fn the_keyframes_scale_is_their_scatter_and_ignores_a_knock() {
        let before = se3::exp(&Vec6::new(0.3, 0.0, -0.45, 0.0, 0.15, 0.0));
        let after = before * se3::exp(&Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.02));
        assert!((keyframe_scale(&keyframes(&before, &before, 1.0)) - 1.0).abs() < 0.4);
        let raised = keyframe_scale(&keyframes(&before, &after, 3.0));
        assert!((raised - 9.0).abs() < 3.5, "{raised}");
    }
}
