//! What the broker tests share: Debian's mosquitto on loopback with a TLS listener (a CA and a
//! server certificate made here with openssl) and a plaintext one, both behind a password file;
//! `mosquitto_sub` as the fleet's subscriber; the daemon on the simulator; the bridge.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub const BRIDGE: &str = env!("CARGO_BIN_EXE_gyrolat-mqtt");
pub const USER: &str = "truck";
pub const PASSWORD: &str = "s3cret-Pa55";

/// `gyrolatd`, built beside the bridge (a workspace `cargo test` builds it; `-p gyrolat-mqtt`
/// alone builds it here).
pub fn gyrolatd() -> PathBuf {
    let bin = Path::new(BRIDGE).with_file_name("gyrolatd");
    if !bin.exists() {
        let status = Command::new(env!("CARGO"))
            .args(["build", "-p", "gyrolat", "--bin", "gyrolatd"])
            .status()
            .expect("cargo");
        assert!(status.success(), "cargo build -p gyrolat --bin gyrolatd");
    }
    bin
}

fn run(cmd: &mut Command) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A port nobody listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A CA (`CA:TRUE`) as `<name>.pem` and `<name>.key` in `dir`, and two certificates it signs: a
/// server's for `IP:127.0.0.1` as `<name>-server.pem`/`.key`, a client's as
/// `<name>-client.pem`/`.key`.
pub fn make_ca(dir: &Path, name: &str) {
    let p = |s: &str| dir.join(format!("{name}{s}"));
    run(Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:P-256",
        ])
        .args([
            "-nodes",
            "-days",
            "2",
            "-subj",
            &format!("/CN=gyrolat test CA {name}"),
        ])
        .args(["-addext", "basicConstraints=critical,CA:TRUE"])
        .args(["-addext", "keyUsage=critical,keyCertSign,cRLSign"])
        .arg("-keyout")
        .arg(p(".key"))
        .arg("-out")
        .arg(p(".pem")));
    for (who, ext) in [
        (
            "server",
            "subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\n",
        ),
        (
            "client",
            "extendedKeyUsage=clientAuth\nbasicConstraints=CA:FALSE\n",
        ),
    ] {
        let q = |s: &str| p(&format!("-{who}{s}"));
        run(Command::new("openssl")
            .args([
                "req",
                "-newkey",
                "ec",
                "-pkeyopt",
                "ec_paramgen_curve:P-256",
                "-nodes",
            ])
            .args([
                "-subj",
                if who == "server" {
                    "/CN=127.0.0.1"
                } else {
                    "/CN=truck"
                },
            ])
            .arg("-keyout")
            .arg(q(".key"))
            .arg("-out")
            .arg(q(".csr")));
        std::fs::write(q(".ext"), ext).unwrap();
        run(Command::new("openssl")
            .args(["x509", "-req", "-days", "2", "-CAcreateserial"])
            .arg("-in")
            .arg(q(".csr"))
            .arg("-CA")
            .arg(p(".pem"))
            .arg("-CAkey")
            .arg(p(".key"))
            .arg("-extfile")
            .arg(q(".ext"))
            .arg("-out")
            .arg(q(".pem")));
    }
}

/// Debian's mosquitto on 127.0.0.1: `tls` (the CA `ca`'s server certificate), `mtls` (the same,
/// and a client certificate of the CA's required) and `plain`, all refusing anonymous clients;
/// its log (every type) in `mosquitto.log`.
pub struct Broker {
    pub dir: PathBuf,
    pub tls: u16,
    pub mtls: u16,
    pub plain: u16,
    child: Option<Child>,
}

impl Broker {
    pub fn new(dir: &Path) -> Broker {
        make_ca(dir, "ca");
        let passwd = dir.join("passwd");
        run(Command::new("mosquitto_passwd")
            .args(["-c", "-b"])
            .arg(&passwd)
            .args([USER, PASSWORD]));
        let (tls, mtls, plain) = (free_port(), free_port(), free_port());
        // As root, mosquitto would become user mosquitto, who cannot read the test's files:
        // it stays whoever runs the test.
        let me = nix::unistd::User::from_uid(nix::unistd::geteuid())
            .unwrap()
            .unwrap()
            .name;
        let conf = format!(
            "user {me}\nper_listener_settings false\nallow_anonymous false\npassword_file {passwd}\n\
             persistence false\nlog_dest file {log}\nlog_type all\nlog_timestamp_format %s\n\
             listener {tls} 127.0.0.1\ncafile {ca}\ncertfile {cert}\nkeyfile {key}\n\
             listener {mtls} 127.0.0.1\ncafile {ca}\ncertfile {cert}\nkeyfile {key}\n\
             require_certificate true\nlistener {plain} 127.0.0.1\n",
            passwd = passwd.display(),
            log = dir.join("mosquitto.log").display(),
            ca = dir.join("ca.pem").display(),
            cert = dir.join("ca-server.pem").display(),
            key = dir.join("ca-server.key").display(),
        );
        std::fs::write(dir.join("mosquitto.conf"), conf).unwrap();
        let mut b = Broker {
            dir: dir.to_path_buf(),
            tls,
            mtls,
            plain,
            child: None,
        };
        b.start();
        b
    }

    /// Starts mosquitto (again), once both ports take connections.
    pub fn start(&mut self) {
        let child = Command::new("mosquitto")
            .arg("-c")
            .arg(self.dir.join("mosquitto.conf"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto (bash tests/run.sh installs it)");
        self.child = Some(child);
        let until = Instant::now() + Duration::from_secs(10);
        for port in [self.tls, self.mtls, self.plain] {
            while TcpStream::connect(("127.0.0.1", port)).is_err() {
                assert!(
                    Instant::now() < until,
                    "mosquitto does not listen on {port}"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }

    /// Stops mosquitto (SIGTERM) and waits for it.
    pub fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            signal(&c, nix::sys::signal::Signal::SIGTERM);
            let _ = c.wait();
        }
    }

    /// The broker's log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("mosquitto.log")).unwrap_or_default()
    }

    /// The bridge's config for this broker's TLS listener, `more` added to `[mqtt]`.
    pub fn bridge_config(&self, socket: &Path, id: &str, more: &str) -> String {
        format!(
            "[daemon]\nsocket = {socket:?}\n\n[mqtt]\nurl = \"mqtts://127.0.0.1:{}\"\n\
             ca_file = {ca:?}\nusername = \"{USER}\"\npassword_file = {pw:?}\nid = \"{id}\"\n{more}\n",
            self.tls,
            ca = self.dir.join("ca.pem"),
            pw = self.password_file(PASSWORD),
        )
    }

    /// A file holding `password` and a newline, as an administrator writes one.
    pub fn password_file(&self, password: &str) -> PathBuf {
        let path = self.dir.join(format!("password-{}", password.len()));
        std::fs::write(&path, format!("{password}\n")).unwrap();
        path
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn signal(child: &Child, s: nix::sys::signal::Signal) {
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, s).unwrap();
}

/// One message as `mosquitto_sub` printed it, and when it came.
#[derive(Clone, Debug)]
pub struct Got {
    pub at: Instant,
    pub topic: String,
    pub retained: bool,
    pub payload: String,
}

/// `mosquitto_sub` (MQTT 5) on `port` of the broker, TLS if `tls`, subscribed to `topic`; its
/// messages gathered by a thread as they come.
pub struct Sub {
    child: Child,
    pub got: Arc<Mutex<Vec<Got>>>,
}

impl Sub {
    pub fn new(broker: &Broker, tls: bool, topic: &str) -> Sub {
        let mut cmd = Command::new("mosquitto_sub");
        cmd.args([
            "-V",
            "mqttv5",
            "-h",
            "127.0.0.1",
            "-u",
            USER,
            "-P",
            PASSWORD,
        ])
        .args(["-t", topic, "-F", "%r %t %p"]);
        if tls {
            cmd.args(["-p", &broker.tls.to_string(), "--cafile"])
                .arg(broker.dir.join("ca.pem"));
        } else {
            cmd.args(["-p", &broker.plain.to_string()]);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("mosquitto_sub (bash tests/run.sh installs mosquitto-clients)");
        let out = child.stdout.take().unwrap();
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { return };
                let mut parts = line.splitn(3, ' ');
                let (Some(r), Some(t), p) = (parts.next(), parts.next(), parts.next()) else {
                    continue;
                };
                g.lock().unwrap().push(Got {
                    at: Instant::now(),
                    topic: t.to_owned(),
                    retained: r == "1",
                    payload: p.unwrap_or("").to_owned(),
                });
            }
        });
        Sub { child, got }
    }

    /// Waits up to `secs` for a message that `want` accepts, after the first `from` messages.
    pub fn wait(&self, from: usize, secs: f64, want: impl Fn(&Got) -> bool) -> Option<Got> {
        let until = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(g) = self.got.lock().unwrap().iter().skip(from).find(|g| want(g)) {
                return Some(g.clone());
            }
            if Instant::now() > until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// How many messages it has had.
    pub fn count(&self) -> usize {
        self.got.lock().unwrap().len()
    }

    /// Everything so far.
    pub fn all(&self) -> Vec<Got> {
        self.got.lock().unwrap().clone()
    }
}

impl Drop for Sub {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The daemon on the simulator at 200 Hz and 20× real time (converged within seconds),
/// reporting twice a second, its socket in `dir`.
pub fn daemon(dir: &Path) -> Child {
    let socket = dir.join("gyrolat.sock");
    let config = format!(
        "[source]\nkind = \"simulator\"\nrate_hz = 200.0\nlatitude_deg = 50.45\nroll_deg = 3.0\n\
         pitch_deg = -2.0\nheading_deg = 137.0\nspeed = 20.0\n\n[sensor]\ngyro_arw_deg_rt_h = 0.002\n\
         gyro_bias_instability_deg_h = 0.003\naccel_vrw_m_s_rt_h = 0.01\n\
         accel_bias_instability_m_s2 = 0.0002\ngyro_turn_on_bias_deg_h = 0.0\n\
         accel_turn_on_bias_m_s2 = 0.0\n\n[publish]\nsocket = {socket:?}\ninterval_s = 0.5\n"
    );
    std::fs::write(dir.join("gyrolatd.toml"), config).unwrap();
    let child = Command::new(gyrolatd())
        .arg("--config")
        .arg(dir.join("gyrolatd.toml"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("gyrolatd");
    let until = Instant::now() + Duration::from_secs(10);
    while !socket.exists() {
        assert!(Instant::now() < until, "gyrolatd made no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// The bridge on the config `text` (written as `<name>.toml` in `dir`), its log in
/// `<name>.log`.
pub struct Bridge {
    pub child: Child,
    pub log: PathBuf,
}

impl Bridge {
    pub fn start(dir: &Path, name: &str, text: &str) -> Bridge {
        let (config, log) = (
            dir.join(format!("{name}.toml")),
            dir.join(format!("{name}.log")),
        );
        std::fs::write(&config, text).unwrap();
        let child = Command::new(BRIDGE)
            .arg("--config")
            .arg(&config)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("gyrolat-mqtt");
        Bridge { child, log }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// CPU seconds (user + system) so far, from `/proc/<pid>/stat`.
    pub fn cpu_s(&self) -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).unwrap();
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<f64> = after.split(' ').map(|x| x.parse().unwrap_or(0.0)).collect();
        // Fields 14 and 15 (utime, stime) of the whole line: 11 and 12 after the state's, in
        // USER_HZ, which Linux holds at 100 for /proc whatever the kernel's tick.
        (f[11] + f[12]) / 100.0
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
