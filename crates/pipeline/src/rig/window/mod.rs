//! The mount over time: every lidar's extrinsic and clock offset against the reference on
//! sliding windows, and the test of one mount against a change of it.
//!
//! 1. Each lidar's evidence as pieces in time ([`units`]): its motion pairs against the
//!    reference (their shares of the hand-eye's normal equations) and its map keyframes.
//! 2. The window's length: as given, or the shortest whose every window determines each
//!    direction the whole recording determines, the same for every lidar.
//! 3. Windows of that length every step, each fitted from the pieces inside it; their
//!    covariance raised by the scale the non-overlapping windows' scatter shows.
//! 4. The change test ([`change`]) over every split time, the look-elsewhere effect drawn
//!    for the recording's own information; without a change, the smallest step it would
//!    have found per axis.
//! 5. With a change: the mounts before and after it fitted apart; the result becomes the one
//!    after (the current mount), with a warning that says what moved, when and by how much.

mod change;
pub mod json;
mod units;

pub use crate::window_params::WindowParams;

use crate::calibrate::PairCalibration;
use crate::clock::TimeStatus;
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Kind};
use crate::result::TIME_OFFSET_LABEL;
use change::{change_test, scale_of, Blocks, ChangeTest};
use lidarcal_core::result::{MountChangeJson, SpanEstimateJson};
use lidarcal_core::{se3, CalibrationResult, Mat7, Pose, Vec6, Vec7};
use lidarcal_handeye::shares::PairShares;
use lidarcal_sync::AutoSeconds;
use units::{Counted, Fit, Units};

/// Window lengths `auto` tries, shortest first [s].
const AUTO_LENGTHS_S: [f64; 12] = [
    5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0, 180.0, 300.0,
];
/// Blocks of the change test are at least this long [s] (and at least a pair's median span).
const MIN_BLOCK_S: f64 = 1.0;
/// The scale comes from this many non-overlapping windows ...
const SCALE_TILES: usize = 8;
/// ... each at least this long [s].
const MIN_SCALE_TILE_S: f64 = 5.0;
/// Each side of a split tested holds at least a window and this share of the recording: a
/// short side rests on a recording's last (or first) seconds alone, where the odometry and the
/// keyframes err most (a wheeled run in the hall, seed 7501: a false change 15 s from the end).
const MIN_SIDE_SHARE: f64 = 0.2;
/// How a result's reason begins for a translation held because the offset was.
const TIED_TO_OFFSET: &str = "tied to the clock offset";
/// A side's offset counts as determined below this std [s] (as the map's offset does).
const SIDE_OFFSET_DETERMINED_S: f64 = 0.005;
/// A difference of the mounts beyond this many of its standard deviations names the axis.
const MOVED_SIGMAS: f64 = 3.0;

/// One window's (or span's) estimate.
#[derive(Clone, Debug)]
pub struct SpanEstimate {
    /// The span [s, the reference's clock].
    pub start_s: f64,
    /// Its end [s].
    pub end_s: f64,
    /// `reference_from_lidar`.
    pub a_from_b: Pose,
    /// The clock offset [s].
    pub offset_s: f64,
    /// Covariance (x y z rx ry rz dt, right perturbation), raised by the data's scale.
    pub covariance: Mat7,
    /// Motion pairs in it.
    pub pairs: usize,
    /// Keyframes in it.
    pub keyframes: usize,
}

/// A change of the mount.
#[derive(Clone, Debug)]
pub struct MountChange {
    /// When [s] ...
    pub at_s: f64,
    /// ... and the range the data allow.
    pub range_s: (f64, f64),
    /// The mount before and after.
    pub before: SpanEstimate,
    /// After: the result.
    pub after: SpanEstimate,
    /// The whole recording could not tell the offset (the change spoilt it) but each side
    /// did: the result's offset and the translation tied to it are determined after all.
    pub offset_released: bool,
}

/// The test's outcome for one lidar.
#[derive(Clone, Debug)]
pub struct MountTest {
    /// The extrinsic's statistic, threshold and p-value.
    pub statistic: f64,
    /// Threshold.
    pub threshold: f64,
    /// p-value.
    pub p_value: f64,
    /// Where the statistic is largest [s].
    pub at_s: f64,
    /// The smallest step per axis it finds (x y z [m], rx ry rz [rad] about the parent's
    /// axes; infinite where the whole recording held the axis).
    pub detectable: [f64; 6],
    /// The clock offset's statistic, threshold, p-value and smallest step found [s] (where
    /// the offset is determined).
    pub offset: Option<(f64, f64, f64, f64)>,
    /// The split times tested [s].
    pub tested_s: (f64, f64),
    /// The change times `detectable` holds for [s] (the middle half of the recording).
    pub detectable_within_s: (f64, f64),
    /// Where the offset's statistic is largest [s].
    pub offset_at_s: f64,
    /// The scale the stated covariances were raised by (variance).
    pub scale2: f64,
}

/// One lidar's mount over time.
#[derive(Clone, Debug)]
pub struct MountHistory {
    /// The lidar.
    pub lidar: String,
    /// Its windows.
    pub windows: Vec<SpanEstimate>,
    /// The change test (`None`: too few windows' worth of evidence).
    pub test: Option<MountTest>,
    /// The change found.
    pub change: Option<MountChange>,
}

/// Every lidar's mount over time.
#[derive(Clone, Debug)]
pub struct Windows {
    /// The windows' length [s] ...
    pub length_s: f64,
    /// ... how far apart they start [s] ...
    pub step_s: f64,
    /// ... and whether `auto` chose the length.
    pub auto: bool,
    /// Each lidar but the reference.
    pub lidars: Vec<MountHistory>,
}

/// The mount over time of every lidar against the reference (`names[0]`): the windows and the
/// change test; where a change is found, the lidar's result becomes the mount after it.
pub(crate) fn mount_over_time(
    names: &[String],
    pairwise: &[super::PairOutcome],
    refinements: &[Option<super::MapRefinement>],
    results: &mut [CalibrationResult],
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Option<Windows> {
    let params = &config.window;
    if !params.enabled {
        return None;
    }
    let evidence: Vec<(usize, Units)> = (1..names.len())
        .filter_map(|k| {
            let pair = pairwise.iter().find(|p| p.i == 0 && p.j == k)?;
            let keyframes = refinements[k]
                .as_ref()
                .filter(|m| !m.contradicted)
                .map_or(&[][..], |m| &m.measurements[..]);
            units_of(&pair.calibration, keyframes, &results[k - 1], config).map(|u| (k, u))
        })
        .collect();
    if evidence.is_empty() {
        return None;
    }
    let scales: Vec<Mat7> = evidence.iter().map(|(_, u)| scale_for(u)).collect();
    let (length_s, auto) = match params.length_s {
        AutoSeconds::Seconds(s) => (s, false),
        AutoSeconds::Auto => {
            let needed = evidence
                .iter()
                .zip(&scales)
                .map(|((_, u), s)| auto_length(u, s))
                .fold(0.0, f64::max);
            (needed, true)
        }
    };
    let step_s = params.step_s.seconds().unwrap_or(length_s / 4.0);
    let mut lidars = Vec::new();
    for ((k, units), scale2) in evidence.iter().zip(&scales) {
        let name = &names[*k];
        let Some((t0, t1)) = units.extent() else {
            continue;
        };
        if !length_s.is_finite() || t1 - t0 < 2.0 * length_s {
            let kind = Kind::WindowsTooShort {
                lidar: name.clone(),
                needed_s: if length_s.is_finite() {
                    length_s
                } else {
                    t1 - t0
                },
                recording_s: t1 - t0,
            };
            diagnostics.push(1, kind);
            continue;
        }
        let history = history_of(name, units, (t0, t1), (length_s, step_s, scale2), config);
        if let Some(change) = &history.change {
            let res = &mut results[*k - 1];
            let kind = changed(name, &names[0], change, history.test.as_ref(), res);
            explained_halves(name, &names[0], res, diagnostics);
            res.warnings.push(
                crate::diagnostics::Warning {
                    count: 1,
                    kind: kind.clone(),
                    scope: Vec::new(),
                }
                .message(),
            );
            diagnostics.push(1, kind);
        } else if let Some(kind) = offset_changed(name, &names[0], units, &history, (t0, t1)) {
            diagnostics.push(1, kind);
        }
        lidars.push(history);
    }
    Some(Windows {
        length_s,
        step_s,
        auto,
        lidars,
    })
}

/// A mount change explains the halves' disagreement the pair's check warned of: that warning
/// (which says the stated uncertainty covers the difference) no longer holds and goes.
fn explained_halves(
    lidar: &str,
    reference: &str,
    res: &mut CalibrationResult,
    diagnostics: &mut Diagnostics,
) {
    let scope = format!("{lidar} against {reference}");
    diagnostics.warnings.retain(|w| {
        !(matches!(w.kind, Kind::HalvesDisagree { .. }) && w.scope.first() == Some(&scope))
    });
    res.warnings
        .retain(|w| !w.contains("the model does not fit: the pairs before and after"));
}

/// The clock offset's change, where the test shows one and the mount stayed put: its size
/// from the two sides' fits.
fn offset_changed(
    lidar: &str,
    reference: &str,
    units: &Units,
    history: &MountHistory,
    (t0, t1): (f64, f64),
) -> Option<Kind> {
    let t = history.test.as_ref()?;
    let (statistic, threshold, _, _) = t.offset.filter(|o| o.0 > o.1)?;
    let before = units.fit((t0, t.offset_at_s))?;
    let after = units.fit((t.offset_at_s, t1 + 1e-9))?;
    Some(Kind::OffsetChanged {
        lidar: lidar.to_string(),
        reference: reference.to_string(),
        at_s: t.offset_at_s,
        size_ms: (after.offset_s - before.offset_s) * 1e3,
        sigmas: (statistic / threshold).sqrt(),
    })
}

/// Lidar `res.child_frame`'s evidence: the pair's motion pairs at its offset, the keyframes,
/// about the result; `None` where there is none.
fn units_of(
    pair: &PairCalibration,
    keyframes: &[lidarcal_refine::KeyframeMeasurement],
    res: &CalibrationResult,
    config: &Config,
) -> Option<Units> {
    if pair.motion_pairs.is_empty() && keyframes.is_empty() {
        return None;
    }
    let shares = PairShares::new(&pair.motion_pairs, &pair.solution, &config.handeye);
    let x0 = res.parent_from_child()?;
    let directions = |keep: &dyn Fn(&lidarcal_core::result::UnobservableDirection) -> bool| {
        res.observability
            .unobservable
            .iter()
            .filter(|u| u.label != TIME_OFFSET_LABEL && keep(u))
            .map(|u| Vec6::from_row_slice(&u.perturbation))
            .filter(|v| v.norm() > 0.0)
            .collect::<Vec<Vec6>>()
    };
    let held = directions(&|_| true);
    let tied = directions(&|u| u.reason.starts_with(TIED_TO_OFFSET));
    let given = matches!(pair.time.status, TimeStatus::Given);
    let offset_held = given
        || res
            .observability
            .unobservable
            .iter()
            .any(|u| u.label == TIME_OFFSET_LABEL);
    let mut units = Units::new(
        (shares, pair.time.offset_s),
        keyframes,
        (x0, res.time_offset_s),
        (held, offset_held, tied),
    );
    units.offset_released = !given;
    Some(units)
}

/// The shortest window of [`AUTO_LENGTHS_S`] whose every window (a quarter apart) determines
/// each direction the whole does; infinite when none up to half the recording does.
fn auto_length(units: &Units, scale: &Mat7) -> f64 {
    let Some((t0, t1)) = units.extent() else {
        return f64::INFINITY;
    };
    let (basis, _) = units.determined();
    let prior = units.prior();
    let at = (&units.x0, units.d0);
    let std_along = |span: (f64, f64)| -> Option<Vec<f64>> {
        let (n, _) = units.normal(span, Counted::Inside, at, None);
        let c = scale * (n.h + prior).try_inverse()? * scale.transpose();
        Some(
            basis
                .column_iter()
                .map(|u| {
                    let mut v = Vec7::zeros();
                    v.fixed_rows_mut::<6>(0).copy_from(&u);
                    v.dot(&(c * v)).max(0.0).sqrt()
                })
                .collect(),
        )
    };
    let Some(whole) = std_along((t0, t1 + 1e-9)) else {
        return f64::INFINITY;
    };
    let limits: Vec<f64> = basis
        .column_iter()
        .map(|u| {
            let rotation = u.fixed_rows::<3>(3).norm() > u.fixed_rows::<3>(0).norm();
            if rotation {
                WindowParams::MAX_STD_DEG.to_radians()
            } else {
                WindowParams::MAX_STD_M
            }
        })
        .collect();
    for &length in AUTO_LENGTHS_S.iter().filter(|&&l| 2.0 * l <= t1 - t0) {
        let relax = 3.0 * ((t1 - t0) / length).sqrt();
        let ok = starts((t0, t1), length, length / 4.0).all(|s| {
            std_along((s, s + length)).is_some_and(|std| {
                std.iter()
                    .zip(&limits)
                    .zip(&whole)
                    .all(|((s, l), w)| *s <= l.max(relax * w))
            })
        });
        if ok {
            return length;
        }
    }
    f64::INFINITY
}

/// Window starts over `[t0, t1]`: `length` long, `step` apart, the last ending at `t1`.
fn starts((t0, t1): (f64, f64), length: f64, step: f64) -> impl Iterator<Item = f64> {
    let n = ((t1 - t0 - length) / step).floor().max(0.0) as usize;
    (0..=n).map(move |i| t0 + i as f64 * step)
}

/// One lidar's windows, change test and change.
fn history_of(
    name: &str,
    units: &Units,
    (t0, t1): (f64, f64),
    (length_s, step_s, scale): (f64, f64, &Mat7),
    config: &Config,
) -> MountHistory {
    let (basis, offset) = units.determined();
    let end = t1 + 1e-9;
    let floors = floors(units, config);
    let estimate = |span: (f64, f64), f: Fit| SpanEstimate {
        start_s: span.0,
        end_s: span.1.min(t1),
        a_from_b: f.a_from_b,
        offset_s: f.offset_s,
        covariance: scale * f.covariance * scale.transpose() + floors,
        pairs: f.pairs,
        keyframes: f.keyframes,
    };
    let windows: Vec<SpanEstimate> = starts((t0, end), length_s, step_s)
        .filter_map(|s| {
            units
                .fit((s, s + length_s))
                .map(|f| estimate((s, s + length_s), f))
        })
        .collect();
    let blocks = blocks_of(units, (t0, end));
    let test = change_test(
        &blocks,
        &units.prior(),
        (&basis, offset),
        length_s.max(MIN_SIDE_SHARE * (t1 - t0)),
        (scale, config.window.false_alarm),
    );
    let change = test.as_ref().filter(|t| t.changed()).and_then(|t| {
        let (lo, hi) = t.range_s;
        // A change is why a whole recording may not tell the offset: each side may.
        let free = units.released().and_then(|u| {
            let sides = u.fit_sides((t0, lo), (hi, end))?;
            let determined = |f: &Fit| f.covariance[(6, 6)].sqrt() < SIDE_OFFSET_DETERMINED_S;
            (determined(&sides.0) && determined(&sides.1)).then_some(sides)
        });
        let released = free.is_some();
        let (before, after) = match free {
            Some(sides) => sides,
            None => units.fit_sides((t0, lo), (hi, end))?,
        };
        Some(MountChange {
            at_s: t.at_s,
            range_s: t.range_s,
            before: estimate((t0, lo), before),
            after: estimate((hi, end), after),
            offset_released: released,
        })
    });
    MountHistory {
        lidar: name.to_string(),
        windows,
        test: test.map(|t| summary_of(&t, &units.x0)),
        change,
    }
}

/// The scale of the stated covariances the data show: from [`SCALE_TILES`] non-overlapping
/// windows of the recording (at least [`MIN_SCALE_TILE_S`] each), long enough that errors
/// correlated over seconds (the odometry's, the map's) show in their scatter as they do in a
/// split's two sides.
fn scale_for(units: &Units) -> Mat7 {
    let Some((t0, t1)) = units.extent() else {
        return Mat7::identity();
    };
    let (basis, offset) = units.determined();
    let tile = ((t1 - t0) / SCALE_TILES as f64).max(MIN_SCALE_TILE_S);
    let tiles: Vec<(Vec7, Mat7)> = starts((t0, t1 + 1e-9), tile, tile)
        .filter_map(|s| units.fit((s, s + tile)))
        .map(|f| (state_of(units, &f), f.covariance))
        .collect();
    scale_of(&tiles, &basis, offset)
}

/// A fit's state as a 7-vector about the whole's estimate.
fn state_of(units: &Units, f: &Fit) -> Vec7 {
    let e = se3::log(&(units.x0.inverse() * f.a_from_b));
    let mut v = Vec7::zeros();
    v.fixed_rows_mut::<6>(0).copy_from(&e);
    v[6] = f.offset_s - units.d0;
    v
}

/// The map's systematic floors (what no number of keyframes averages away), where the
/// evidence holds keyframes.
fn floors(units: &Units, config: &Config) -> Mat7 {
    if !units.has_keyframes() {
        return Mat7::zeros();
    }
    let r = &config.refine;
    let (t2, r2) = (
        r.systematic_translation_m.powi(2),
        r.systematic_rotation_deg.to_radians().powi(2),
    );
    Mat7::from_diagonal(&Vec7::from_row_slice(&[
        t2,
        t2,
        t2,
        r2,
        r2,
        r2,
        r.systematic_offset_ms.powi(2) * 1e-6,
    ]))
}

/// The change test's blocks over `[t0, t1)`: at least [`MIN_BLOCK_S`] and a pair's median
/// span long, each pair counted by its middle.
fn blocks_of(units: &Units, (t0, t1): (f64, f64)) -> Blocks {
    let width = MIN_BLOCK_S.max(units.median_pair_span_s());
    let n = ((t1 - t0) / width).floor().max(1.0) as usize;
    let width = (t1 - t0) / n as f64;
    let edges: Vec<f64> = (0..=n).map(|i| t0 + i as f64 * width).collect();
    let at = (&units.x0, units.d0);
    let normals = edges
        .windows(2)
        .map(|e| units.normal((e[0], e[1]), Counted::ByMiddle, at, None).0)
        .collect();
    Blocks { edges, normals }
}

/// The test's figures, the smallest steps in the parent's axes.
fn summary_of(t: &ChangeTest, x0: &Pose) -> MountTest {
    let r = x0.rotation.to_rotation_matrix().into_inner();
    // A step d along the parent's axis j has the child's components d R[j][i]; the test
    // (about diagonal in the child's axes) sees sum_i (d R[j][i] / found_i)^2 of it.
    let mut detectable = [f64::INFINITY; 6];
    for block in 0..2 {
        for j in 0..3 {
            let seen: f64 = (0..3)
                .map(|i| (r[(j, i)] / t.detectable[3 * block + i]).powi(2))
                .sum();
            if seen > 0.0 {
                detectable[3 * block + j] = seen.sqrt().recip();
            }
        }
    }
    MountTest {
        statistic: t.statistic,
        threshold: t.threshold,
        p_value: t.p_value,
        at_s: t.at_s,
        detectable,
        offset: t
            .offset
            .as_ref()
            .map(|o| (o.statistic, o.threshold, o.p_value, o.detectable_s)),
        tested_s: t.tested_s,
        detectable_within_s: t.detectable_within_s,
        offset_at_s: t.offset.as_ref().map_or(t.at_s, |o| o.at_s),
        scale2: t.scale2,
    }
}

/// The result after a change: the mount after it, the one before in `mount_change`; the
/// warning that says so.
fn changed(
    lidar: &str,
    reference: &str,
    change: &MountChange,
    test: Option<&MountTest>,
    res: &mut CalibrationResult,
) -> Kind {
    let (b, a) = (&change.before, &change.after);
    res.set_estimate(&a.a_from_b, a.offset_s, &a.covariance);
    if change.offset_released {
        res.observability
            .unobservable
            .retain(|u| u.label != TIME_OFFSET_LABEL && !u.reason.starts_with(TIED_TO_OFFSET));
        res.observability.degenerate = !res.observability.unobservable.is_empty();
    }
    let dt = a.a_from_b.translation.vector - b.a_from_b.translation.vector;
    let dr = (a.a_from_b.rotation * b.a_from_b.rotation.inverse()).scaled_axis();
    // The difference's covariance in the parent's axes.
    let parent = |p: &Pose, c: &Mat7| {
        let r = p.rotation.to_rotation_matrix().into_inner();
        let mut m = lidarcal_core::Mat6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        let c6 = c.fixed_view::<6, 6>(0, 0).into_owned();
        m * c6 * m.transpose()
    };
    let sum = parent(&b.a_from_b, &b.covariance) + parent(&a.a_from_b, &a.covariance);
    let frame = &res.parent_frame;
    let axes = ["x", "y", "z"];
    let mut moved = Vec::new();
    for i in 0..6 {
        let v = if i < 3 { dt[i] } else { dr[i - 3] };
        if v.abs() > MOVED_SIGMAS * sum[(i, i)].max(0.0).sqrt() {
            moved.push(if i < 3 {
                format!("translation along {} of {frame}", axes[i])
            } else {
                format!("rotation about {} of {frame}", axes[i - 3])
            });
        }
    }
    let (statistic, threshold, p_value) =
        test.map_or((0.0, 0.0, 1.0), |t| (t.statistic, t.threshold, t.p_value));
    res.mount_change = Some(MountChangeJson {
        at_s: change.at_s,
        at_range_s: [change.range_s.0, change.range_s.1],
        before: span_json(b),
        after: span_json(a),
        translation_change_m: dt.into(),
        rotation_change_deg: dr.map(f64::to_degrees).into(),
        moved,
        statistic,
        threshold,
        p_value,
    });
    let words = format!(
        "turned {:.2} deg (about x {:+.2}, y {:+.2}, z {:+.2} of {frame}) and moved {:.1} mm (x {:+.1}, y {:+.1}, z {:+.1})",
        dr.norm().to_degrees(),
        dr.x.to_degrees(),
        dr.y.to_degrees(),
        dr.z.to_degrees(),
        dt.norm() * 1e3,
        dt.x * 1e3,
        dt.y * 1e3,
        dt.z * 1e3
    );
    Kind::MountChanged {
        lidar: lidar.to_string(),
        reference: reference.to_string(),
        at_s: change.at_s,
        range_s: change.range_s,
        moved: words,
        sigmas: if threshold > 0.0 {
            (statistic / threshold).sqrt()
        } else {
            0.0
        },
    }
}

/// A span's estimate in the result schema.
pub(crate) fn span_json(s: &SpanEstimate) -> SpanEstimateJson {
    let mut r = CalibrationResult::new("parent", "child", &s.a_from_b, "");
    r.set_estimate(&s.a_from_b, s.offset_s, &s.covariance);
    let std = |i: usize, j: usize| r.covariance_ros[i][j].max(0.0).sqrt();
    SpanEstimateJson {
        start_s: s.start_s,
        end_s: s.end_s,
        translation_m: r.translation_m,
        rotation_xyzw: r.rotation_xyzw,
        rotation_rpy_deg: r.rotation_rpy_deg,
        time_offset_s: s.offset_s,
        std: [
            std(0, 0),
            std(1, 1),
            std(2, 2),
            std(3, 3).to_degrees(),
            std(4, 4).to_degrees(),
            std(5, 5).to_degrees(),
            s.covariance[(6, 6)].max(0.0).sqrt(),
        ],
        covariance_with_time: r.covariance_with_time,
        pairs: s.pairs,
        keyframes: s.keyframes,
    }
}
