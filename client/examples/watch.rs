//! Prints gyrolatd's reports, one line each, across daemon restarts:
//! `cargo run -p gyrolat-client --example watch [-- SOCKET]`.

use gyrolat_client::Subscriber;

#[tokio::main(flavor = "current_thread")]
async fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/run/gyrolat/gyrolat.sock".into());
    let mut sub = match Subscriber::connect(&path).await {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let v = sub.version();
    println!(
        "gyrolatd {} (protocol {}.{})",
        v.release, v.proto_major, v.proto_minor
    );
    while let Some(report) = sub.next().await {
        match report {
            Ok(r) => {
                let e = &r.estimate;
                let lat = r.lat_dms.as_deref().unwrap_or("-");
                let sigma = e.sigma_deg.map_or("-".into(), |s| format!("{s:.4}°"));
                println!(
                    "{} {:<11} {lat} ± {sigma} ({:.0} s)",
                    r.time, e.status, e.window_s
                );
            }
            Err(e) => eprintln!("{e}"),
        }
    }
}
