//! The overlapping Allan deviation of a sampled rate, in one pass and bounded memory.
//!
//! For samples `y_i` every `τ0` (a rate: °/h, m/s²…), the phase is `x_0 = 0`, `x_{i+1} = x_i +
//! y_i τ0`, and at `τ = m τ0`
//!
//! ```text
//! σ²(τ) = Σ_i (x_{i+2m} − 2 x_{i+m} + x_i)² / (2 τ² (N − 2m))      (N phase points)
//! ```
//!
//! the overlapping estimator (IEEE 1139; allantools' `oadev` with `data_type="freq"`). Every
//! start `i` is used up to `m = ``FULL_OVERLAP`; beyond, the starts are thinned to every
//! `d = m / FULL_OVERLAP`-th (each term still exact), which keeps `2 FULL_OVERLAP + 1` phases
//! per octave whatever the record's length: neighbouring terms share all but `d` of their `2m`
//! samples, so the thinned mean differs from the full one far less than either's own
//! uncertainty. τ is octave-spaced (`m = 1, 2, 4, …`); a constant is taken off the rate first
//! (the first sample), which changes no second difference and keeps the phase small for f64.

use crate::fit::{Obs, dot, fit_parts_scored};

/// Up to this `m` every overlapping start is used; beyond, every `m / FULL_OVERLAP`-th.
pub(crate) const FULL_OVERLAP: u64 = 1024;
/// The largest octave kept, `m = 2^MAX_OCTAVE` (at 1 kHz, 12 days).
const MAX_OCTAVE: u32 = 30;
/// Octaves with every start used: `m = 1 … FULL_OVERLAP`.
const FULL_OCTAVES: usize = FULL_OVERLAP.trailing_zeros() as usize + 1;

/// A ring of the last phases, `C` channels each; its capacity a power of two.
#[derive(Clone, Debug)]
struct Ring<const C: usize> {
    data: Vec<[f64; C]>,
    mask: u64,
}

impl<const C: usize> Ring<C> {
    fn new(keep: u64) -> Ring<C> {
        let cap = (keep + 1).next_power_of_two();
        Ring {
            data: vec![[0.0; C]; cap as usize],
            mask: cap - 1,
        }
    }

    #[inline(always)]
    fn at(&self, index: u64) -> &[f64; C] {
        &self.data[(index & self.mask) as usize]
    }

    #[inline(always)]
    fn set(&mut self, index: u64, x: [f64; C]) {
        self.data[(index & self.mask) as usize] = x;
    }
}

/// One τ: its sums of squared second differences.
#[derive(Clone, Debug)]
struct Octave<const C: usize> {
    m: u64,
    /// Starts used: every `d`-th (1 up to [`FULL_OVERLAP`]).
    d: u64,
    /// Phases every `d` samples, the last `2 m / d + 1` (none for `d = 1`: the shared ring).
    ring: Option<Ring<C>>,
    sum: [f64; C],
    terms: u64,
}

/// The overlapping Allan deviation of `C` channels sampled every `tau0_s`, fed one sample at a
/// time ([`AllanStream::push`]); memory does not grow with the record.
#[derive(Clone, Debug)]
pub struct AllanStream<const C: usize> {
    tau0_s: f64,
    /// The first sample, taken off every sample.
    offset: Option<[f64; C]>,
    /// The newest phase and its index (phase points so far − 1).
    x: [f64; C],
    n: u64,
    /// The last `2 FULL_OVERLAP + 1` phases, for every octave with `d = 1`.
    recent: Ring<C>,
    octaves: Vec<Octave<C>>,
}

/// The deviation at one τ.
#[derive(Clone, Debug, PartialEq)]
pub struct AllanPoint<const C: usize> {
    /// τ, seconds.
    pub tau_s: f64,
    /// `m`: τ in samples.
    pub m: u64,
    /// The overlapping Allan deviation per channel, in the samples' unit.
    pub adev: [f64; C],
    /// Non-overlapping clusters of `m` samples in the record: what the deviation's confidence
    /// rests on.
    pub clusters: u64,
    /// Second differences averaged (overlapping, thinned past `FULL_OVERLAP`).
    pub terms: u64,
}

impl<const C: usize> AllanPoint<C> {
    /// The 1σ relative uncertainty of each deviation, `1 / √(2 (K − 1))` for `K` clusters
    /// (IEEE 952 Annex C: white noise, non-overlapping; the overlapping estimate is no worse).
    pub fn relative_error(&self) -> f64 {
        1.0 / (2.0 * (self.clusters.max(2) - 1) as f64).sqrt()
    }
}

impl<const C: usize> AllanStream<C> {
    /// A stream of samples `tau0_s` apart (the device's sample interval, > 0).
    pub fn new(tau0_s: f64) -> AllanStream<C> {
        let octaves = (0..=MAX_OCTAVE)
            .map(|k| {
                let m = 1u64 << k;
                let d = (m / FULL_OVERLAP).max(1);
                Octave {
                    m,
                    d,
                    ring: (d > 1).then(|| Ring::new(2 * (m / d))),
                    sum: [0.0; C],
                    terms: 0,
                }
            })
            .collect();
        AllanStream {
            tau0_s,
            offset: None,
            x: [0.0; C],
            n: 0,
            recent: Ring::new(2 * FULL_OVERLAP),
            octaves,
        }
    }

    /// Samples taken so far.
    pub fn samples(&self) -> u64 {
        if self.offset.is_some() { self.n } else { 0 }
    }

    /// Takes the next sample.
    #[inline]
    pub fn push(&mut self, y: &[f64; C]) {
        let offset = *self.offset.get_or_insert(*y);
        for c in 0..C {
            self.x[c] += (y[c] - offset[c]) * self.tau0_s;
        }
        self.n += 1;
        let (n, x) = (self.n, self.x);
        self.recent.set(n, x);
        let (full, thinned) = self.octaves.split_at_mut(FULL_OCTAVES);
        for o in full {
            if n < 2 * o.m {
                // Nor any longer one yet.
                break;
            }
            let (a, b) = (self.recent.at(n - o.m), self.recent.at(n - 2 * o.m));
            for c in 0..C {
                let e = x[c] - 2.0 * a[c] + b[c];
                o.sum[c] += e * e;
            }
            o.terms += 1;
        }
        for o in thinned {
            if n % o.d != 0 {
                // Every longer octave's d is a multiple of this one's.
                break;
            }
            let j = n / o.d;
            let k = o.m / o.d;
            let ring = o.ring.as_mut().expect("a thinned octave has its ring");
            ring.set(j, x);
            if j >= 2 * k {
                let (a, b) = (ring.at(j - k), ring.at(j - 2 * k));
                for c in 0..C {
                    let e = x[c] - 2.0 * a[c] + b[c];
                    o.sum[c] += e * e;
                }
                o.terms += 1;
            }
        }
    }

    /// The deviation at every τ with at least one term, shortest first.
    pub fn deviations(&self) -> Vec<AllanPoint<C>> {
        self.octaves
            .iter()
            .filter(|o| o.terms > 0)
            .map(|o| {
                let tau = o.m as f64 * self.tau0_s;
                let adev = o
                    .sum
                    .map(|s| (s / (2.0 * tau * tau * o.terms as f64)).sqrt());
                AllanPoint {
                    tau_s: tau,
                    m: o.m,
                    adev,
                    clusters: self.n / o.m,
                    terms: o.terms,
                }
            })
            .collect()
    }
}

/// A noise term read off an Allan deviation curve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Term {
    /// The coefficient, in the samples' unit and seconds (see [`NoiseTerms`]).
    pub value: f64,
    /// Its 1σ relative uncertainty: that of the τ where the term is the largest share of the
    /// fitted curve (the clusters there).
    pub relative_error: f64,
    /// That τ, seconds.
    pub tau_s: f64,
}

/// The noise terms of one channel (IEEE 952 Annex C), from the non-negative fit of its Allan
/// variance by
///
/// ```text
/// σ²(τ) = 3 Q²/τ² + N²/τ + (2 ln 2 / π) F² + K² τ / 3 + S² M(τ / T)
/// M(x) = (2 / x) (1 − (3 − 4 e^−x + e^−2x) / (2 x))
/// ```
///
/// (`fit_parts`, each τ weighed by its degrees of freedom), the last part an exponentially
/// correlated (first-order Markov) bias of spread `S` and correlation time `T`, `T` the one of a
/// half-octave grid that fits best. Bias instability shows as either: flicker's flat floor, or
/// a Markov bump that rises like a rate random walk below `T` and falls like white noise above
/// it, which a flat part alone would read as a random walk and a rate random walk. Units for
/// samples in `u` (°/h, m/s²…) and τ in seconds: `Q` in `u·s` (quantisation), `N` in `u·√s`
/// (angle or velocity random walk; a gyro in °/h has `N/60` in °/√h), `K` in `u/√s` (rate
/// random walk). Bias instability `B` is read as IEEE 952 reads the floor, its peak Allan
/// deviation over 0.664: `B² = F² + 0.381 S² / 0.441` (0.381 the peak of `M`, at `τ = 1.89 T`,
/// where `B` is 0.93 `S`). A term the fit sets to zero is `None`: the record does not show it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseTerms {
    /// Quantisation.
    pub quantization: Option<Term>,
    /// Random walk of the integral (white noise of the samples).
    pub random_walk: Option<Term>,
    /// Bias instability.
    pub bias_instability: Option<Term>,
    /// The correlation time of a Markov bias instability, seconds (`None`: flicker alone).
    pub bias_correlation_s: Option<f64>,
    /// Rate random walk.
    pub rate_random_walk: Option<Term>,
    /// The fitted parts `[Q², N², F², K², S²]` and the Markov part's `T`, for [`NoiseTerms::adev`].
    parts: [f64; 5],
    correlation_s: f64,
}

/// The flat term's Allan variance per unit of `B²`: `2 ln 2 / π` (0.664²).
const FLICKER: f64 = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;

/// The peak of a first-order Markov process's Allan variance per unit of its variance: `M(x)`'s
/// maximum, at `x = τ / T = 1.8926`.
const MARKOV_PEAK: f64 = 0.381_138_658;

/// What each part of [`NoiseTerms::fit`] costs in χ²: white noise nothing (every record has
/// it), quantisation and flicker 8, a rate random walk and the Markov part 16 (the two read the
/// same rise; the Markov part is two parameters, its spread and its correlation time, and at
/// equal price the bump wins where the record shows its fall). A part is kept where it lowers
/// χ² by more than it costs. Nominally 8 is a 2.8σ gain for one parameter, but the octaves'
/// estimates share samples, so χ² overstates small excesses: with the Markov part at 8, white
/// records showed a bias instability in 5 of 40 seeds, at 16 in 1 (the tests).
const COST: [f64; 5] = [8.0, 0.0, 8.0, 16.0, 16.0];

/// The degrees of freedom of an overlapping Allan variance of white rate noise (Howe, Allan and
/// Barnes 1981; Riley, NIST SP 1065 §5.3): `(3 (c − 1) / 2 − 2 (c − 2) / c) · 4m² / (4m² + 5)`
/// for `c` clusters of `m` samples, about `3c/2 − 2`: at a few clusters far fewer than `3c/2`,
/// which would let the last τ, the noisiest, pull a term into the fit.
fn dof<const C: usize>(p: &AllanPoint<C>) -> f64 {
    let (c, m) = (p.clusters as f64, p.m as f64);
    let edf = (1.5 * (c - 1.0) - 2.0 * (c - 2.0) / c) * (4.0 * m * m / (4.0 * m * m + 5.0));
    edf.min(p.terms as f64).max(1.0)
}

/// Each part's Allan variance per unit at `tau`, the Markov part's correlation time `correlation_s`.
fn columns(tau: f64, correlation_s: f64) -> [f64; 5] {
    [
        3.0 / (tau * tau),
        1.0 / tau,
        FLICKER,
        tau / 3.0,
        markov(tau / correlation_s),
    ]
}

/// A first-order Markov process's Allan variance per unit of its variance, at `x = τ / T`.
fn markov(x: f64) -> f64 {
    if x < 1e-3 {
        // The series, where the closed form cancels.
        return x * (2.0 / 3.0 - x * (0.5 - x * 7.0 / 30.0));
    }
    let bracket = 3.0 - 4.0 * (-x).exp() + (-2.0 * x).exp();
    (2.0 / x * (1.0 - bracket / (2.0 * x))).max(0.0)
}

impl NoiseTerms {
    /// The fitted curve: the Allan deviation the terms add up to at `tau_s` (0 for no fit).
    pub fn adev(&self, tau_s: f64) -> f64 {
        let columns = columns(tau_s, self.correlation_s);
        dot(&columns, &self.parts).max(0.0).sqrt()
    }

    /// The terms of the mean Allan variance of `channels` of `points` (those with at least two
    /// clusters): one channel's own, or a triad's (its axes' records are independent, so the
    /// mean has their degrees of freedom added, and a term too small to show on one axis may
    /// show on three).
    pub fn fit<const C: usize>(points: &[AllanPoint<C>], channels: &[usize]) -> NoiseTerms {
        let used: Vec<&AllanPoint<C>> = points.iter().filter(|p| p.clusters >= 2).collect();
        let (Some(first), Some(last)) = (used.first(), used.last()) else {
            return NoiseTerms::default();
        };
        if channels.is_empty() {
            return NoiseTerms::default();
        }
        let k = channels.len() as f64;
        let observe = |correlation_s: f64| -> Vec<Obs<5>> {
            used.iter()
                .map(|p| Obs {
                    columns: columns(p.tau_s, correlation_s),
                    avar: channels.iter().map(|&c| p.adev[c] * p.adev[c]).sum::<f64>() / k,
                    dof: k * dof(p),
                })
                .collect()
        };
        // Correlation times whose bump the record shows whole: from 8 of its shortest τ (below,
        // the bump is white noise) to half its longest (beyond, a rate random walk).
        let (lowest, highest) = (8.0 * first.tau_s, 0.5 * last.tau_s);
        let grid = (0..)
            .map(|k| lowest * std::f64::consts::SQRT_2.powi(k))
            .take_while(|t| *t <= highest);
        let mut best: Option<(f64, Vec<Obs<5>>, [f64; 5], f64)> = None;
        for correlation_s in grid.chain([highest.max(lowest)]) {
            let obs = observe(correlation_s);
            if let Some((parts, miss)) = fit_parts_scored(&obs, &COST)
                && best.as_ref().is_none_or(|b| miss < b.3)
            {
                best = Some((correlation_s, obs, parts, miss));
            }
        }
        let Some((correlation_s, obs, parts, _)) = best else {
            return NoiseTerms::default();
        };
        let term = |share_of: &dyn Fn(&Obs<5>) -> f64, value: f64| -> Option<Term> {
            if value.is_nan() || value <= 0.0 {
                return None;
            }
            // Where this part is the largest share of the fitted curve.
            let (p, _) = used.iter().zip(&obs).fold((used[0], -1.0), |best, (p, o)| {
                let share = share_of(o) / dot(&o.columns, &parts).max(f64::MIN_POSITIVE);
                if share > best.1 { (*p, share) } else { best }
            });
            Some(Term {
                value,
                relative_error: p.relative_error() / k.sqrt(),
                tau_s: p.tau_s,
            })
        };
        let part = |i: usize| term(&|o: &Obs<5>| o.columns[i] * parts[i], parts[i].sqrt());
        let bias = (parts[2] + parts[4] * MARKOV_PEAK / FLICKER).sqrt();
        NoiseTerms {
            quantization: part(0),
            random_walk: part(1),
            bias_instability: term(
                &|o: &Obs<5>| o.columns[2] * parts[2] + o.columns[4] * parts[4],
                bias,
            ),
            bias_correlation_s: (parts[4] > 0.0).then_some(correlation_s),
            rate_random_walk: part(3),
            parts,
            correlation_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// The textbook estimator over every start, from the whole record (allantools' `oadev`).
    fn brute(y: &[f64], tau0: f64, m: usize) -> f64 {
        let mut x = vec![0.0];
        for v in y {
            x.push(x.last().unwrap() + v * tau0);
        }
        let n = x.len();
        let s: f64 = (0..n - 2 * m)
            .map(|i| (x[i + 2 * m] - 2.0 * x[i + m] + x[i]).powi(2))
            .sum();
        (s / (2.0 * (m as f64 * tau0).powi(2) * (n - 2 * m) as f64)).sqrt()
    }

    fn gauss(rng: &mut ChaCha8Rng) -> f64 {
        StandardNormal.sample(rng)
    }

    #[test]
    fn it_is_the_overlapping_estimator_where_every_start_is_used() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // White rate noise with a random walk and an offset.
        let mut walk = 0.0;
        let y: Vec<f64> = (0..20_000)
            .map(|_| {
                walk += 0.01 * gauss(&mut rng);
                15.0 + gauss(&mut rng) + walk
            })
            .collect();
        let mut a = AllanStream::<1>::new(0.001);
        for v in &y {
            a.push(&[*v]);
        }
        let points = a.deviations();
        assert_eq!(points.last().unwrap().m, 8192);
        for p in &points {
            let want = brute(&y, 0.001, p.m as usize);
            let tol = if p.m <= FULL_OVERLAP { 1e-9 } else { 0.01 };
            assert!(
                (p.adev[0] / want - 1.0).abs() < tol,
                "m {}: {} vs {want}",
                p.m,
                p.adev[0]
            );
        }
    }

    #[test]
    fn thinned_starts_stay_within_a_percent_of_all_starts() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let y: Vec<f64> = (0..400_000).map(|_| gauss(&mut rng)).collect();
        let mut a = AllanStream::<1>::new(1.0);
        for v in &y {
            a.push(&[*v]);
        }
        for p in a.deviations().iter().filter(|p| p.m > FULL_OVERLAP) {
            let want = brute(&y, 1.0, p.m as usize);
            assert!((p.adev[0] / want - 1.0).abs() < 0.01, "m {}", p.m);
            // And white noise's σ/√τ, within the clusters' own uncertainty.
            let white = 1.0 / (p.m as f64).sqrt();
            assert!((p.adev[0] / white - 1.0).abs() < 3.0 * p.relative_error());
        }
    }

    /// White noise and a first-order Markov bias, one sample a second.
    fn white_and_markov(
        n: usize,
        white: f64,
        spread: f64,
        correlation_s: f64,
        seed: u64,
    ) -> Vec<AllanPoint<1>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = (-1.0 / correlation_s).exp();
        let mut bias = spread * gauss(&mut rng);
        let mut stream = AllanStream::<1>::new(1.0);
        for _ in 0..n {
            bias = a * bias + spread * (1.0 - a * a).sqrt() * gauss(&mut rng);
            stream.push(&[white * gauss(&mut rng) + bias]);
        }
        stream.deviations()
    }

    #[test]
    fn a_markov_bias_is_read_as_its_bump_not_as_a_rate_random_walk() {
        // 1000 correlation times, the bump's peak 3× the white noise there: B = 0.93 S.
        let points = white_and_markov(300_000, 1.0, 0.1, 300.0, 11);
        let t = NoiseTerms::fit(&points, &[0]);
        let b = t.bias_instability.expect("the bump is shown").value;
        assert!((b / (0.9298 * 0.1) - 1.0).abs() < 0.1, "B {b}");
        let tc = t.bias_correlation_s.expect("a Markov bias");
        assert!((tc / 300.0).log2().abs() <= 1.0, "T {tc}");
        assert!((t.random_walk.unwrap().value - 1.0).abs() < 0.02);
        assert!(t.rate_random_walk.is_none(), "{t:?}");
    }

    #[test]
    fn the_fit_shows_a_bias_instability_where_there_is_one_and_rarely_where_there_is_none() {
        // 40 records of white noise alone, and 40 with a bump whose peak is 1.3× the white
        // noise's Allan deviation there: the price of each part keeps false ones rare (the
        // octaves' estimates are correlated, so χ² overstates a small excess).
        let (mut false_ones, mut missed) = (0, 0);
        for seed in 0..40 {
            let t = NoiseTerms::fit(&white_and_markov(200_000, 1.0, 0.0, 300.0, seed), &[0]);
            assert!((t.random_walk.unwrap().value - 1.0).abs() < 0.01);
            if t.bias_instability.is_some() || t.rate_random_walk.is_some() {
                false_ones += 1;
            }
            let t = NoiseTerms::fit(
                &white_and_markov(200_000, 1.0, 0.1, 300.0, 100 + seed),
                &[0],
            );
            if t.bias_instability
                .is_none_or(|b| (b.value / (0.9298 * 0.1) - 1.0).abs() > 0.3)
            {
                missed += 1;
            }
        }
        assert!(
            false_ones <= 2,
            "{false_ones} of 40 white records show a bias instability"
        );
        assert_eq!(
            missed, 0,
            "{missed} of 40 bumps missed or more than 30 % off"
        );
    }

    #[test]
    fn a_rate_random_walk_is_read_as_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut stream, mut walk) = (AllanStream::<1>::new(1.0), 0.0);
        for _ in 0..200_000 {
            walk += 0.01 * gauss(&mut rng);
            stream.push(&[gauss(&mut rng) + walk]);
        }
        let t = NoiseTerms::fit(&stream.deviations(), &[0]);
        let k = t.rate_random_walk.expect("the walk is shown").value;
        assert!((k / 0.01 - 1.0).abs() < 0.2, "K {k}: {t:?}");
        assert!((t.random_walk.unwrap().value - 1.0).abs() < 0.02);
    }

    #[test]
    fn the_markov_columns_series_meets_its_closed_form() {
        for x in [0.9e-3f64, 1.1e-3] {
            let closed = 2.0 / x * (1.0 - (3.0 - 4.0 * (-x).exp() + (-2.0 * x).exp()) / (2.0 * x));
            assert!((markov(x) / closed - 1.0).abs() < 1e-6, "{x}");
        }
        // Its peak: 0.381 at 1.89.
        let peak = (1..10_000)
            .map(|i| markov(i as f64 * 1e-3))
            .fold(0.0, f64::max);
        assert!((peak / MARKOV_PEAK - 1.0).abs() < 1e-6);
    }

    #[test]
    fn memory_does_not_grow_with_the_record() {
        let a = AllanStream::<6>::new(0.001);
        let size = |a: &AllanStream<6>| {
            a.recent.data.len()
                + a.octaves
                    .iter()
                    .map(|o| o.ring.as_ref().map_or(0, |r| r.data.len()))
                    .sum::<usize>()
        };
        let before = size(&a);
        let mut b = a.clone();
        for i in 0..100_000 {
            b.push(&[i as f64; 6]);
        }
        assert_eq!(size(&b), before);
        // 6 channels of f64: under 8 MiB whatever the length.
        assert!(before * 6 * 8 < 8 << 20, "{before}");
    }
}
