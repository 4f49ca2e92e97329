//! The noise that is really in a window's mean (METHOD.md §4): the Allan variance of the
//! window's phase series at octave lags, fitted and carried to the window's length.
//!
//! The spread of 1 s block means counts everything that moves a block as white rate noise, whose
//! variance in a T-second mean falls as 1/T. A vehicle's vibration, its rocking and the coarse
//! quanta of a laser gyro are *bounded* in angle: they move a mean over T by their angle at the
//! window's two ends, so their variance falls as 1/T², and the block spread overstates it by
//! about T / 1 s. The overlapping Allan variance tells them apart by its slope: white rate noise
//! `N²/τ`, a bounded angle `3 s²/τ²` (a phase of variance `s²` independent between points). At
//! lags up to a quarter of the window, each weighed by its degrees of freedom, it is fitted with
//! those two parts and a flat one (so that a slow wander is not taken for white noise), and
//! carried to T as each part moves a mean:
//!
//! - **a plain mean** (the gyros and accelerometers along north, east, up), an endpoint
//!   difference `(x(T) − x(0)) / T`: the sensor's white noise `N²/T`, with `N²` the datasheet's
//!   where `[sensor]` gives one (else the fit's), and the rest by the ends: `2 s²/T²`, `s²` the
//!   variance of the window's phase about its trend line less what white noise leaves there
//!   (`N² T / 15`), or what the Allan variance says of bounded angles if that is more (the fit's
//!   bounded part, plus the excess of the lags up to half the window over the white and bounded
//!   parts beyond twice their own scatter, each octave with an equal say, counted as an angle of
//!   its lag). A parked base's motion is bounded in angle however white its Allan variance
//!   looks within one window: on the real record the vertical gyro (the base's yaw wobble)
//!   falls as τ^−0.7 to 200 s and fits a white part of 100 times the datasheet's variance,
//!   while its 600 s means differ by a sixth of what that white noise would make them; read
//!   as a bounded angle, its spread gives what they do;
//! - **the sway correction's slope** (module `sway`: the gyro tilt less the accelerometer tilt
//!   through the block mean times): `(6/5) N²/T` for white rate noise, and a phase noise only by
//!   its power at low frequencies, `12 s²/(n T²)` for `n` blocks, with `s²` from the *modified*
//!   Allan variance (the phase averaged over the lag first) at lags past a vehicle's rocking,
//!   which the slope hardly sees.
//!
//! Bias instability, flat in the Allan variance and invisible in one mean, is not carried: the
//! datasheet floor holds it. The caller floors the plain means' variance by the datasheet's
//! white noise, and under sway gives the corrected rate the datasheet's white noise
//! (`known_white`): where the accelerometers' noise hides the gyros', the fit's counts only
//! where it resolves more. The sensors are taken to be as noisy as their datasheet says:
//! `gyrolat allan` is how a wrong `[sensor]` shows.
//!
//! Two phase series, one per kind of mean: **at block ends**, the gyro integral, the velocity and
//! the time since the window began (the plain mean is their difference over the window's span);
//! **at block mean times**, the gyro integral, the accelerometers' direction and the time (the
//! points the sway correction fits its slope through). A block-mean phase is the integral
//! averaged over the block, which takes `1/(2m)` of white noise's Allan variance at a lag of `m`
//! blocks: the fit's white column says so.
//!
//! Directions are chosen when the window is solved (its up, north and east are known only
//! then), so each lag keeps the sums of its second differences' outer products, `Σ z zᵀ` of the
//! 7-vector `z` (gyro, velocity or direction, time): the Allan variance along any direction is a
//! quadratic form of them. Adding a block costs a few outer products per lag; a sliding window
//! takes its oldest block's terms out again (and recomputes them once per window length, against
//! rounding); an unbounded one keeps the last `KEPT` points only, so its memory is bounded
//! whatever its length.

use super::sums::Accum;
use super::vertical::unit;
use nalgebra::{SMatrix, SVector, Vector3};
use std::cell::Cell;
use std::collections::VecDeque;

/// Octave lags kept: 1, 2, 4, … `MAX_LAG` blocks.
const LEVELS: usize = 11;
/// The longest lag, blocks (17 minutes of 1 s blocks): past it the datasheet floors speak.
const MAX_LAG: usize = 1 << (LEVELS - 1);
/// Points an unbounded window keeps: enough for a modified second difference at the longest lag.
const KEPT: usize = 3 * MAX_LAG;
/// The fit uses lags up to this fraction of the window's blocks: past it an Allan variance has
/// too few degrees of freedom to weigh.
const MAX_LAG_FRACTION: f64 = 0.25;
/// A slow wander is looked for at lags up to this fraction of the window's blocks: one whose
/// period is near the window's length shows there and hardly under a quarter of it, and its
/// few degrees of freedom only raise the bar it must clear (its own scatter).
const WANDER_LAG_FRACTION: f64 = 0.5;
/// The modified Allan variance of the corrected series is read from lags of this many octaves
/// (16 blocks) on: past a vehicle's rocking periods.
const MODIFIED_FROM: usize = 4;
/// The modified Allan variance of white rate noise over its Allan variance at long lags.
const MODIFIED_WHITE: f64 = 0.5;
/// A fitted white part counts over what is known only this many of its standard errors above
/// it ([`white_part`]).
const RESOLVED: f64 = 2.0;
/// The mean square of a random walk of unit density over `T` seconds about its least-squares
/// line, per second: `1/15`, what white rate noise leaves in [`Allan::spread`].
const DETRENDED_WHITE: f64 = 1.0 / 15.0;
/// Variance of the least-squares slope of a random walk over that of its endpoint difference:
/// the sway correction's slope under white rate noise.
const RANDOM_WALK_SLOPE: f64 = 1.2;

type Z = SVector<f64, 7>;
type Outer = SMatrix<f64, 7, 7>;

/// A block's place on the two phase series (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct Point {
    /// At the block's end: gyro integral (rad), velocity (m/s), seconds.
    end: Z,
    /// At the block's mean time: gyro integral (rad), accelerometers' unit direction, seconds.
    mid: Z,
}

impl Point {
    fn is_finite(&self) -> bool {
        self.end
            .iter()
            .chain(self.mid.iter())
            .all(|v| v.is_finite())
    }
}

/// The sums of one lag: `Σ z zᵀ` of the second differences on each series, and their number;
/// and on the block-mean series the same of the *modified* second differences (of the phase
/// averaged over the lag: the mean of `m` consecutive second differences), with the running sum
/// of the last `m` second differences that makes them.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct Lag {
    end: Outer,
    mid: Outer,
    n: f64,
    modified: Outer,
    n_modified: f64,
    run: Z,
}

impl Lag {
    fn add(&mut self, a: &Point, b: &Point, c: &Point, sign: f64) {
        let end = c.end - b.end * 2.0 + a.end;
        let mid = c.mid - b.mid * 2.0 + a.mid;
        self.end += (end * end.transpose()) * sign;
        self.mid += (mid * mid.transpose()) * sign;
        self.n += sign;
    }

    fn add_modified(&mut self, z: &Z, sign: f64) {
        self.modified += (z * z.transpose()) * sign;
        self.n_modified += sign;
    }
}

/// The second difference at lag `m` of the block-mean series ending at point `j` (`j ≥ 2m`).
fn second(p: &VecDeque<Point>, j: usize, m: usize) -> Z {
    p[j].mid - p[j - m].mid * 2.0 + p[j - 2 * m].mid
}

/// The modified second difference at lag `m` whose averaged phases start at point `i`: the
/// mean of the second differences ending at `i + 2m` … `i + 3m − 1`.
fn modified_from(p: &VecDeque<Point>, i: usize, m: usize) -> Z {
    (i + 2 * m..i + 3 * m).fold(Z::zeros(), |acc, j| acc + second(p, j, m)) / m as f64
}

/// Which mean a variance is for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Series {
    /// The plain window mean of the gyros along a direction (block ends).
    Gyro,
    /// The plain window mean of the accelerometers along a direction (block ends).
    Accel,
    /// The sway-corrected horizontal rate along a horizontal direction: the slope of the gyro
    /// tilt less the accelerometer tilt through the block mean times (module `sway`), with
    /// `up` the window's mean up.
    Corrected { up: Vector3<f64> },
}

/// The Allan sums of a window's blocks (module doc).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub(super) struct Allan {
    /// The points behind the sums: all the window's (sliding) or the last `KEPT`.
    points: VecDeque<Point>,
    /// The block ends' scatter about their mean and about the line through the first and last
    /// (time left as it is, about its mean), made once per change of the points when a spread is
    /// asked for: every direction's is a quadratic form of it ([`Allan::spread`]).
    #[serde(skip)]
    moments: Cell<Option<Outer>>,
    /// Whether the window slides (its oldest points are taken out of the sums).
    sliding: bool,
    /// Gyro integral, velocity and seconds at the end of the last block.
    total: Z,
    /// Boxed: 9 KiB, allocated once, which would otherwise make every estimate's owner large.
    lags: Box<[Lag; LEVELS]>,
    /// Blocks pushed and not taken out.
    blocks: usize,
}

impl Allan {
    /// Empty sums for a sliding window of `capacity` blocks at most.
    pub(super) fn sliding(capacity: usize) -> Allan {
        Allan::new(true, capacity)
    }

    /// Empty sums for a window that grows until a reset (its last [`KEPT`] points held).
    pub(super) fn unbounded() -> Allan {
        Allan::new(false, KEPT)
    }

    fn new(sliding: bool, keep: usize) -> Allan {
        Allan {
            points: VecDeque::with_capacity(keep + 1),
            moments: Cell::new(None),
            sliding,
            total: Z::zeros(),
            lags: Box::new([Lag::default(); LEVELS]),
            blocks: 0,
        }
    }

    /// Whether sums read back from a checkpoint could be a window's of `capacity` blocks (0:
    /// unbounded): as many points as it keeps at most, and finite sums.
    pub(super) fn is_sane(&self, capacity: usize) -> bool {
        let (sliding, keep) = if capacity > 0 {
            (true, capacity)
        } else {
            (false, KEPT)
        };
        self.sliding == sliding
            && self.points.len() <= keep + 1
            && self.total.iter().all(|v| v.is_finite())
            && self.points.iter().all(|p| p.is_finite())
    }

    /// Room for the points a window of `capacity` blocks (0: unbounded) keeps, once, so that a
    /// window read back does not grow its store block by block.
    pub(super) fn reserve(&mut self, capacity: usize) {
        let keep = if capacity > 0 { capacity } else { KEPT };
        self.points
            .reserve((keep + 1).saturating_sub(self.points.len()));
    }

    /// Forgets every block.
    pub(super) fn clear(&mut self) {
        self.points.clear();
        self.moments.set(None);
        self.total = Z::zeros();
        *self.lags = [Lag::default(); LEVELS];
        self.blocks = 0;
    }

    /// Adds the next block.
    pub(super) fn push(&mut self, block: &Accum) {
        if block.weight <= 0.0 {
            return;
        }
        let before = self.total;
        let turn = block.mean_turn();
        let u = unit(&block.accel);
        let at = |g: Vector3<f64>, x: Vector3<f64>, t: f64| {
            Z::from_column_slice(&[g.x, g.y, g.z, x.x, x.y, x.z, t])
        };
        let end = before + at(block.gyro, block.accel, block.weight);
        let mid = at(
            before.fixed_rows::<3>(0) + turn,
            u,
            before[6] + block.weight / 2.0,
        );
        self.total = end;
        self.points.push_back(Point { end, mid });
        self.moments.set(None);
        self.blocks += 1;
        let last = self.points.len() - 1;
        for (level, lag) in self.lags.iter_mut().enumerate() {
            let m = 1 << level;
            if last < 2 * m {
                break;
            }
            let p = &self.points;
            lag.add(&p[last - 2 * m], &p[last - m], &p[last], 1.0);
            lag.run += second(p, last, m);
            if last >= 3 * m {
                lag.run -= second(p, last - m, m);
            }
            if last + 1 >= 3 * m {
                lag.add_modified(&(lag.run / m as f64), 1.0);
            }
        }
        if !self.sliding && self.points.len() > KEPT {
            self.points.pop_front();
        }
    }

    /// Takes the oldest block out (a sliding window's front).
    pub(super) fn remove_front(&mut self) {
        if !self.sliding || self.points.is_empty() {
            return;
        }
        for (level, lag) in self.lags.iter_mut().enumerate() {
            let m = 1 << level;
            if self.points.len() <= 2 * m {
                break;
            }
            let p = &self.points;
            lag.add(&p[0], &p[m], &p[2 * m], -1.0);
            if p.len() >= 3 * m {
                lag.add_modified(&modified_from(p, 0, m), -1.0);
            }
            // The running sum holds every second difference of the last m; while there are
            // fewer than 3m points, that includes the one starting at the front.
            if p.len() <= 3 * m {
                lag.run -= second(p, 2 * m, m);
            }
        }
        self.points.pop_front();
        self.moments.set(None);
        self.blocks -= 1;
    }

    /// The same sums recomputed from the points held (a sliding window's, against rounding).
    pub(super) fn recompute(&mut self) {
        if !self.sliding {
            return;
        }
        *self.lags = [Lag::default(); LEVELS];
        let p = &self.points;
        for (level, lag) in self.lags.iter_mut().enumerate() {
            let m = 1 << level;
            for i in 2 * m..p.len() {
                lag.add(&p[i - 2 * m], &p[i - m], &p[i], 1.0);
            }
            for i in 0..(p.len() + 1).saturating_sub(3 * m) {
                lag.add_modified(&modified_from(p, i, m), 1.0);
            }
            lag.run = (p.len().saturating_sub(m).max(2 * m)..p.len())
                .fold(Z::zeros(), |acc, j| acc + second(p, j, m));
        }
    }

    /// The variance of the window's mean along `dir` (unit, body axes; rad²/s² or m²/s⁴), with
    /// `mean` the window's mean rate (gyro and corrected series) or specific force
    /// (accelerometers), `seconds` its length and `known_white` the sensor's white noise density
    /// (rad²/s or m²/s³: its datasheet's; 0, unknown: the fit's white part). `None` without a
    /// second difference to go on.
    pub(super) fn variance_of_mean(
        &self,
        series: Series,
        dir: &Vector3<f64>,
        mean: &Vector3<f64>,
        seconds: f64,
        known_white: f64,
    ) -> Option<f64> {
        let Observed {
            obs,
            k,
            fitted,
            parts,
            q,
            mid,
            block_s,
            most,
        } = self.observe(series, dir, mean, seconds)?;
        let [_, b, _] = parts;
        // The corrected rate's fit, where the accelerometers' noise hides the gyros', counts
        // only where it resolves more than what is known; a plain mean's white noise is what is
        // known where anything is (module doc).
        let a = if mid || known_white <= 0.0 {
            white_part(&obs[..fitted], &parts, known_white)
        } else {
            known_white
        };
        let t2 = seconds * seconds;
        let variance = if mid {
            // The corrected rate is a least-squares slope through every block: white rate
            // noise counts 6/5 of an endpoint difference, and a phase noise only by its power
            // at low frequencies, `12 s² / (n T²)` for one of `s²` independent between blocks.
            // The modified Allan variance (the phase averaged over the lag) measures that `s²`
            // where the vehicle's rocking, fast and bounded, has averaged away; under a few
            // lags, the plain fit's bounded part stands for it.
            let (mut weight, mut sum) = (0.0, 0.0);
            for (level, lag) in self.lags.iter().enumerate().skip(MODIFIED_FROM) {
                let m = 1usize << level;
                if m > most || lag.n_modified < 0.5 {
                    break;
                }
                let tau = m as f64 * block_s;
                let mvar = q.dot(&(lag.modified * q)) / (2.0 * tau * tau * lag.n_modified);
                let phase = (mvar - MODIFIED_WHITE * a / tau).max(0.0) * m as f64 * tau * tau / 3.0;
                let dof = (lag.n_modified / m as f64).max(1.0);
                weight += dof;
                sum += dof * phase;
            }
            let phase = if weight > 0.0 { sum / weight } else { b / 3.0 };
            RANDOM_WALK_SLOPE * a / seconds + 12.0 * phase / (self.blocks as f64 * t2)
        } else {
            // The plain mean is an endpoint difference, `(x(T) − x(0)) / T`: the sensor's white
            // noise counts `N² / T`, and the rest by the angle's spread at the ends. A parked
            // base's motion (vibration, rocking, a yaw wobble, a slow heading wander) is bounded
            // in angle: its ends differ by `2 s²` in variance, `s²` the spread of the angle
            // about its trend over the window, which the window measures directly (the detrended
            // phase's variance, less the `N² T / 15` white noise leaves in it), and never less
            // than the Allan variance says (below). No window tells such a motion from white
            // noise where its periods are as long as the window, neither by its Allan variance
            // nor by its spread (on the real record the vertical gyro fits a white part of 100
            // times the datasheet's, yet its 600 s means differ by 1/6 of what that white noise
            // would make them): what decides is the datasheet, which says the sensor's.
            let spread = self
                .spread(&q)
                .map_or(0.0, |(s, span)| (s - a * span * DETRENDED_WHITE).max(0.0));
            // What the lags up to half the window hold beyond the sensor's white noise and the
            // fit's bounded part, and beyond twice the Allan variance's own scatter: a wander of
            // the base as slow as the window, whose curve a trend line takes in part, counted as
            // a bounded angle of its lag, `s² = excess τ² / 3`, averaged over the lags that show
            // it with each octave's say equal (its degrees of freedom times its lag, about 3n/2
            // at every lag).
            let (sum, say) = obs[..k]
                .iter()
                .filter_map(|o| {
                    let model = a * o.columns[0] + b * o.columns[1];
                    let excess = o.avar - model * (1.0 + 2.0 * (2.0 / o.dof).sqrt());
                    let say = o.dof / o.columns[1].sqrt();
                    (excess > 0.0).then(|| (say * excess / o.columns[1], say))
                })
                .fold((0.0, 0.0), |(s, d), (x, w)| (s + x, d + w));
            let wander = if say > 0.0 { sum / say } else { 0.0 };
            a / seconds + 2.0 * spread.max((b + wander) / 3.0) / t2
        };
        Some(variance)
    }

    /// The variance of the phase `q · z` at the block ends held about its least-squares line in
    /// time, and the seconds those ends span; `None` under three points.
    fn spread(&self, q: &Z) -> Option<(f64, f64)> {
        let n = self.points.len();
        if n < 3 {
            return None;
        }
        let scatter = self.moments.get().unwrap_or_else(|| {
            // About the mean and the line from the first end to the last, against rounding: the
            // integrals grow without bound (the velocity along up by g every second), their
            // spread is a few microradians. Time stays as it is, about its mean, for the fit.
            let (first, last) = (self.points[0].end, self.points[n - 1].end);
            let rate = (last - first) / (last[6] - first[6]).max(f64::MIN_POSITIVE);
            let mean = self.points.iter().fold(Z::zeros(), |m, p| m + p.end) / n as f64;
            let scatter = self.points.iter().fold(Outer::zeros(), |s, p| {
                let dt = p.end[6] - mean[6];
                let mut d = p.end - mean - rate * dt;
                d[6] = dt;
                s + d * d.transpose()
            });
            self.moments.set(Some(scatter));
            scatter
        });
        // The phase's own trend (its time coefficient) drops out of the residual; leaving it
        // out keeps the quadratic form free of the trend the scatter was taken without.
        let mut q = *q;
        q[6] = 0.0;
        let sq = scatter * q;
        let (yy, ty, tt) = (q.dot(&sq), sq[6], scatter[(6, 6)]);
        let residual = if tt > 0.0 { yy - ty * ty / tt } else { yy };
        let span = self.points[n - 1].end[6] - self.points[0].end[6];
        Some(((residual / n as f64).max(0.0), span))
    }

    /// The Allan variance of the series along `dir` at each octave lag up to half the window,
    /// and the fit of those up to a quarter of it.
    fn observe(
        &self,
        series: Series,
        dir: &Vector3<f64>,
        mean: &Vector3<f64>,
        seconds: f64,
    ) -> Option<Observed> {
        if self.blocks < 3 || seconds <= 0.0 {
            return None;
        }
        let block_s = seconds / self.blocks as f64;
        // The direction as a linear form of z: its phase along `dir`, less the mean's drift.
        let d = *dir;
        let zero = Vector3::zeros();
        let (q, mid) = match series {
            Series::Gyro => (form(&d, &zero, -d.dot(mean)), false),
            Series::Accel => (form(&zero, &d, -d.dot(mean)), false),
            Series::Corrected { up } => (form(&d, &-up.cross(&d), -d.dot(mean)), true),
        };
        let most = ((self.blocks as f64 * MAX_LAG_FRACTION) as usize).max(1);
        let wander_most = ((self.blocks as f64 * WANDER_LAG_FRACTION) as usize).max(1);
        // Lags observed (up to `wander_most`), of which the first `fitted` (up to `most`).
        let (mut k, mut fitted) = (0, 0);
        let mut obs = [Obs::default(); LEVELS];
        for (level, lag) in self.lags.iter().enumerate() {
            let m = 1usize << level;
            if m > wander_most || lag.n < 0.5 {
                break;
            }
            if m <= most {
                fitted += 1;
            }
            let tau = m as f64 * block_s;
            let sums = if mid { &lag.mid } else { &lag.end };
            let avar = (q.dot(&(sums * q)) / (2.0 * tau * tau * lag.n)).max(0.0);
            // A block-mean phase keeps 1 − 1/(2m) of white noise's Allan variance.
            let white = if mid { 1.0 - 0.5 / m as f64 } else { 1.0 } / tau;
            // Degrees of freedom of an overlapping Allan variance, white noise (about 3N/2m).
            let dof = lag.n.min(1.5 * lag.n / m as f64).max(1.0);
            obs[k] = Obs {
                columns: [white, 1.0 / (tau * tau), 1.0],
                avar,
                dof,
            };
            k += 1;
        }
        let parts = fit(&obs[..fitted])?;
        Some(Observed {
            obs,
            k,
            fitted,
            parts,
            q,
            mid,
            block_s,
            most,
        })
    }
}

/// A series' Allan variances at its octave lags (`obs[..k]`), the fit of the first `fitted`,
/// the linear form `q` of the phase along the direction, whether it is the block-mean series,
/// the block length and the longest lag fitted, blocks.
struct Observed {
    obs: [Obs; LEVELS],
    k: usize,
    fitted: usize,
    parts: Parts,
    q: Z,
    mid: bool,
    block_s: f64,
    most: usize,
}

/// The white part of a fit whose series holds at least `known` (0: nothing known): the fit's
/// where it is resolved above `known`, by [`RESOLVED`] of its own standard error, else `known`.
/// Where other noise dominates every lag (the accelerometers' noise in the sway-corrected
/// rate), the fitted white part scatters from 0 to several times the true one; the larger of
/// it and the datasheet's would then be biased high by most of that scatter (the corrected
/// horizontal rate's σ² 1.8× its variance for a tactical IMU in the wind, the latitude's 1.4×).
fn white_part(obs: &[Obs], parts: &Parts, known: f64) -> f64 {
    let fitted = parts[0];
    if known <= 0.0 {
        return fitted;
    }
    // A variance that is not a positive number (a singular fit) resolves nothing.
    let resolved = crate::fit::part_variances(obs, parts)
        .is_some_and(|v| v[0].is_finite() && v[0] > 0.0 && fitted - known > RESOLVED * v[0].sqrt());
    if resolved { fitted } else { known }
}

/// The linear form on z = (gyro, velocity or direction, time) with those three parts.
fn form(g: &Vector3<f64>, x: &Vector3<f64>, t: f64) -> Z {
    Z::from_column_slice(&[g.x, g.y, g.z, x.x, x.y, x.z, t])
}

/// The parts of an Allan variance: `white / τ + bounded / τ² + flat`, each ≥ 0.
type Parts = [f64; 3];
type Obs = crate::fit::Obs<3>;

/// The non-negative weighted fit of the lags by the three [`Parts`] ([`crate::fit::fit_parts`]).
fn fit(obs: &[Obs]) -> Option<Parts> {
    crate::fit::fit_parts(obs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// A 1 s block whose mean gyro rate is `rate` (about x) and specific force 9.8 m/s² up.
    fn block(rate: f64) -> Accum {
        let mut b = Accum::default();
        b.add(
            1.0,
            &Vector3::new(rate, 0.0, 0.0),
            &Vector3::new(0.0, 0.0, 9.8),
        );
        b
    }

    /// Blocks of a rate `omega` with white rate noise (`white`, rad/√s) and a bounded phase
    /// noise at the block ends (`phase`, rad), seeded.
    fn blocks(n: usize, omega: f64, white: f64, phase: f64, seed: u64) -> Vec<Accum> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let mut last = 0.0;
        (0..n)
            .map(|_| {
                let theta = phase * normal();
                let rate = omega + white * normal() + theta - last;
                last = theta;
                block(rate)
            })
            .collect()
    }

    /// The mean over seeds of the variance of a 300-block window's mean along x.
    fn mean_variance(white: f64, phase: f64) -> f64 {
        let seeds = 40;
        (0..seeds)
            .map(|seed| {
                let mut a = Allan::unbounded();
                for b in blocks(300, 7e-5, white, phase, seed) {
                    a.push(&b);
                }
                a.variance_of_mean(
                    Series::Gyro,
                    &Vector3::x(),
                    &Vector3::new(7e-5, 0.0, 0.0),
                    300.0,
                    0.0,
                )
                .unwrap()
            })
            .sum::<f64>()
            / seeds as f64
    }

    #[test]
    fn white_rate_noise_falls_as_one_over_t() {
        let white = 1e-6;
        let v = mean_variance(white, 0.0);
        let want = white * white / 300.0;
        assert!((v / want - 1.0).abs() < 0.1, "{v:e} vs {want:e}");
    }

    #[test]
    fn a_bounded_angle_falls_as_one_over_t_squared() {
        // A phase noise of 1e-5 rad at each block end moves a 300 s mean by √2 of it over 300 s;
        // the spread of the blocks would say 300 times that variance.
        let phase = 1e-5;
        let v = mean_variance(1e-9, phase);
        let want = 2.0 * phase * phase / (300.0 * 300.0);
        assert!(v / want > 0.7 && v / want < 1.5, "{v:e} vs {want:e}");
        let spread = 2.0 * phase * phase / 300.0;
        assert!(v < spread / 100.0);
    }

    #[test]
    fn a_wander_as_slow_as_the_window_is_counted() {
        // A parked vehicle's heading: a bounded wander whose period is near the window's, so
        // that only lags past a quarter of the window see it. It moves a 300 s mean by its
        // ends' difference, (ψ(T) − ψ(0)) / T; over random phases, σ must hold that.
        let (amplitude, period, white, bounded) = (1e-4, 250.0, 1e-7, 1e-5);
        let (mut estimated, mut truth) = (0.0, 0.0);
        let seeds = 40;
        for seed in 0..seeds {
            let phase = std::f64::consts::TAU * seed as f64 / seeds as f64;
            let psi = |t: f64| amplitude * (std::f64::consts::TAU * t / period + phase).sin();
            let mut a = Allan::unbounded();
            for (i, b) in blocks(300, 7e-5, white, bounded, seed).iter().enumerate() {
                let mut b = *b;
                b.gyro.x += psi(i as f64 + 1.0) - psi(i as f64);
                a.push(&b);
            }
            let mean = 7e-5 + (psi(300.0) - psi(0.0)) / 300.0;
            estimated += a
                .variance_of_mean(
                    Series::Gyro,
                    &Vector3::x(),
                    &Vector3::new(mean, 0.0, 0.0),
                    300.0,
                    0.0,
                )
                .unwrap();
            truth += ((psi(300.0) - psi(0.0)) / 300.0).powi(2)
                + white * white / 300.0
                + 2.0 * (bounded / 300.0).powi(2);
        }
        let ratio = estimated / truth;
        assert!(
            ratio > 0.8 && ratio < 2.0,
            "σ² / the mean's variance: {ratio}"
        );
    }

    #[test]
    fn a_sliding_window_s_sums_are_those_of_its_blocks() {
        let all = blocks(700, 7e-5, 1e-6, 1e-6, 3);
        let mut sliding = Allan::sliding(302);
        for (i, b) in all.iter().enumerate() {
            sliding.push(b);
            if i >= 300 {
                sliding.remove_front();
            }
        }
        let mut fresh = Allan::sliding(302);
        for b in &all[all.len() - 300..] {
            fresh.push(b);
        }
        assert_eq!(sliding.blocks, fresh.blocks);
        for (level, (a, b)) in sliding.lags.iter().zip(fresh.lags.iter()).enumerate() {
            assert_eq!(a.n, b.n, "level {level}");
            assert_eq!(a.n_modified, b.n_modified);
            for (what, x, y) in [
                ("end", &a.end, &b.end),
                ("mid", &a.mid, &b.mid),
                ("modified", &a.modified, &b.modified),
            ] {
                let off = (x - y).norm() / y.norm().max(1e-300);
                assert!(off <= 1e-6, "level {level} {what}: {off:e}");
            }
            assert!((a.run - b.run).norm() <= 1e-6 * b.run.norm().max(1e-300));
        }
        let mut recomputed = sliding.clone();
        recomputed.recompute();
        for (a, b) in sliding.lags.iter().zip(recomputed.lags.iter()) {
            assert!((a.modified - b.modified).norm() <= 1e-6 * b.modified.norm().max(1e-300));
            assert!((a.run - b.run).norm() <= 1e-6 * b.run.norm().max(1e-300));
        }
    }

    #[test]
    fn an_unbounded_window_keeps_a_bounded_number_of_points() {
        let mut a = Allan::unbounded();
        for b in blocks(2 * KEPT + 10, 7e-5, 1e-6, 0.0, 5) {
            a.push(&b);
        }
        assert_eq!(a.points.len(), KEPT);
        assert_eq!(a.blocks, 2 * KEPT + 10);
        assert!(a.lags[LEVELS - 1].n > 0.0);
    }
}
