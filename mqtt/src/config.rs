//! The bridge's config file (README, "In a fleet"): `[daemon]` where the daemon is, `[mqtt]`
//! the broker and the topics. Every key has a default but the broker's `url`; a key the bridge
//! does not know is refused, with its line. Nothing secret is in the file: the password is in a
//! file of its own (`password_file`) or a systemd credential.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub use gyrolat_client::bridge::{DEFAULT_SOCKET, DaemonSection, Invalid};

/// The systemd credential the password is read from when `password_file` is `""`
/// (`LoadCredential=mqtt-password:/etc/gyrolat/mqtt-password` in the unit).
pub const PASSWORD_CREDENTIAL: &str = "mqtt-password";

/// The systemd credential the client certificate's key is read from when `key_file` is `""`
/// and `cert_file` is not.
pub const KEY_CREDENTIAL: &str = "mqtt-key";

/// The shortest keep-alive, seconds (rumqttc's least).
pub const MIN_KEEP_ALIVE_S: u16 = 5;

/// The whole file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// `[daemon]`.
    pub daemon: DaemonSection,
    /// `[mqtt]`.
    pub mqtt: Mqtt,
}

/// `[mqtt]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mqtt {
    /// `url`: `mqtt://host:port` (plaintext, port 1883 by default) or `mqtts://host:port`
    /// (TLS, 8883); required.
    pub url: String,
    /// `ca_file`: the CA the broker's certificate must chain to, PEM; `""`: the system's store.
    pub ca_file: PathBuf,
    /// `cert_file`: a client certificate, PEM (with `key_file`); `""`: none.
    pub cert_file: PathBuf,
    /// `key_file`: the client certificate's private key, PEM; `""`: the systemd credential
    /// [`KEY_CREDENTIAL`].
    pub key_file: PathBuf,
    /// `username`: `""`: none (and no password).
    pub username: String,
    /// `password_file`: the password, in a file of its own (one line; the newline is not part
    /// of it); `""`: the systemd credential [`PASSWORD_CREDENTIAL`] if the unit loads one, else
    /// none.
    pub password_file: PathBuf,
    /// `prefix`: the topics' first levels, `<prefix>/<id>/…`.
    pub prefix: String,
    /// `id`: this vehicle's level in the topics, and its MQTT client id's (`gyrolat-<id>`);
    /// default the host name.
    pub id: String,
    /// `interval_s`: the least time between two `latitude` publications, seconds (a change of
    /// status is published at once); 0 = every report.
    pub interval_s: f64,
    /// `keep_alive_s`: the MQTT keep-alive, seconds: the broker publishes the will (`offline`)
    /// after 1.5 of them without a word from a bridge that hangs.
    pub keep_alive_s: u16,
}

impl Default for Mqtt {
    fn default() -> Mqtt {
        Mqtt {
            url: String::new(),
            ca_file: PathBuf::new(),
            cert_file: PathBuf::new(),
            key_file: PathBuf::new(),
            username: String::new(),
            password_file: PathBuf::new(),
            prefix: "gyrolat".into(),
            id: host_name(),
            interval_s: 0.0,
            keep_alive_s: 30,
        }
    }
}

/// The host's name (`uname`'s nodename, which a sandbox's `ProcSubset=pid` leaves readable),
/// or `""` if it has none.
fn host_name() -> String {
    nix::unistd::gethostname()
        .ok()
        .and_then(|h| h.into_string().ok())
        .unwrap_or_default()
}

/// The broker's address, from `url`.
#[derive(Clone, Debug, PartialEq)]
pub struct Broker {
    /// A name or an IP address (without an IPv6 address' brackets).
    pub host: String,
    /// The port.
    pub port: u16,
    /// `mqtts://`.
    pub tls: bool,
}

impl Broker {
    /// `mqtt://host[:port]` or `mqtts://host[:port]`, nothing after the port.
    pub fn parse(url: &str) -> Result<Broker, String> {
        let (tls, rest) = if let Some(r) = url.strip_prefix("mqtts://") {
            (true, r)
        } else if let Some(r) = url.strip_prefix("mqtt://") {
            (false, r)
        } else {
            return Err(format!(
                "{url:?} is not mqtt://host:port or mqtts://host:port"
            ));
        };
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        let (host, port) = match rest.strip_prefix('[') {
            // [v6]:port
            Some(v6) => match v6.split_once(']') {
                Some((h, "")) => (h, None),
                Some((h, p)) => (h, Some(p.strip_prefix(':').ok_or("a port after ']:'")?)),
                None => return Err(format!("{url:?}: an IPv6 address without its ']'")),
            },
            None => match rest.rsplit_once(':') {
                Some((h, p)) => (h, Some(p)),
                None => (rest, None),
            },
        };
        if host.is_empty() || host.contains(['/', '?', '#', '@', ' ']) {
            return Err(format!("{url:?}: no host, or more than a host and a port"));
        }
        let port = match port {
            Some(p) => p
                .parse::<u16>()
                .ok()
                .filter(|p| *p > 0)
                .ok_or_else(|| format!("{url:?}: {p:?} is not a port"))?,
            None if tls => 8883,
            None => 1883,
        };
        Ok(Broker {
            host: host.to_owned(),
            port,
            tls,
        })
    }
}

impl Config {
    /// A config's text, checked; relative paths are taken from `base` (the file's folder).
    pub fn parse(text: &str, base: &Path) -> Result<Config, Invalid> {
        let mut config: Config = toml::from_str(text).map_err(|e| Invalid(e.to_string()))?;
        let m = &mut config.mqtt;
        for p in [
            &mut m.ca_file,
            &mut m.cert_file,
            &mut m.key_file,
            &mut m.password_file,
        ] {
            if !p.as_os_str().is_empty() && p.is_relative() {
                *p = base.join(&*p);
            }
        }
        config.check()?;
        Ok(config)
    }

    fn check(&self) -> Result<(), Invalid> {
        let m = &self.mqtt;
        let bad = |key: &str, why: String| Err(Invalid(format!("mqtt.{key}: {why}")));
        if self.daemon.socket.as_os_str().is_empty() {
            return Err(Invalid("daemon.socket: must be a path".into()));
        }
        if m.url.is_empty() {
            return bad("url", "required: the broker, mqtts://host:port".into());
        }
        let broker = Broker::parse(&m.url).map_err(|e| Invalid(format!("mqtt.url: {e}")))?;
        if !broker.tls {
            for (key, p) in [
                ("ca_file", &m.ca_file),
                ("cert_file", &m.cert_file),
                ("key_file", &m.key_file),
            ] {
                if !p.as_os_str().is_empty() {
                    return bad(
                        key,
                        format!(
                            "is set, but {} is plaintext (mqtt://): a TLS broker is mqtts://",
                            m.url
                        ),
                    );
                }
            }
        }
        if m.cert_file.as_os_str().is_empty() && !m.key_file.as_os_str().is_empty() {
            return bad(
                "cert_file",
                "key_file is set: the client certificate is missing".into(),
            );
        }
        if m.username.is_empty() && !m.password_file.as_os_str().is_empty() {
            return bad(
                "username",
                "password_file is set, so a username is needed".into(),
            );
        }
        for (key, level) in [("prefix", m.prefix.as_str()), ("id", m.id.as_str())] {
            if level.is_empty() {
                return bad(key, "must not be empty".into());
            }
            if level.contains(['+', '#', '\0']) {
                return bad(
                    key,
                    format!("{level:?}: '+', '#' (MQTT's wildcards) are refused"),
                );
            }
            if level.starts_with('/') || level.ends_with('/') {
                return bad(key, format!("{level:?} must not start or end with '/'"));
            }
        }
        if m.id.contains('/') {
            return bad(
                "id",
                format!("{:?}: '/' is refused (the id is one topic level)", m.id),
            );
        }
        if m.prefix.starts_with('$') {
            return bad(
                "prefix",
                format!(
                    "{:?}: topics that start with '$' are the broker's",
                    m.prefix
                ),
            );
        }
        if !(0.0..=86_400.0).contains(&m.interval_s) {
            return bad(
                "interval_s",
                format!("must be 0 … 86 400, not {}", m.interval_s),
            );
        }
        if m.keep_alive_s < MIN_KEEP_ALIVE_S {
            let why = format!(
                "must be {MIN_KEEP_ALIVE_S} … 65 535 s, not {}",
                m.keep_alive_s
            );
            return bad("keep_alive_s", why);
        }
        Ok(())
    }

    /// The broker's address (checked by [`Self::parse`]).
    pub fn broker(&self) -> Broker {
        Broker::parse(&self.mqtt.url).expect("checked when parsed")
    }

    /// `interval_s` as a duration.
    pub fn interval(&self) -> Duration {
        Duration::from_secs_f64(self.mqtt.interval_s)
    }

    /// The MQTT client id: `gyrolat-<id>`, one per vehicle (a second bridge with the same id
    /// would take the first's session over).
    pub fn client_id(&self) -> String {
        format!("gyrolat-{}", self.mqtt.id)
    }

    /// A topic of this vehicle: `<prefix>/<id>/<leaf>`.
    pub fn topic(&self, leaf: &str) -> String {
        format!("{}/{}/{leaf}", self.mqtt.prefix, self.mqtt.id)
    }

    /// The effective config as TOML, every default filled in (`--check-config`).
    pub fn effective(&self) -> String {
        toml::to_string(self).expect("the config's types serialise")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, Invalid> {
        Config::parse(text, Path::new("/etc/gyrolat"))
    }

    #[test]
    fn a_url_and_the_defaults_read_back() {
        let c = parse("[mqtt]\nurl = \"mqtts://broker.example:8884\"\nid = \"truck7\"\n").unwrap();
        assert_eq!(c.daemon.socket, Path::new(DEFAULT_SOCKET));
        assert_eq!(
            c.broker(),
            Broker {
                host: "broker.example".into(),
                port: 8884,
                tls: true
            }
        );
        assert_eq!(c.topic("latitude"), "gyrolat/truck7/latitude");
        assert_eq!(c.client_id(), "gyrolat-truck7");
        assert_eq!(parse(&c.effective()).unwrap(), c);
    }

    /// The package's config is every default (and id's the host name), once given a url.
    #[test]
    fn the_packaged_config_is_every_default() {
        let text =
            include_str!("../gyrolat-mqtt.toml").replace("url = \"\"", "url = \"mqtts://h\"");
        let mut want = Config::default();
        want.mqtt.url = "mqtts://h".into();
        assert_eq!(parse(&text).unwrap(), want);
        assert!(
            parse(include_str!("../gyrolat-mqtt.toml"))
                .unwrap_err()
                .0
                .contains("mqtt.url")
        );
    }

    #[test]
    fn urls() {
        for (url, host, port, tls) in [
            ("mqtt://127.0.0.1", "127.0.0.1", 1883, false),
            ("mqtts://b.example", "b.example", 8883, true),
            ("mqtts://[::1]:8884", "::1", 8884, true),
            ("mqtt://[fd00::2]", "fd00::2", 1883, false),
            ("mqtt://h:1/", "h", 1, false),
        ] {
            let b = Broker::parse(url).unwrap();
            assert_eq!((b.host.as_str(), b.port, b.tls), (host, port, tls), "{url}");
        }
        for url in [
            "tcp://h:1883",
            "mqtt://",
            "mqtt://h:0",
            "mqtt://h:99999",
            "mqtt://h:1/x",
            "mqtt://u@h",
            "mqtts://[::1",
            "ws://h",
            "h:1883",
        ] {
            assert!(Broker::parse(url).is_err(), "{url}");
        }
    }

    #[test]
    fn relative_files_are_the_config_s_folder_s() {
        let c = parse(
            "[mqtt]\nurl = \"mqtts://h\"\nca_file = \"ca.pem\"\nusername = \"v\"\npassword_file = \"/run/p\"\n",
        )
        .unwrap();
        assert_eq!(c.mqtt.ca_file, Path::new("/etc/gyrolat/ca.pem"));
        assert_eq!(c.mqtt.password_file, Path::new("/run/p"));
    }

    #[test]
    fn a_refusal_names_the_key() {
        let url = "url = \"mqtts://h\"\n";
        for (text, key) in [
            (String::new(), "mqtt.url"),
            ("[mqtt]\nurl = \"http://h\"\n".into(), "mqtt.url"),
            (format!("[mqtt]\n{url}id = \"a/b\"\n"), "mqtt.id"),
            (format!("[mqtt]\n{url}id = \"a+\"\n"), "mqtt.id"),
            (format!("[mqtt]\n{url}id = \"\"\n"), "mqtt.id"),
            (
                format!("[mqtt]\n{url}prefix = \"fleet/#\"\n"),
                "mqtt.prefix",
            ),
            (format!("[mqtt]\n{url}prefix = \"/fleet\"\n"), "mqtt.prefix"),
            (format!("[mqtt]\n{url}prefix = \"$SYS\"\n"), "mqtt.prefix"),
            (
                format!("[mqtt]\n{url}interval_s = -1.0\n"),
                "mqtt.interval_s",
            ),
            (
                format!("[mqtt]\n{url}keep_alive_s = 4\n"),
                "mqtt.keep_alive_s",
            ),
            (
                format!("[mqtt]\n{url}keep_alive_s = 70000\n"),
                "keep_alive_s",
            ),
            (
                format!("[mqtt]\n{url}key_file = \"k.pem\"\n"),
                "mqtt.cert_file",
            ),
            (
                format!("[mqtt]\n{url}password_file = \"p\"\n"),
                "mqtt.username",
            ),
            (
                "[mqtt]\nurl = \"mqtt://h\"\nca_file = \"ca.pem\"\n".into(),
                "mqtt.ca_file",
            ),
            (format!("[mqtt]\n{url}password = \"x\"\n"), "password"),
            (
                format!("[mqtt]\n{url}[daemon]\nsocket = \"\"\n"),
                "daemon.socket",
            ),
        ] {
            let e = parse(&text).unwrap_err().0;
            assert!(e.contains(key), "{text:?}: {e}");
        }
    }
}
