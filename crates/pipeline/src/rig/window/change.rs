//! The test of one mount against a change of it at an unknown time.
//!
//! The recording is tiled in blocks, each block's evidence linearised at the whole's estimate
//! (its normal equations `H_i`, `b_i`). A split before block `j` gives two estimates, `H_<^-1
//! b_<` and `H_>^-1 b_>` (each side with the whole's prior), whose difference on the
//! directions the whole determines is tested against the sum of their covariances. The
//! extrinsic's is taken at the whole's clock offset (the offset is common to both mounts, and
//! the whole pins it far better than a side: freed on each side, it would blur the
//! translation along the travel, which it mixes with at a steady speed): `W_j`, a
//! chi-square of `k` degrees of freedom at one split. The test takes the largest over every
//! split that leaves each side long enough, so its null distribution is that of a maximum of
//! correlated chi-squares (the look-elsewhere effect): it is drawn here, for these blocks'
//! information, by simulating `b_i ~ N(0, H_i)` many times, which is exact for the linear
//! model at any spacing of the splits. The clock offset is tested alike on its own (one
//! degree of freedom), apart from the clock model's jump test, which ran before on the motion
//! pairs alone.
//!
//! The stated covariances may be too small (keyframes' matches, odometry's slowly varying
//! errors, which a long window averages less than its information says): each determined
//! direction's variance is raised by a factor taken from the data, successive non-overlapping
//! windows' differences along it against their stated variance, the largest left out (a step
//! changes one difference), never below 1.

use lidarcal_core::{Mat7, Vec7};
use lidarcal_handeye::shares::Normal;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};

/// Draws of the null distribution ...
const DRAWS: usize = 4000;
/// ... from this seed (the test is deterministic).
const SEED: u64 = 0x006d_6f75_6e74;
/// The threshold is the null's quantile times this: the stated covariances are Gaussian,
/// real errors have heavier tails and stretches where they are larger (a run's last seconds,
/// a stretch of weak odometry). Measured on rigid simulated runs (legged, 60 s, two VLP-16s):
/// a largest statistic 1.05 times the quantile at a false alarm of 1e-3.
const THRESHOLD_MARGIN: f64 = 1.5;
/// The change time's range: the splits whose statistic lies within this of the largest
/// (the profile likelihood's chi-square(1) 99% quantile).
const RANGE_CHI2: f64 = 6.63;

/// What the test found.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ChangeTest {
    /// The largest statistic of the extrinsic over the splits (scaled) ...
    pub(crate) statistic: f64,
    /// ... what it is compared with (the null's quantile at `1 - false_alarm`) ...
    pub(crate) threshold: f64,
    /// ... the chance of so large a one under one mount ...
    pub(crate) p_value: f64,
    /// ... where it is [s] and the range of times it allows.
    pub(crate) at_s: f64,
    pub(crate) range_s: (f64, f64),
    /// The same for the clock offset (`None` where the whole recording held it).
    pub(crate) offset: Option<OffsetTest>,
    /// The smallest step of each axis (x y z [m], rx ry rz [rad], right perturbation) the test
    /// finds at any split time within `detectable_within_s` (infinite: an axis the whole
    /// recording held).
    pub(crate) detectable: [f64; 6],
    /// The middle half of the recording (or every split tested, where none lies in it).
    pub(crate) detectable_within_s: (f64, f64),
    /// The splits tested lie in this span [s].
    pub(crate) tested_s: (f64, f64),
    /// The largest factor a direction's stated variance was raised by.
    pub(crate) scale2: f64,
}

impl ChangeTest {
    /// Whether the extrinsic changed.
    pub(crate) fn changed(&self) -> bool {
        self.statistic > self.threshold
    }
}

/// The clock offset's test.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct OffsetTest {
    pub(crate) statistic: f64,
    pub(crate) threshold: f64,
    pub(crate) p_value: f64,
    pub(crate) at_s: f64,
    /// The smallest step of the offset the test finds [s].
    pub(crate) detectable_s: f64,
}

/// The blocks: `edges` (one more than `normals`) and each block's normal equations at the
/// whole's estimate.
pub(crate) struct Blocks {
    pub(crate) edges: Vec<f64>,
    pub(crate) normals: Vec<Normal>,
}

/// One split's precomputed matrices.
struct Split {
    j: usize,
    /// The sides' covariances, the offset free ...
    before: Mat7,
    after: Mat7,
    /// ... and at the whole's offset (the extrinsic's, zero in the offset's row).
    before_x: Mat7,
    after_x: Mat7,
    /// The test's matrix on the extrinsic `P (P' S P)^-1 P'` (7x7, zero in the offset's row),
    /// `S` the two sides' summed covariance as stated (for the null) ...
    test: Mat7,
    /// ... and as raised by the data's scale (for the data).
    scaled: Mat7,
    /// The offset's summed variance, stated and raised.
    offset_variance: (f64, f64),
}

/// Test the blocks, each side of a split at least `min_side_s` long, with the whole's
/// `prior` on each side; `basis` spans the determined directions (6 x k), `offset` whether
/// the offset is determined. `None`: no split leaves both sides long enough.
pub(crate) fn change_test(
    blocks: &Blocks,
    prior: &Mat7,
    (basis, offset): (&DMatrix<f64>, bool),
    min_side_s: f64,
    (scale, false_alarm): (&Mat7, f64),
) -> Option<ChangeTest> {
    let n = blocks.normals.len();
    if n < 2 || basis.ncols() == 0 {
        return None;
    }
    let (t0, t1) = (blocks.edges[0], blocks.edges[n]);
    let splits = splits_of(blocks, prior, basis, min_side_s, scale);
    if splits.is_empty() {
        return None;
    }
    let scaled: Vec<(f64, f64)> = {
        let b: Vec<Vec7> = blocks.normals.iter().map(|n| n.b).collect();
        statistics(&splits, &b, true)
    };
    let (null_x, null_d) = null_maxima(blocks, &splits);
    let quantile = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let i = (((1.0 - false_alarm) * v.len() as f64).ceil() as usize).min(v.len()) - 1;
        v[i] * THRESHOLD_MARGIN
    };
    let p_of = |v: &[f64], x: f64| {
        (1 + v.iter().filter(|&&m| m >= x).count()) as f64 / (v.len() + 1) as f64
    };
    let largest = |pick: fn(&(f64, f64)) -> f64| {
        scaled
            .iter()
            .map(pick)
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |acc, (i, v)| if v > acc.1 { (i, v) } else { acc },
            )
    };
    let threshold = quantile(null_x.clone());
    let (best, statistic) = largest(|s| s.0);
    let edge = |i: usize| blocks.edges[splits[i].j];
    let in_range: Vec<usize> = (0..splits.len())
        .filter(|&i| scaled[i].0 >= statistic - RANGE_CHI2)
        .collect();
    let lo = in_range
        .first()
        .map_or(edge(best), |&i| blocks.edges[splits[i].j - 1]);
    let hi = in_range
        .last()
        .map_or(edge(best), |&i| blocks.edges[(splits[i].j + 1).min(n)]);
    // The smallest step stated for a change in the middle half: near the ends one side is
    // short, and a step there must be larger to be found.
    let central = (t0 + 0.25 * (t1 - t0), t1 - 0.25 * (t1 - t0));
    let middle: Vec<&Split> = splits
        .iter()
        .filter(|s| (central.0..=central.1).contains(&blocks.edges[s.j]))
        .collect();
    let (considered, detectable_within_s) = if middle.is_empty() {
        (splits.iter().collect(), (edge(0), edge(splits.len() - 1)))
    } else {
        (middle, central)
    };
    let offset = offset.then(|| {
        let threshold = quantile(null_d.clone());
        let (best_d, stat_d) = largest(|s| s.1);
        let weakest = considered
            .iter()
            .map(|s| s.offset_variance.1)
            .fold(0.0, f64::max);
        OffsetTest {
            statistic: stat_d,
            threshold,
            p_value: p_of(&null_d, stat_d),
            at_s: edge(best_d),
            detectable_s: (threshold * weakest).sqrt(),
        }
    });
    Some(ChangeTest {
        statistic,
        threshold,
        p_value: p_of(&null_x, statistic),
        at_s: edge(best),
        range_s: (lo, hi),
        offset,
        detectable: detectable_steps(&considered, threshold, basis),
        detectable_within_s,
        tested_s: (edge(0), edge(splits.len() - 1)),
        scale2: (0..7).map(|i| scale[(i, i)].powi(2)).fold(1.0, f64::max),
    })
}

/// Every split that leaves each side `min_side_s` long, its matrices precomputed.
fn splits_of(
    blocks: &Blocks,
    prior: &Mat7,
    basis: &DMatrix<f64>,
    min_side_s: f64,
    scale: &Mat7,
) -> Vec<Split> {
    let n = blocks.normals.len();
    let (t0, t1) = (blocks.edges[0], blocks.edges[n]);
    let mut cum_h = vec![Mat7::zeros()];
    for b in &blocks.normals {
        let last = *cum_h.last().expect("starts with zero");
        cum_h.push(last + b.h);
    }
    let total = cum_h[n];
    let k = basis.ncols();
    let mut p7 = DMatrix::zeros(7, k);
    p7.view_mut((0, 0), (6, k)).copy_from(basis);
    let test_of = |s: &Mat7| -> Option<Mat7> {
        let sd = DMatrix::from_column_slice(7, 7, s.as_slice());
        let reduced = (p7.transpose() * &sd * &p7).try_inverse()?;
        Some(Mat7::from_column_slice(
            (&p7 * reduced * p7.transpose()).as_slice(),
        ))
    };
    (1..n)
        .filter(|&j| blocks.edges[j] - t0 >= min_side_s && t1 - blocks.edges[j] >= min_side_s)
        .filter_map(|j| {
            let (hb, ha) = (cum_h[j] + prior, total - cum_h[j] + prior);
            let before = hb.try_inverse()?;
            let after = ha.try_inverse()?;
            let s = before + after;
            let raised = scale * s * scale.transpose();
            let (before_x, after_x) = (at_offset(&hb)?, at_offset(&ha)?);
            let sx = before_x + after_x;
            let raised_x = scale * sx * scale.transpose();
            Some(Split {
                j,
                before,
                after,
                before_x,
                after_x,
                test: test_of(&sx)?,
                scaled: test_of(&raised_x)?,
                offset_variance: (s[(6, 6)], raised[(6, 6)]),
            })
        })
        .collect()
}

/// The covariance of the extrinsic at the whole's offset from the information `h` (7x7, the
/// offset's row and column zero).
fn at_offset(h: &Mat7) -> Option<Mat7> {
    let inv = h.fixed_view::<6, 6>(0, 0).into_owned().try_inverse()?;
    let mut out = Mat7::zeros();
    out.fixed_view_mut::<6, 6>(0, 0).copy_from(&inv);
    Some(out)
}

/// The null distribution of the largest statistics (extrinsic, offset) over `splits`: each
/// block's score drawn with its information as covariance, [`DRAWS`] times.
fn null_maxima(blocks: &Blocks, splits: &[Split]) -> (Vec<f64>, Vec<f64>) {
    let roots: Vec<Mat7> = blocks.normals.iter().map(|n| root(&n.h)).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
    let mut b = vec![Vec7::zeros(); roots.len()];
    let (mut null_x, mut null_d) = (Vec::with_capacity(DRAWS), Vec::with_capacity(DRAWS));
    for _ in 0..DRAWS {
        for (bi, r) in b.iter_mut().zip(&roots) {
            *bi = r * Vec7::from_fn(|_, _| gaussian(&mut rng));
        }
        let (x, d) = statistics(splits, &b, false)
            .iter()
            .fold((0.0f64, 0.0f64), |(a, c), &(x, d)| (a.max(x), c.max(d)));
        null_x.push(x);
        null_d.push(d);
    }
    (null_x, null_d)
}

/// Each split's statistics (extrinsic, offset) for the blocks' scores `b`, with the
/// covariances as raised by the data's scale (`raised`) or as stated.
fn statistics(splits: &[Split], b: &[Vec7], raised: bool) -> Vec<(f64, f64)> {
    let mut cum = vec![Vec7::zeros()];
    for bi in b {
        let last = *cum.last().expect("starts with zero");
        cum.push(last + bi);
    }
    let total = cum[b.len()];
    splits
        .iter()
        .map(|s| {
            let diff = s.before * cum[s.j] - s.after * (total - cum[s.j]);
            let diff_x = s.before_x * cum[s.j] - s.after_x * (total - cum[s.j]);
            let (test, offset) = if raised {
                (&s.scaled, s.offset_variance.1)
            } else {
                (&s.test, s.offset_variance.0)
            };
            let wx = diff_x.dot(&(test * diff_x));
            let wd = diff[6] * diff[6] / offset;
            (wx, wd)
        })
        .collect()
}

/// The smallest step along each axis that reaches `threshold` at every split tested: at the
/// split where the test sees the axis least.
fn detectable_steps(splits: &[&Split], threshold: f64, basis: &DMatrix<f64>) -> [f64; 6] {
    let mut out = [f64::INFINITY; 6];
    for (axis, o) in out.iter_mut().enumerate() {
        // An axis the whole recording held (mostly outside the determined span) is not tested.
        let inside: f64 = basis.row(axis).norm_squared();
        if inside < 0.5 {
            continue;
        }
        let least = splits
            .iter()
            .map(|s| s.scaled[(axis, axis)])
            .fold(f64::INFINITY, f64::min);
        if least > 0.0 {
            *o = (threshold / least).sqrt();
        }
    }
    out
}

/// A square root of an information matrix (its eigenvalues clamped at zero).
fn root(h: &Mat7) -> Mat7 {
    let eig = ((h + h.transpose()) * 0.5).symmetric_eigen();
    eig.eigenvectors * Mat7::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()))
}

/// A standard normal draw (Box-Muller).
fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// How much the stated covariances understate the data, per determined direction: the
/// transform `T` of the standard deviations (covariance `T C T'`) from successive estimates'
/// differences (`(estimate, covariance)` of non-overlapping windows, 7-D). Along each
/// direction the differences' squares over their stated variance, the two largest left out
/// (a step of the mount moves one difference, or two where it falls inside a window: the
/// window between is a blend), averaged and set against what that average is for
/// chi-square(1) draws; never below 1. The identity with fewer than four windows.
pub(crate) fn scale_of(windows: &[(Vec7, Mat7)], basis: &DMatrix<f64>, offset: bool) -> Mat7 {
    let k = basis.ncols() + usize::from(offset);
    if windows.len() < 4 || k == 0 {
        return Mat7::identity();
    }
    let mut p = DMatrix::zeros(7, k);
    p.view_mut((0, 0), (6, basis.ncols())).copy_from(basis);
    if offset {
        p[(6, k - 1)] = 1.0;
    }
    let mut t = Mat7::identity();
    for i in 0..k {
        let u = Vec7::from_fn(|r, _| p[(r, i)]);
        let mut ratios: Vec<f64> = windows
            .windows(2)
            .map(|w| {
                let d = u.dot(&(w[1].0 - w[0].0));
                let v = u.dot(&((w[0].1 + w[1].1) * u));
                d * d / v
            })
            .filter(|r| r.is_finite())
            .collect();
        if ratios.len() < 3 {
            continue;
        }
        ratios.sort_by(f64::total_cmp);
        let kept = &ratios[..ratios.len() - LEFT_OUT];
        let mean = kept.iter().sum::<f64>() / kept.len() as f64;
        let factor = (mean / trimmed_chi2_mean(ratios.len())).max(1.0);
        t += u * u.transpose() * (factor.sqrt() - 1.0);
    }
    t
}

/// The scale leaves out this many of the largest differences.
const LEFT_OUT: usize = 2;

/// The mean of the `n - LEFT_OUT` smallest of `n` chi-square(1) draws, in expectation (drawn
/// once, deterministically).
fn trimmed_chi2_mean(n: usize) -> f64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED ^ n as u64);
    let rounds = 2000;
    let mut sum = 0.0;
    for _ in 0..rounds {
        let mut v: Vec<f64> = (0..n).map(|_| gaussian(&mut rng).powi(2)).collect();
        v.sort_by(f64::total_cmp);
        sum += v[..n - LEFT_OUT].iter().sum::<f64>() / (n - LEFT_OUT) as f64;
    }
    sum / rounds as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks of one-dimensional-per-axis evidence, information `info` each, scores `b`.
    fn blocks(scores: &[Vec7], info: f64) -> Blocks {
        Blocks {
            edges: (0..=scores.len()).map(|i| i as f64).collect(),
            normals: scores
                .iter()
                .map(|b| Normal {
                    h: Mat7::identity() * info,
                    b: *b,
                    count: 1,
                })
                .collect(),
        }
    }

    fn full_basis() -> DMatrix<f64> {
        DMatrix::identity(6, 6)
    }

    /// A step of 2.5 (one block's std is 1) on one axis after block 30 of 60 is found
    /// there; without it nothing is, and the threshold exceeds one split's chi-square(6)
    /// quantile (the look-elsewhere effect).
    #[test]
    fn a_step_is_found_where_it_is_and_none_without() {
        let info = 1.0;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise: Vec<Vec7> = (0..60)
            .map(|_| Vec7::from_fn(|_, _| gaussian(&mut rng)))
            .collect();
        let prior = Mat7::identity() * 1e-9;
        let quiet = blocks(&noise, info);
        let one = Mat7::identity();
        let t = change_test(&quiet, &prior, (&full_basis(), true), 5.0, (&one, 1e-3)).unwrap();
        assert!(!t.changed(), "{t:?}");
        assert!(t.threshold > 22.46, "{}", t.threshold);
        // A step of the mean: each block after 30 measures the axis 2.5 higher (b = H x).
        let stepped: Vec<Vec7> = noise
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let mut b = *b;
                if i >= 30 {
                    b[3] += 2.5 * info;
                }
                b
            })
            .collect();
        let t = change_test(
            &blocks(&stepped, info),
            &prior,
            (&full_basis(), true),
            5.0,
            (&one, 1e-3),
        )
        .unwrap();
        assert!(t.changed(), "{t:?}");
        assert!((t.at_s - 30.0).abs() <= 3.0, "{t:?}");
        assert!(t.range_s.0 <= 30.0 && t.range_s.1 >= 30.0, "{t:?}");
        // What the test states it finds in the middle half: the threshold's square root times
        // the difference's std at the worst split there (15 against 45 blocks: 0.30), about
        // 1.6 before the margin's sqrt(1.5): the step of 2.5 lies beyond it.
        assert!((1.6..2.4).contains(&t.detectable[3]), "{:?}", t.detectable);
        let o = t.offset.as_ref().unwrap();
        assert!(o.statistic < o.threshold, "{o:?}");
    }

    /// The scale ignores one large difference among many, is never below 1, and raises only
    /// the direction whose differences exceed their stated variance.
    #[test]
    fn the_scale_is_robust_to_one_step_and_kept_to_its_direction() {
        let basis = full_basis();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        // Axis 0 scatters 3x its stated std, the others as stated.
        let mut windows: Vec<(Vec7, Mat7)> = (0..40)
            .map(|_| {
                let mut v = Vec7::from_fn(|_, _| gaussian(&mut rng) * 0.5f64.sqrt());
                v[0] *= 3.0;
                (v, Mat7::identity() * 0.5)
            })
            .collect();
        let t = scale_of(&windows, &basis, true);
        assert!((t[(0, 0)] - 3.0).abs() < 0.8, "{t}");
        for i in 1..7 {
            assert!(t[(i, i)] < 1.4, "{t}");
        }
        // A step along axis 1 (every window from the 20th on) changes little.
        for w in &mut windows[20..] {
            w.0[1] += 100.0;
        }
        let stepped = scale_of(&windows, &basis, true);
        assert!(stepped[(1, 1)] < 1.6, "{stepped}");
        let calm: Vec<(Vec7, Mat7)> = (0..8).map(|_| (Vec7::zeros(), Mat7::identity())).collect();
        assert_eq!(scale_of(&calm, &basis, true), Mat7::identity());
    }
}
