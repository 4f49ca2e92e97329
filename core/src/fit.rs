//! Allan variances fitted by parts: weighted least squares, non-negative, of each τ's Allan
//! variance by the noise terms' shapes. The estimator fits its window's blocks with it
//! (`estimator/noise.rs`), the Allan tool a whole record's deviation ([`crate::allan`]).

use nalgebra::{Cholesky, Const, SMatrix, SVector};

/// Reweighting passes of [`fit_parts`]: the weights follow the model, which moves little after
/// two.
const ITERATIONS: usize = 3;

/// One τ of a fit by parts: each part's value at that τ per unit of the part (`columns`), the
/// Allan variance there (`avar`) and its degrees of freedom (`dof`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Obs<const P: usize> {
    /// Each part's Allan variance at this τ, per unit.
    pub columns: [f64; P],
    /// The Allan variance measured at this τ.
    pub avar: f64,
    /// Its degrees of freedom.
    pub dof: f64,
}

impl<const P: usize> Default for Obs<P> {
    fn default() -> Obs<P> {
        Obs {
            columns: [0.0; P],
            avar: 0.0,
            dof: 0.0,
        }
    }
}

pub(crate) fn dot<const P: usize>(a: &[f64; P], b: &[f64; P]) -> f64 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}

/// Weighted least squares, non-negative, of each τ's Allan variance by `P` parts (the
/// estimator's white, bounded and flat; the tool's quantisation, random walk, bias instability
/// and rate random walk), each τ weighed by its degrees of freedom over the model's value
/// squared (an Allan variance's own relative spread is √(2/dof)), iterated from the observed
/// values. The best of the subsets of parts whose unconstrained fit is non-negative: all parts
/// first (where that fit is non-negative it is the best there is), then fewer (an active set
/// small enough to try whole). `None` if no subset can be solved.
pub(crate) fn fit_parts<const P: usize>(obs: &[Obs<P>]) -> Option<[f64; P]> {
    fit_parts_scored(obs, &[0.0; P]).map(|(parts, _)| parts)
}

/// [`fit_parts`], each subset scored by its χ² (`Σ dof (σ² − model)² / 2 model²`: an Allan
/// variance's relative variance is `2 / dof`) plus the `cost` of each part it uses, an
/// information criterion that keeps a part only where the record shows it. The parts and the
/// score.
pub(crate) fn fit_parts_scored<const P: usize>(
    obs: &[Obs<P>],
    cost: &[f64; P],
) -> Option<([f64; P], f64)> {
    let Some(floor) = model_floor(obs) else {
        return obs.first().map(|_| ([0.0; P], 0.0));
    };
    let mut model: Vec<f64> = obs.iter().map(|o| o.avar.max(floor)).collect();
    // Subsets as bit masks, most parts first, then by value.
    let mut masks: Vec<u32> = (1..1u32 << P).collect();
    masks.sort_by_key(|m| (std::cmp::Reverse(m.count_ones()), *m));
    let mut best = [0.0; P];
    for _ in 0..ITERATIONS {
        let weights: Vec<f64> = obs
            .iter()
            .zip(&model)
            .map(|(o, m)| o.dof / (m * m))
            .collect();
        let miss = |p: &[f64; P]| -> f64 {
            let chi2: f64 = obs
                .iter()
                .zip(&weights)
                .map(|(o, w)| w * (o.avar - dot(&o.columns, p)).powi(2) / 2.0)
                .sum();
            chi2 + price(p, cost)
        };
        let free = cost.iter().all(|c| *c == 0.0);
        let mut best_miss = f64::INFINITY;
        for &mask in &masks {
            // A part needs as many τ as parts fitted.
            let parts = mask.count_ones() as usize;
            if parts > obs.len() {
                continue;
            }
            let Some(p) = solve_subset(obs, &weights, mask) else {
                continue;
            };
            if p.iter().any(|x| *x < 0.0) {
                continue;
            }
            let m = miss(&p);
            if m < best_miss {
                (best, best_miss) = (p, m);
            }
            if parts == P && free {
                break;
            }
        }
        for (m, o) in model.iter_mut().zip(obs) {
            *m = dot(&o.columns, &best).max(floor);
        }
    }
    let chi2: f64 = obs
        .iter()
        .zip(&model)
        .map(|(o, m)| o.dof * ((o.avar - m) / m).powi(2) / 2.0)
        .sum();
    Some((best, chi2 + price(&best, cost)))
}

/// What the parts `p` uses cost: the `cost` of each that is not 0.
fn price<const P: usize>(p: &[f64; P], cost: &[f64; P]) -> f64 {
    p.iter()
        .zip(cost)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, c)| c)
        .sum()
}

/// The least model value a fit weighs by, a billionth of the largest Allan variance (a part
/// set to 0 leaves some τ with nothing); `None` where no Allan variance is positive and finite.
fn model_floor<const P: usize>(obs: &[Obs<P>]) -> Option<f64> {
    let top = obs.iter().map(|o| o.avar).fold(0.0, f64::max);
    (top > 0.0 && top.is_finite()).then_some(top * 1e-9)
}

/// The weighted least-squares parts of the subset `mask` (the others 0).
fn solve_subset<const P: usize>(obs: &[Obs<P>], weights: &[f64], mask: u32) -> Option<[f64; P]> {
    let (h, g) = normal_equations(obs, weights, mask);
    let (chol, scale) = scaled_cholesky(&h, mask)?;
    let x = chol.solve(&g.component_div(&scale));
    Some(std::array::from_fn(|i| {
        if on(mask, i) { x[i] / scale[i] } else { 0.0 }
    }))
}

/// The variance of each part of a fit of `obs` whose parts are `parts`: the inverse of the
/// Fisher information at the fitted model (an Allan variance's own variance is
/// `2 model² / dof`), every part free, those the fit set to 0 included (how well the record
/// tells a part from the others, not how well a chosen subset fits). `None` where the columns
/// cannot be told apart at all.
pub(crate) fn part_variances<const P: usize>(obs: &[Obs<P>], parts: &[f64; P]) -> Option<[f64; P]> {
    if obs.len() < P {
        return None;
    }
    let floor = model_floor(obs)?;
    let weights: Vec<f64> = obs
        .iter()
        .map(|o| o.dof / (2.0 * dot(&o.columns, parts).max(floor).powi(2)))
        .collect();
    let all = (1u32 << P) - 1;
    let (h, _) = normal_equations(obs, &weights, all);
    let (chol, scale) = scaled_cholesky(&h, all)?;
    let inverse = chol.inverse();
    Some(std::array::from_fn(|i| {
        inverse[(i, i)] / (scale[i] * scale[i])
    }))
}

/// Whether part `i` is in the subset `mask`.
fn on(mask: u32, i: usize) -> bool {
    mask & (1 << i) != 0
}

type Normal<const P: usize> = (SMatrix<f64, P, P>, SVector<f64, P>);

/// `Σ w c cᵀ` and `Σ w c σ²` over the parts of `mask`.
fn normal_equations<const P: usize>(obs: &[Obs<P>], weights: &[f64], mask: u32) -> Normal<P> {
    let (mut h, mut g) = (SMatrix::zeros(), SVector::zeros());
    for (o, w) in obs.iter().zip(weights) {
        for i in (0..P).filter(|&i| on(mask, i)) {
            g[i] += w * o.columns[i] * o.avar;
            for j in (0..P).filter(|&j| on(mask, j)) {
                h[(i, j)] += w * o.columns[i] * o.columns[j];
            }
        }
    }
    (h, g)
}

/// The Cholesky factor of `h` scaled to a unit diagonal (the columns differ by many orders of
/// magnitude), with the scale; the parts outside `mask` are an identity block with nothing to
/// fit.
fn scaled_cholesky<const P: usize>(
    h: &SMatrix<f64, P, P>,
    mask: u32,
) -> Option<(Cholesky<f64, Const<P>>, SVector<f64, P>)> {
    let mut scale = SVector::<f64, P>::repeat(1.0);
    for i in (0..P).filter(|&i| on(mask, i)) {
        if h[(i, i)].is_nan() || h[(i, i)] <= 0.0 {
            return None;
        }
        scale[i] = h[(i, i)].sqrt();
    }
    let mut hs = SMatrix::<f64, P, P>::identity();
    for i in (0..P).filter(|&i| on(mask, i)) {
        for j in (0..P).filter(|&j| on(mask, j)) {
            hs[(i, j)] = h[(i, j)] / (scale[i] * scale[j]);
        }
    }
    Some((hs.cholesky()?, scale))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::Distribution;

    #[test]
    fn part_variances_are_the_scatter_of_the_fitted_parts() {
        // Allan variances of a white and a bounded part at octave lags, each off the model by
        // its own χ² scatter: the fitted white part's spread over many draws is what
        // `part_variances` says, within the spread of 400 draws.
        use rand_distr::ChiSquared;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let truth = [1e-12, 3e-11];
        let lags: Vec<(f64, f64)> = (0..7)
            .map(|k| {
                let m = f64::from(1u32 << k);
                (m, (1.5 * 3000.0 / m).min(3000.0))
            })
            .collect();
        let draws = 400;
        let (mut sum, mut sq, mut said) = (0.0, 0.0, 0.0);
        for _ in 0..draws {
            let obs: Vec<Obs<2>> = lags
                .iter()
                .map(|&(tau, dof)| {
                    let columns = [1.0 / tau, 1.0 / (tau * tau)];
                    let model = dot(&columns, &truth);
                    let chi2: f64 = ChiSquared::new(dof).unwrap().sample(&mut rng);
                    Obs {
                        columns,
                        avar: model * chi2 / dof,
                        dof,
                    }
                })
                .collect();
            let parts = fit_parts(&obs).unwrap();
            sum += parts[0];
            sq += parts[0] * parts[0];
            said += part_variances(&obs, &parts).unwrap()[0];
        }
        let mean = sum / draws as f64;
        let scatter = sq / draws as f64 - mean * mean;
        let said = said / draws as f64;
        assert!((mean / truth[0] - 1.0).abs() < 0.05, "mean {mean:e}");
        assert!(
            (scatter / said - 1.0).abs() < 0.2,
            "scatter {scatter:e}, said {said:e}"
        );
    }
}
