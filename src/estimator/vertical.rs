//! The turn about the vertical, which a sway about horizontal axes does not reach: each
//! block's [`vertical_turn`], and the noise level of the window's mean vertical rate from it,
//! block by block ([`VerticalRates`]) and in batches that double ([`VerticalBatches`]). The sway
//! analysis tests and scales its correction with them.

use super::sums::Accum;
use nalgebra::Vector3;

/// Most batches [`VerticalBatches`] keeps; when full, neighbours merge and batches double.
pub(super) const MAX_VERTICAL_BATCHES: usize = 32;

/// The turn about the vertical, summed in batches of consecutive blocks that double in length
/// as the window grows, so that there are always 16 to 32 of them.
///
/// Why batches, not blocks: a rocking vehicle also turns a little about the vertical (two tilts
/// in sequence make a small yaw, the coning), a bounded jitter whose variance falls as 1/L² with
/// the averaging length L, against 1/L for white noise. Over 1 s blocks it can be half the white
/// noise of a navigation-grade gyro; over the longer batches it fades, while 16–32 batches keep
/// the estimate's own spread small.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct VerticalBatches {
    /// (seconds, vertical turn) of each full batch.
    batches: [(f64, f64); MAX_VERTICAL_BATCHES],
    full: usize,
    /// Blocks per batch.
    len: usize,
    /// The batch being filled: seconds, turn, blocks.
    pending: (f64, f64, usize),
}

impl VerticalBatches {
    /// Of a run of blocks, each given by its seconds and [`vertical_turn`]: the batches that
    /// [`VerticalBatches::push`]ing them in turn makes (the same grouping; the same sums to
    /// rounding, each batch summed in order where pushing merges pairs), in one pass of
    /// additions once their number is known. A sliding window makes its batches this way at
    /// every block close under sway.
    pub(super) fn of<I>(blocks: I) -> Self
    where
        I: IntoIterator<Item = (f64, f64)>,
        I::IntoIter: Clone,
    {
        let blocks = blocks.into_iter().filter(|(weight, _)| *weight > 0.0);
        let n = blocks.clone().count();
        // Pushing doubles the batches' length each time they would reach the most kept.
        let mut len = 1;
        while n / len >= MAX_VERTICAL_BATCHES {
            len *= 2;
        }
        let mut v = VerticalBatches {
            len,
            ..VerticalBatches::default()
        };
        for (weight, turn) in blocks {
            v.pending = (v.pending.0 + weight, v.pending.1 + turn, v.pending.2 + 1);
            if v.pending.2 == len {
                v.batches[v.full] = (v.pending.0, v.pending.1);
                v.full += 1;
                v.pending = (0.0, 0.0, 0);
            }
        }
        v
    }

    /// Adds the next block, given by its seconds and [`vertical_turn`].
    pub(super) fn push(&mut self, weight: f64, turn: f64) {
        if weight <= 0.0 {
            return;
        }
        self.len = self.len.max(1);
        self.pending.0 += weight;
        self.pending.1 += turn;
        self.pending.2 += 1;
        if self.pending.2 < self.len {
            return;
        }
        self.batches[self.full] = (self.pending.0, self.pending.1);
        self.full += 1;
        self.pending = (0.0, 0.0, 0);
        if self.full == MAX_VERTICAL_BATCHES {
            for i in 0..MAX_VERTICAL_BATCHES / 2 {
                let (a, b) = (self.batches[2 * i], self.batches[2 * i + 1]);
                self.batches[i] = (a.0 + b.0, a.1 + b.1);
            }
            self.full = MAX_VERTICAL_BATCHES / 2;
            self.len *= 2;
        }
    }

    /// Variance of the window's mean vertical rate from the spread of the batch rates (the
    /// partial batch included, by its weight): `N_g² / T` with the slow coning yaw of a rocking
    /// vehicle faded. `None` under 2 batches.
    pub(super) fn variance_of_mean(&self) -> Option<f64> {
        let partial = (self.pending.2 > 0).then_some((self.pending.0, self.pending.1));
        let all = self.batches[..self.full].iter().copied().chain(partial);
        let (mut n, mut total, mut mean, mut m2) = (0usize, 0.0, 0.0, 0.0);
        for (w, turn) in all.filter(|(w, _)| *w > 0.0) {
            let rate = turn / w;
            n += 1;
            total += w;
            let delta = rate - mean;
            mean += delta * w / total;
            m2 += w * delta * (rate - mean);
        }
        (n >= 2).then(|| m2 / ((n - 1) as f64 * total))
    }
}

/// The turn of a block about its own measured vertical, rad, with the coning leak taken out:
/// a sway about horizontal axes does not reach it (to first order). The gyro along u, corrected
/// for the block's coning: a horizontal sway turns about axes that are horizontal at each
/// instant, not about one fixed axis.
pub(super) fn vertical_turn(block: &Accum) -> f64 {
    let u = unit(&block.accel);
    block.gyro.dot(&u) - u.dot(&(block.coning - block.gyro.cross(&block.mean_turn())))
}

/// Weighted Welford of the blocks' vertical rates ([`vertical_turn`] / seconds), which a
/// sliding window can also take blocks out of: (count, seconds, mean, Σ w (r − r̄)²).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct VerticalRates(usize, f64, f64, f64);

impl VerticalRates {
    pub(crate) fn push(&mut self, block: &Accum) {
        let (w, rate) = (block.weight, vertical_turn(block) / block.weight);
        let VerticalRates(n, total, mean, m2) = self;
        *n += 1;
        *total += w;
        let delta = rate - *mean;
        *mean += delta * w / *total;
        *m2 += w * delta * (rate - *mean);
    }

    pub(crate) fn remove(&mut self, block: &Accum) {
        let (w, rate) = (block.weight, vertical_turn(block) / block.weight);
        let VerticalRates(n, total, mean, m2) = self;
        if *n <= 1 {
            *self = VerticalRates::default();
            return;
        }
        let rest = *total - w;
        let mean_rest = (*mean * *total - rate * w) / rest;
        *m2 -= w * (rate - mean_rest) * (rate - *mean);
        *n -= 1;
        *total = rest;
        *mean = mean_rest;
    }

    /// Variance of the window's mean vertical rate from single blocks: `N_g² / T`, with many
    /// degrees of freedom, but a rocking vehicle's slow coning yaw inflates it (see
    /// [`VerticalBatches`]); the sway test uses it as a conservative noise level.
    pub(super) fn variance_of_mean(&self) -> Option<f64> {
        let VerticalRates(n, total, _, m2) = *self;
        (n >= 2).then(|| m2.max(0.0) / ((n - 1) as f64 * total))
    }
}

/// `v / |v|`, or zero.
pub(crate) fn unit(v: &Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 0.0 { v / n } else { Vector3::zeros() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batches_of_blocks_group_them_as_pushing_them_does() {
        let turn = |i: usize| 1e-5 * (i as f64 * 0.9).sin() + 1e-7;
        for n in 0..300 {
            let blocks: Vec<(f64, f64)> = (0..n)
                .map(|i| {
                    (
                        if i % 17 == 5 {
                            0.0
                        } else {
                            1.0 + 0.01 * (i % 3) as f64
                        },
                        turn(i),
                    )
                })
                .collect();
            let mut pushed = VerticalBatches::default();
            for &(w, t) in &blocks {
                pushed.push(w, t);
            }
            let of = VerticalBatches::of(blocks.iter().copied());
            assert_eq!(
                (of.full, of.pending.2),
                (pushed.full, pushed.pending.2),
                "{n}"
            );
            if n > 0 {
                assert_eq!(of.len, pushed.len, "{n}");
            }
            let close = |a: (f64, f64), b: (f64, f64)| {
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-18
            };
            for k in 0..of.full {
                assert!(close(of.batches[k], pushed.batches[k]), "{n} {k}");
            }
            assert!(close(
                (of.pending.0, of.pending.1),
                (pushed.pending.0, pushed.pending.1)
            ));
            match (of.variance_of_mean(), pushed.variance_of_mean()) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 1e-9 * b, "{n}: {a} {b}"),
                (a, b) => assert_eq!(a.is_some(), b.is_some(), "{n}"),
            }
        }
    }
}
