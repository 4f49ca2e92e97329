use gyrolat::estimator::{Estimator, EstimatorConfig};
use gyrolat::sim::{Grade, ImuSpec, Scenario, Simulator, Sway};
fn main() {
    for grade in [Grade::Navigation, Grade::Tactical] {
        for sway in [false, true] {
            for t in [60.0, 300.0] {
                let (mut sq, mut sig, mut cov, runs, mut nsway) = (0.0, 0.0, 0, 400, 0);
                for seed in 0..runs {
                    let mut sc = Scenario::still(50.0, 3.0, -2.0, 40.0 + seed as f64);
                    if sway {
                        sc.sway = Some(Sway::WIND);
                    }
                    let cfg = EstimatorConfig {
                        window_s: 0.0,
                        ..EstimatorConfig::default()
                    }
                    .without_floors();
                    let mut est = Estimator::new(cfg);
                    for s in Simulator::new(ImuSpec::white_only(grade), sc, 50.0, seed)
                        .take((t * 50.0) as usize)
                    {
                        est.push(&s);
                    }
                    let e = est.estimate();
                    let err = e.lat_deg.unwrap() - 50.0;
                    sq += err * err;
                    sig += e.sigma_deg.unwrap();
                    if err.abs() < 2.0 * e.sigma_deg.unwrap() {
                        cov += 1;
                    }
                    if e.sway {
                        nsway += 1;
                    }
                }
                println!(
                    "{grade:?} sway {sway} T {t}: rms {:.4} mean sigma {:.4} cov2 {:.3} swaymode {nsway}",
                    (sq / runs as f64).sqrt(),
                    sig / runs as f64,
                    cov as f64 / runs as f64
                );
            }
        }
    }
}
