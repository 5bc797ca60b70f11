//! Every kind of warning and notice the pipeline gives, with the data its words need. The
//! words are written in one place, [`super::text`]; tests match kinds.

/// What a warning or a notice says. Each names its subject (a file, a lidar, a pair) and
/// carries what its sentence states; the fields are named by what they hold, with their
/// units (`_s`, `_ms`, `_ppm`, `cm`, `deg`), and their sentence in [`super::text`] shows each.
#[allow(missing_docs)]
#[derive(Clone, Debug, PartialEq)]
pub enum Kind {
    // --- Readers: what a file's reader skipped or fixed, in its own words.
    /// A reader's report (a trajectory file's sorting, a bag's damage past its last message).
    Reader { text: String },
    /// A recording damaged part-way: what came before the damage is used.
    DamagedPartWay {
        error: String,
        kept: usize,
        what: &'static str,
    },
    /// Messages of a topic whose header (or body) could not be decoded.
    Undecodable {
        source: String,
        what: &'static str,
        first: String,
    },
    /// A topic's header stamps are not in file order.
    StampsOutOfOrder { source: String },
    /// A topic's messages or poses that repeat an earlier stamp, skipped.
    RepeatedStamps { source: String, what: &'static str },
    /// A trajectory's own report on its order (sorted by stamp).
    TrajectoryOrder { source: String, text: String },
    /// Lines of `timestamps.txt` that name no scan file.
    UnusedStampLines { folder: String, files: usize },

    // --- Odometry.
    /// Scans whose match was ambiguous, kept out of the map.
    AmbiguousMatches,
    /// Scans held to the constant-velocity prediction along a weak direction.
    HeldToPrediction,
    /// Scans whose per-point time channel spans no time: taken as without one.
    TimelessScans,
    /// Scans whose per-point times relate neither to the scan nor to its stamp.
    UnrelatedPointTimes {
        relative_limit_s: f64,
        absolute_s: f64,
    },
    /// Scans that could not be read.
    UnreadableScans { first: String },
    /// Points with NaN or infinite coordinates dropped (`origin`: the scan, when one).
    NonFinitePoints { origin: Option<String> },
    /// Scans with too few usable points.
    TooFewPoints { first: String },
    /// Scans that did not overlap the map.
    LostTrack { first: String },
    /// The odometry's lengths fitted to a narrow scene.
    SceneFit { line: String },

    // --- Association and motion pairs.
    /// Motions of a track without a covariance row.
    MissingCovarianceRows { origin: String, motions: usize },
    /// Poses of a at the recordings' edges, outside b's span: a matter of course.
    EdgePosesSkipped { total: usize, gap: Gap },
    /// Poses of a with no pose of b: a gap.
    PosesUnmatched { total: usize, gap: Gap },
    /// Poses of b matched to more than one pose of a.
    PosesReused,
    /// Poses of b interpolated to a's stamps.
    Interpolated,

    // --- The clock.
    /// Two correlation peaks of the angular speeds nearly alike.
    AmbiguousPeaks {
        a: String,
        b: String,
        best: f64,
        runner_up: f64,
        separate_s: f64,
        offset_s: f64,
    },
    /// The angular speeds correlate too weakly for the coarse search.
    WeakCorrelation {
        a: String,
        b: String,
        correlation: f64,
        min: f64,
        assumed_s: f64,
    },
    /// The coarse search failed; the rounds start from the configured offset.
    CoarseSearchFailed {
        a: String,
        b: String,
        error: String,
        assumed_s: f64,
    },
    /// The hand-eye fits another correlation peak best than the first choice.
    FirstChoiceLost {
        listed: String,
        best_s: f64,
        first_s: f64,
    },
    /// The offset was still moving at the rounds' limit.
    OffsetStillMoving { rounds: usize, offset_s: f64 },
    /// With the offset given: the angular speeds say it is off.
    OffsetUnmodelled {
        off_s: f64,
        correlation: f64,
        at_assumed: f64,
        best_s: f64,
    },
    /// The offset in windows scatters beyond the motion noise.
    OffsetScatter { windows: usize, ratio: f64 },
    /// b's clock runs at a rate, estimated.
    ClockRate {
        ppm: f64,
        std_ppm: f64,
        span_s: f64,
        reference_s: f64,
    },
    /// The rate's test shows one, but its estimate did not settle.
    ClockRateUnsettled {
        ppm: f64,
        std_ppm: f64,
        rounds: usize,
    },
    /// b's clock jumped, estimated (alone, or with a rate the data do not tell from 0).
    ClockJump {
        size_ms: f64,
        std_ms: f64,
        at_s: f64,
        range_s: (f64, f64),
        alike_rate_ppm: Option<(f64, f64)>,
    },
    /// b's clock runs at a rate and jumped, both estimated.
    ClockRateAndJump {
        ppm: f64,
        std_ppm: f64,
        size_ms: f64,
        std_ms: f64,
        at_s: f64,
        range_s: (f64, f64),
        reference_s: f64,
    },
    /// A change the data do not attribute to a jump or a rate.
    ClockChangeUnattributed {
        measured_ms: f64,
        std_ms: f64,
        at_s: f64,
        jump_z: f64,
        line_z: f64,
        given_other: Option<(f64, f64)>,
        spread_ms: f64,
    },
    /// A jump the data do not place in time.
    ClockJumpUnplaced {
        measured_ms: f64,
        std_ms: f64,
        range_s: (f64, f64),
        spread_ms: f64,
    },
    /// A jump whose estimate did not settle.
    ClockJumpUnsettled {
        measured_ms: f64,
        std_ms: f64,
        at_s: f64,
        rounds: usize,
        spread_ms: f64,
    },
    /// Which lidar's clock jumped, from the pairs of a rig that show it.
    ClockJumpOf {
        lidar: String,
        size_ms: f64,
        std_ms: f64,
        at_s: f64,
        pairs: String,
        clean: String,
    },
    /// The pairs that show a jump are not one lidar's.
    ClockJumpNotAttributed { pairs: String },

    // --- Hand-eye.
    /// Covariances given, but not for every motion: the noise estimated instead.
    CovariancesIncomplete,
    /// The residuals are far from what the given covariances predict.
    ImplausibleScale { scale: f64, range: (f64, f64) },
    /// The two halves of the recording give different extrinsics.
    HalvesDisagree {
        split_s: f64,
        rot_deg: f64,
        trans_cm: f64,
        sigmas: f64,
        mahalanobis_sq: f64,
        threshold: f64,
    },
    /// The hand-eye refinement stopped at its iteration limit.
    HandEyeIterationLimit { max_iterations: usize },
    /// A static transform of the recording holds what the motion cannot determine.
    StaticTransformPrior {
        child: String,
        parent: String,
        from: String,
        to: String,
        origin: String,
    },

    // --- Map refinement.
    /// Scans the refinement could not read.
    RefineScansUnreadable {
        lidar: String,
        reference: String,
        first: String,
    },
    /// Keyframes that did not register.
    KeyframesUnregistered {
        lidar: String,
        reference: String,
        keyframes: usize,
    },
    /// The refinement did not run.
    RefineSkipped {
        lidar: String,
        reference: String,
        error: String,
    },
    /// The refinement's covariance could not be fused.
    FuseFailed { lidar: String, reference: String },
    /// The motion's and the map's estimates disagree.
    MapDisagrees {
        lidar: String,
        reference: String,
        disagreement: f64,
        dof: usize,
        quantile: f64,
        scale: f64,
    },
    /// The motion's and the map's estimates contradict each other: neither is trusted.
    MapContradicts {
        lidar: String,
        reference: String,
        disagreement: f64,
        dof: usize,
        used: usize,
        keyframes: usize,
    },
    /// A pair's motion does not rotate: the extrinsic is left to the overlap.
    MotionLeavesAllToOverlap {
        lidar: String,
        reference: String,
        why: String,
    },
    /// The keyframes started from a search over every orientation, not the motion's answer.
    MapSearched {
        lidar: String,
        reference: String,
        agree: usize,
        searched: usize,
        moved_deg: f64,
        moved_m: f64,
        registered: (usize, usize),
    },
    /// The search found two basins nearly as good.
    MapAmbiguous {
        lidar: String,
        reference: String,
        agree: usize,
        rival: usize,
        searched: usize,
        apart_deg: f64,
        apart_m: f64,
    },
    /// A direction the motion could not determine that the map did.
    MapDetermined {
        label: String,
        reason: String,
        std: String,
    },

    // --- Snapshot.
    /// A recorded lidar's nearest scan is far in time from the reference's.
    SnapshotStampGap {
        origin: String,
        lidar: String,
        reference: String,
        gap_s: f64,
    },
    /// The rig moved between two scans of a snapshot.
    RigMoved {
        source: String,
        cm: f64,
        deg: f64,
        seconds: f64,
    },
    /// A scene left out of a lidar's estimate (ambiguous, or off the others).
    SceneLeftOut {
        lidar: String,
        scene: String,
        why: String,
    },
    /// A scene in which a lidar's scan matched the reference's nowhere.
    SceneUnmatched { lidar: String, failure: String },
    /// Two scenes whose estimates are apart.
    ScenesApart {
        lidar: String,
        cm: f64,
        deg: f64,
        limits: (f64, f64),
    },
    /// Too few scenes for a stated uncertainty.
    NoUncertaintyStated {
        lidar: String,
        scenes: usize,
        needed: usize,
    },

    // --- Evaluate.
    /// A sensitivity curve's minimum lies beyond the result's stated 3 sigma on its axis.
    CurveMinimumAway {
        lidar: String,
        axis: String,
        metric: String,
        minimum: String,
        three_sigma: String,
    },
    /// A lidar with too few windows where it and the others overlap to be judged.
    TooFewWindows {
        lidar: String,
        usable: usize,
        windows: usize,
    },

    // --- The mount over time.
    /// A lidar's mount changed during the recording: the result is the mount after it.
    MountChanged {
        lidar: String,
        reference: String,
        at_s: f64,
        range_s: (f64, f64),
        /// What moved, in words ("turned 0.98 deg (roll +0.60, ...) and moved 0.4 mm").
        moved: String,
        sigmas: f64,
    },
    /// A lidar's clock offset changed during the recording beyond the clock model.
    OffsetChanged {
        lidar: String,
        reference: String,
        at_s: f64,
        size_ms: f64,
        sigmas: f64,
    },
    /// The recording is too short for the windows to determine what the whole does.
    WindowsTooShort {
        lidar: String,
        needed_s: f64,
        recording_s: f64,
    },
    /// A lidar's mount changed during the run: `evaluate` judged the part after the change
    /// alone (the result is the mount after it).
    EvaluatedAfterChange {
        lidar: String,
        at_s: f64,
        from_s: f64,
    },
}

/// How the association looked for b's pose at a's stamp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Gap {
    /// Interpolated across gaps of b.
    Interpolate {
        /// The longest gap interpolated across [s].
        max_gap_s: f64,
    },
    /// b's nearest pose.
    Nearest {
        /// Within this of a's stamp [s].
        max_dt_s: f64,
    },
}

impl Kind {
    /// Whether it asks something of the user (a warning) or records a matter of course (a
    /// notice, for the log).
    pub fn level(&self) -> super::Level {
        match self {
            Kind::AmbiguousMatches
            | Kind::HeldToPrediction
            | Kind::TimelessScans
            | Kind::SceneFit { .. }
            | Kind::EdgePosesSkipped { .. }
            | Kind::WindowsTooShort { .. }
            | Kind::Interpolated => super::Level::Notice,
            // The search confirmed the motion's basin.
            Kind::MapSearched {
                moved_deg, moved_m, ..
            } if *moved_deg <= lidarcal_refine::snapshot::DISTINCT_DEG
                && *moved_m <= lidarcal_refine::snapshot::DISTINCT_M =>
            {
                super::Level::Notice
            }
            _ => super::Level::Warning,
        }
    }
}
