//! Positions: still segments kept across the vehicle's own moves, so that a turn cancels the
//! gyro bias (METHOD.md §10, multi-position estimation).
//!
//! A still segment `k` has mean rate `ω_k = C_kᵀ Ω_n + b` and mean specific force
//! `f_k = C_kᵀ g_n + a` in its own body axes. The gyros measure the rotation between segments
//! (`M_k`, body of `k` to the body now), so in the body axes of now `M_k ω_k = W + M_k b` and
//! `M_k f_k = G + M_k a`, with `W` and `G` the Earth rate and gravity now. One linear least
//! squares per triad solves for `(W, b)` and `(G, a)`, with the turn-on bias as a zero-mean
//! prior: what the turns do not observe (all of it in one position; the part along the
//! turning axis otherwise) keeps its datasheet σ, so σ is honest for an uncalibrated IMU.
//! Each segment's bias also differs from the common one by the bias instability: an
//! independent offset per segment of the Allan deviation of flicker noise, `0.664 B` (IEEE Std
//! 952), since the Allan variance is by definition half the mean square change between
//! adjacent windows. The rest of `B²` stays on the common bias, so that one position's σ has
//! the whole `B²` floor of METHOD.md §4.
//!
//! The rotation through a move is the gyro integral of the sub-blocks (0.1 s) from the end of
//! the data the stored segment holds to the start of the next segment, less the Earth rate
//! as last estimated: a rotation vector per sub-block, exact for a turn about one axis.

use super::config::EstimatorConfig;
use super::sums::Accum;
use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};
use std::ops::AddAssign;

/// Positions kept at most; the oldest is dropped for a new one.
pub(crate) const MAX_POSITIONS: usize = 8;

/// The Allan deviation of flicker noise over its bias instability figure (IEEE Std 952).
const FLICKER_ALLAN: f64 = 0.664;

/// The headings a user may be told to turn by, degrees.
const ADVICE_TURNS_DEG: [f64; 2] = [180.0, 90.0];

/// One more position is advised when it would cut σ below this fraction of today's.
pub(crate) const ADVICE_GAIN: f64 = 0.5;
/// Advice once given is kept while the turn would still cut σ below this fraction: a σ near
/// the threshold does not make it flicker.
pub(crate) const ADVICE_KEEP: f64 = 0.6;

/// A still segment: window means and the covariances of those means, in one set of body axes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Segment {
    /// Mean gyro rate (sway-corrected), rad/s.
    pub omega: Vector3<f64>,
    /// Mean specific force, m/s².
    pub f: Vector3<f64>,
    /// Covariance of `omega`, rad²/s² (data, floored by the white-noise datasheet figure).
    pub c_omega: Matrix3<f64>,
    /// Covariance of `f`, m²/s⁴.
    pub c_f: Matrix3<f64>,
}

impl Segment {
    /// The same segment in the axes `r` maps its axes into.
    fn rotated(&self, r: &Matrix3<f64>) -> Segment {
        Segment {
            omega: r * self.omega,
            f: r * self.f,
            c_omega: r * self.c_omega * r.transpose(),
            c_f: r * self.c_f * r.transpose(),
        }
    }

    /// One more position like this one after a turn `m` (its body axes into these), as it
    /// would be seen in these axes with the bias as estimated here, zero: the same Earth rate
    /// and gravity, its noise turned with it. (The means turned with the body would be a
    /// position whose Earth rate turned too, which no turn of the vehicle makes.)
    fn turned_by(&self, m: &Matrix3<f64>) -> Segment {
        Segment {
            c_omega: m * self.c_omega * m.transpose(),
            c_f: m * self.c_f * m.transpose(),
            ..*self
        }
    }
}

/// A stored position: its segment in the body axes of now, and `map`, its body axes into those
/// of now (what the bias, fixed in the body, turned by).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Position {
    segment: Segment,
    map: Matrix3<f64>,
}

/// A move in progress: the rotation from the body now to the body of the stored positions.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Move {
    turned: Rotation3<f64>,
    /// The Earth rate in the stored positions' body axes, rad/s.
    earth_rate: Vector3<f64>,
    /// Seconds integrated since the stored data ended.
    elapsed_s: f64,
}

/// One triad's solution: the vector now and the body-fixed bias, with covariances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Fit {
    /// `W` or `G`, body axes now.
    pub vector: Vector3<f64>,
    /// Covariance of `vector`.
    pub cov: Matrix3<f64>,
    /// The bias, body axes now (zero where the prior says none).
    pub bias: Vector3<f64>,
    /// Covariance of `bias`.
    pub bias_cov: Matrix3<f64>,
}

/// The combined solution of the positions and the segment now.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Combined {
    /// Gyros: `W` and `b`.
    pub gyro: Fit,
    /// Accelerometers: `G` and `a`.
    pub accel: Fit,
    /// Segments combined, this one included.
    pub count: usize,
}

/// One observation of a triad: a mean, its covariance, its axes' map into the axes of now.
type Obs = (Vector3<f64>, Matrix3<f64>, Matrix3<f64>);

/// Least squares for `y_k = v + M_k x` with `x ~ N(0, prior_var I)` (`prior_var` 0: `x` = 0).
fn fit(obs: &[Obs], prior_var: f64) -> Option<Fit> {
    if prior_var <= 0.0 {
        let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
        for (y, r, _) in obs {
            let p = r.try_inverse()?;
            h += p;
            g += p * y;
        }
        let cov = h.try_inverse()?;
        return Some(Fit {
            vector: cov * g,
            cov,
            bias: Vector3::zeros(),
            bias_cov: Matrix3::zeros(),
        });
    }
    let mut h = SMatrix::<f64, 6, 6>::zeros();
    let mut g = SVector::<f64, 6>::zeros();
    for (y, r, m) in obs {
        let p = r.try_inverse()?;
        let pm = p * m;
        h.fixed_view_mut::<3, 3>(0, 0).add_assign(&p);
        h.fixed_view_mut::<3, 3>(0, 3).add_assign(&pm);
        h.fixed_view_mut::<3, 3>(3, 0).add_assign(&pm.transpose());
        h.fixed_view_mut::<3, 3>(3, 3)
            .add_assign(&(m.transpose() * pm));
        let py = p * y;
        g.fixed_rows_mut::<3>(0).add_assign(&py);
        g.fixed_rows_mut::<3>(3).add_assign(&(m.transpose() * py));
    }
    for i in 3..6 {
        h[(i, i)] += 1.0 / prior_var;
    }
    let cov = h.cholesky()?.inverse();
    let x = cov * g;
    Some(Fit {
        vector: x.fixed_rows::<3>(0).into_owned(),
        cov: cov.fixed_view::<3, 3>(0, 0).into_owned(),
        bias: x.fixed_rows::<3>(3).into_owned(),
        bias_cov: cov.fixed_view::<3, 3>(3, 3).into_owned(),
    })
}

/// `c` plus `var` in every direction (the bias instability), never so little that it cannot
/// be inverted.
fn plus_isotropic(c: &Matrix3<f64>, var: f64) -> Matrix3<f64> {
    // Under about 1e-30 (a rate of 1e-15 rad/s) a perfect segment's inverse would swamp the sums.
    c + Matrix3::identity() * var.max(1e-30)
}

/// The positions kept since the last reset, and the move in progress.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(crate) struct Positions {
    /// `[averaging] positions = "auto"`: keep positions across moves.
    enabled: bool,
    max_move_s: f64,
    past: Vec<Position>,
    /// The segment at the last block close, and at the one before: a move stores `prev`, since
    /// the last block may hold the onset of the motion the detector saw only later.
    last: Option<Segment>,
    prev: Option<Segment>,
    /// Body rotation since the last block close (now → then), and over the block before it.
    pending: Rotation3<f64>,
    pending_s: f64,
    lag: Rotation3<f64>,
    lag_s: f64,
    moving: Option<Move>,
}

impl Positions {
    /// No positions; `enabled` as `[averaging] positions = "auto"`.
    pub(crate) fn new(c: &EstimatorConfig) -> Self {
        Positions {
            enabled: c.multi_position,
            max_move_s: c.max_move_s,
            past: Vec::with_capacity(MAX_POSITIONS),
            last: None,
            prev: None,
            pending: Rotation3::identity(),
            pending_s: 0.0,
            lag: Rotation3::identity(),
            lag_s: 0.0,
            moving: None,
        }
    }

    /// Forgets every position (a reset).
    pub(crate) fn clear(&mut self) {
        self.past.clear();
        (self.last, self.prev, self.moving) = (None, None, None);
        (self.pending, self.lag) = (Rotation3::identity(), Rotation3::identity());
        (self.pending_s, self.lag_s) = (0.0, 0.0);
    }

    /// Integrates one calibrated sub-block's rotation, less the Earth rate `earth_rate` (body
    /// axes, as last estimated).
    pub(crate) fn turn(&mut self, sub: &Accum, earth_rate: &Vector3<f64>) {
        if !self.enabled {
            return;
        }
        match &mut self.moving {
            Some(m) => {
                let rate = m.turned.inverse() * m.earth_rate;
                m.turned *= Rotation3::new(sub.gyro - rate * sub.weight);
                m.elapsed_s += sub.weight;
                if m.elapsed_s > self.max_move_s {
                    // Too long to trust the integral: start afresh, as a single position does.
                    self.past.clear();
                    self.moving = None;
                }
            }
            None => {
                self.pending *= Rotation3::new(sub.gyro - earth_rate * sub.weight);
                self.pending_s += sub.weight;
            }
        }
    }

    /// A block closed; `segment` is the window's segment now, if it has one.
    pub(crate) fn block_closed(&mut self, segment: Option<Segment>) {
        self.prev = self.last;
        self.last = segment;
        self.lag = self.pending;
        self.lag_s = self.pending_s;
        self.pending = Rotation3::identity();
        self.pending_s = 0.0;
    }

    /// The motion detector fired: a move starts (or goes on). The segment before the last
    /// block close is stored, and the rotation since its data ended is carried.
    pub(crate) fn motion(&mut self, earth_rate: &Vector3<f64>) {
        if !self.enabled || self.moving.is_some() {
            return;
        }
        if let Some(p) = self.prev.take() {
            if self.past.len() == MAX_POSITIONS {
                self.past.remove(0);
            }
            self.past.push(Position {
                segment: p,
                map: Matrix3::identity(),
            });
        }
        if !self.past.is_empty() {
            self.moving = Some(Move {
                turned: self.lag * self.pending,
                earth_rate: *earth_rate,
                elapsed_s: self.lag_s + self.pending_s,
            });
        }
        self.last = None;
    }

    /// Averaging restarts after a move: the stored positions are turned into the body axes of
    /// now. Returns the Earth rate in those axes, for the motion detector.
    pub(crate) fn settled(&mut self) -> Option<Vector3<f64>> {
        let m = self.moving.take()?;
        let back = m.turned.inverse();
        let r = *back.matrix();
        for p in &mut self.past {
            p.segment = p.segment.rotated(&r);
            p.map = r * p.map;
        }
        (self.last, self.prev) = (None, None);
        (self.pending, self.lag) = (Rotation3::identity(), Rotation3::identity());
        (self.pending_s, self.lag_s) = (0.0, 0.0);
        Some(back * m.earth_rate)
    }

    /// Every position and `now`, combined.
    pub(crate) fn combine(&self, now: &Segment, c: &EstimatorConfig) -> Option<Combined> {
        self.combine_with(now, None, c)
    }

    /// [`Positions::combine`], with `now`'s data replaced by a perfect one (what no more time
    /// here can beat) or with one more hypothetical position like `now` turned by `extra`.
    fn combine_with(
        &self,
        now: &Segment,
        extra: Option<&Matrix3<f64>>,
        c: &EstimatorConfig,
    ) -> Option<Combined> {
        // Per segment, the flicker's change between windows; on the common bias, the turn-on
        // bias and the rest of the instability.
        let (bg, ba) = (
            (FLICKER_ALLAN * c.gyro_bias_instability).powi(2),
            (FLICKER_ALLAN * c.accel_bias_instability).powi(2),
        );

        let all = self
            .past
            .iter()
            .map(|p| (p.segment, p.map))
            .chain(std::iter::once((*now, Matrix3::identity())))
            .chain(extra.map(|m| (now.turned_by(m), *m)));
        let (mut gyro, mut accel) = (Vec::with_capacity(10), Vec::with_capacity(10));
        for (s, m) in all {
            gyro.push((s.omega, plus_isotropic(&s.c_omega, bg), m));
            accel.push((s.f, plus_isotropic(&s.c_f, ba), m));
        }
        Some(Combined {
            count: gyro.len(),
            gyro: fit(&gyro, common(c.gyro_turn_on_bias, c.gyro_bias_instability))?,
            accel: fit(
                &accel,
                common(c.accel_turn_on_bias, c.accel_bias_instability),
            )?,
        })
    }

    /// The combination with `now` free of noise: the part of σ² that staying longer in this
    /// position cannot take away.
    pub(crate) fn combine_floor(&self, now: &Segment, c: &EstimatorConfig) -> Option<Combined> {
        let perfect = Segment {
            c_omega: Matrix3::zeros(),
            c_f: Matrix3::zeros(),
            ..*now
        };
        self.combine_with(&perfect, None, c)
    }

    /// The turn (degrees about `up`) whose one more position, like `now`, would give the
    /// smallest latitude variance by `variance`, and that variance; `None` when positions are
    /// not kept.
    pub(crate) fn best_turn(
        &self,
        now: &Segment,
        up: &Vector3<f64>,
        c: &EstimatorConfig,
        variance: impl Fn(&Combined) -> Option<f64>,
    ) -> Option<(f64, f64)> {
        if !self.enabled {
            return None;
        }
        ADVICE_TURNS_DEG
            .iter()
            .filter_map(|&deg| {
                let r = Rotation3::from_axis_angle(
                    &nalgebra::Unit::new_normalize(*up),
                    deg.to_radians(),
                );
                let v = variance(&self.combine_with(now, Some(r.matrix()), c)?)?;
                Some((deg, v))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// Each stored position's body axes into the body axes of now.
    pub(crate) fn maps(&self) -> impl Iterator<Item = &Matrix3<f64>> {
        self.past.iter().map(|p| &p.map)
    }
}

/// The smallest arc of heading, degrees, that holds the body x-axis of every position whose
/// map is in `maps` and of now, in the horizontal plane of now (`north`, `east`, body axes).
pub(crate) fn heading_spread<'a>(
    maps: impl Iterator<Item = &'a Matrix3<f64>>,
    north: &Vector3<f64>,
    east: &Vector3<f64>,
) -> f64 {
    let heading = |m: &Matrix3<f64>| {
        let x = m.column(0);
        x.dot(east)
            .atan2(x.dot(north))
            .to_degrees()
            .rem_euclid(360.0)
    };
    let mut h = [0.0; MAX_POSITIONS + 1];
    h[0] = heading(&Matrix3::identity());
    let mut n = 1;
    for m in maps.take(MAX_POSITIONS) {
        h[n] = heading(m);
        n += 1;
    }
    let h = &mut h[..n];
    h.sort_by(f64::total_cmp);
    // The arc is the circle less its widest gap between neighbouring headings.
    let wrap = h[0] + 360.0 - h[n - 1];
    let gap = h.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
    if n == 1 { 0.0 } else { 360.0 - gap }
}

/// The prior variance of a triad's common bias: its turn-on bias and the part of its bias
/// instability that does not change between positions.
pub(crate) fn common(turn_on: f64, instability: f64) -> f64 {
    turn_on.powi(2) + (1.0 - FLICKER_ALLAN.powi(2)) * instability.powi(2)
}
