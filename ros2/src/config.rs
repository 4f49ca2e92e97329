//! The bridge's config file (README, "In a ROS 2 graph"): `[daemon]` where the daemon is,
//! `[ros2]` what the node publishes. Every key has a default, so no file is a valid config; a
//! key the bridge does not know is refused, with its line.

use gyrolat_client::Decimation;
use gyrolat_client::proto::MAX_DECIMATE;
use serde::{Deserialize, Serialize};

pub use gyrolat_client::bridge::{DEFAULT_SOCKET, DaemonSection, Invalid};

/// The whole file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// `[daemon]`.
    pub daemon: DaemonSection,
    /// `[ros2]`.
    pub ros2: Ros2,
}

/// `[ros2]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2 {
    /// `node`: the node's name.
    pub node: String,
    /// `namespace`: put before the node's name and every relative topic (`imu/data_raw`,
    /// `imu/data`, `gyrolat/latitude`); `/diagnostics` is absolute and stays where
    /// diagnostic aggregators look. `""`: the root.
    pub namespace: String,
    /// `frame_id`: the IMU's frame, of both `Imu` topics.
    pub frame_id: String,
    /// `decimate`: `imu/data_raw` carries every `decimate`-th sample.
    pub decimate: u32,
    /// `mode`: how the samples are thinned, `"pick"` or `"mean"` (INTERFACE.md §3, "Samples").
    pub mode: Decimation,
    /// `raw_depth`: the keep-last depth of `imu/data_raw`'s writer, samples.
    pub raw_depth: u32,
}

impl Default for Ros2 {
    fn default() -> Ros2 {
        Ros2 {
            node: "gyrolat".into(),
            namespace: String::new(),
            frame_id: "imu_link".into(),
            decimate: 1,
            mode: Decimation::Pick,
            raw_depth: 1000,
        }
    }
}

impl Config {
    /// A config's text, checked.
    pub fn parse(text: &str) -> Result<Config, Invalid> {
        let config: Config = toml::from_str(text).map_err(|e| Invalid(e.to_string()))?;
        config.check()?;
        Ok(config)
    }

    fn check(&self) -> Result<(), Invalid> {
        let r = &self.ros2;
        let bad = |key: &str, why: String| Err(Invalid(format!("ros2.{key}: {why}")));
        if self.daemon.socket.as_os_str().is_empty() {
            return Err(Invalid("daemon.socket: must be a path".into()));
        }
        if !(1..=MAX_DECIMATE).contains(&r.decimate) {
            return bad(
                "decimate",
                format!("must be between 1 and {MAX_DECIMATE}, not {}", r.decimate),
            );
        }
        if !(1..=100_000).contains(&r.raw_depth) {
            let why = format!("must be between 1 and 100000, not {}", r.raw_depth);
            return bad("raw_depth", why);
        }
        if r.frame_id.is_empty() {
            return bad("frame_id", "must not be empty".into());
        }
        if let Err(e) = ros2_client::Name::new(&self.namespace(), "imu") {
            return bad(
                "namespace",
                format!("{:?} is not a ROS 2 namespace: {e:?}", r.namespace),
            );
        }
        if let Err(e) = ros2_client::NodeName::new(&self.namespace(), &r.node) {
            return bad("node", format!("{:?} in {:?}: {e:?}", r.node, r.namespace));
        }
        Ok(())
    }

    /// The namespace as ROS 2 writes it: absolute, `/` for the root.
    pub fn namespace(&self) -> String {
        let ns = self.ros2.namespace.trim_end_matches('/');
        if ns.starts_with('/') {
            ns.to_owned()
        } else {
            format!("/{ns}")
        }
    }

    /// The effective config as TOML, every default filled in (`--check-config`).
    pub fn effective(&self) -> String {
        toml::to_string(self).expect("the config's types serialise")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_file_is_the_defaults_and_they_read_back() {
        let c = Config::parse("").unwrap();
        assert_eq!(c.daemon.socket, std::path::Path::new(DEFAULT_SOCKET));
        assert_eq!(Config::parse(&c.effective()).unwrap(), c);
        assert_eq!(c.namespace(), "/");
    }

    #[test]
    fn a_refusal_names_the_key() {
        for (text, key) in [
            ("[ros2]\ndecimate = 0\n", "ros2.decimate"),
            ("[ros2]\nframe_id = \"\"\n", "ros2.frame_id"),
            ("[ros2]\nnode = \"a b\"\n", "ros2.node"),
            ("[ros2]\nnamespace = \"a b\"\n", "ros2.namespace"),
            ("[ros2]\nmode = \"median\"\n", "mode"),
            ("[ros2]\nrate = 1\n", "rate"),
            ("[daemon]\nsocket = \"\"\n", "daemon.socket"),
        ] {
            let e = Config::parse(text).unwrap_err().0;
            assert!(e.contains(key), "{text:?}: {e}");
        }
    }

    #[test]
    fn a_namespace_is_made_absolute() {
        let c = Config::parse("[ros2]\nnamespace = \"robot1/\"\n").unwrap();
        assert_eq!(c.namespace(), "/robot1");
    }
}
