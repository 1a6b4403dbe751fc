//! The gateway's RON config: the zenoh session (mode, endpoints, scouting) and which topics
//! go out of this machine's loop (`export`) and come into it (`import`).

use navone_runtime::ron_file::{read_ron, RonFileError};
use serde::Deserialize;
use std::path::Path;
use thiserror::Error;

/// A channel of a loop the gateway can bridge; on zenoh it is `navone/<namespace>/<name>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Topic {
    Pose,
    Plan,
    CmdVel,
    ControllerStatus,
    Instruction,
    Replan,
    Map,
    Camera,
}

impl Topic {
    pub fn name(self) -> &'static str {
        match self {
            Topic::Pose => "pose",
            Topic::Plan => "plan",
            Topic::CmdVel => "cmd_vel",
            Topic::ControllerStatus => "controller_status",
            Topic::Instruction => "instruction",
            Topic::Replan => "replan",
            Topic::Map => "map",
            Topic::Camera => "camera",
        }
    }

    /// Whether a node that starts later must get the last message (as iceoryx2's history
    /// gives it on the machine itself).
    pub fn latched(self) -> bool {
        matches!(self, Topic::Plan | Topic::Instruction | Topic::Map)
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Peer,
    Client,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayConfig {
    #[serde(default = "peer")]
    pub mode: Mode,
    /// Zenoh endpoints to listen on (`tcp/0.0.0.0:7447`).
    #[serde(default)]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (`tcp/robot.local:7447`).
    #[serde(default)]
    pub connect: Vec<String>,
    /// Find peers by UDP multicast on the LAN (off: only the endpoints named).
    #[serde(default)]
    pub multicast_scouting: bool,
    /// The namespace in the zenoh key expressions; the loop's own when not given (a laptop
    /// watching robot `r1` from its own loop names `r1` here).
    #[serde(default)]
    pub zenoh_namespace: Option<String>,
    /// Topics this machine's loop publishes that go out to zenoh.
    #[serde(default)]
    pub export: Vec<Topic>,
    /// Topics that come in from zenoh and are published into this machine's loop.
    #[serde(default)]
    pub import: Vec<Topic>,
}

fn peer() -> Mode {
    Mode::Peer
}

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error(transparent)]
    Ron(#[from] RonFileError),
    #[error("{path}: {problem}")]
    Invalid { path: String, problem: String },
}

impl GatewayConfig {
    /// Reads and checks a config: a topic goes one way only (both ways would echo each
    /// message back), and there is something to bridge and somewhere to reach.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let cfg: Self = read_ron(path)?;
        let bad = |problem: String| ConfigError::Invalid {
            path: path.display().to_string(),
            problem,
        };
        if let Some(t) = cfg.export.iter().find(|t| cfg.import.contains(t)) {
            return Err(bad(format!(
                "topic {} is in both export and import; expected one direction per topic",
                t.name()
            )));
        }
        if cfg.export.is_empty() && cfg.import.is_empty() {
            return Err(bad(
                "export and import are empty; expected a topic to bridge".into(),
            ));
        }
        if cfg.listen.is_empty() && cfg.connect.is_empty() && !cfg.multicast_scouting {
            return Err(bad(
                "no listen or connect endpoint and multicast scouting off: no peer can be reached"
                    .into(),
            ));
        }
        Ok(cfg)
    }

    /// The zenoh session's configuration.
    pub fn zenoh(&self) -> Result<zenoh::Config, String> {
        let mut z = zenoh::Config::default();
        let json = |v: &[String]| serde_json::to_string(v).expect("strings");
        let mode = match self.mode {
            Mode::Peer => "\"peer\"",
            Mode::Client => "\"client\"",
        };
        let set = |z: &mut zenoh::Config, key: &str, value: &str| {
            z.insert_json5(key, value)
                .map_err(|e| format!("zenoh {key} = {value}: {e}"))
        };
        set(&mut z, "mode", mode)?;
        set(&mut z, "listen/endpoints", &json(&self.listen))?;
        set(&mut z, "connect/endpoints", &json(&self.connect))?;
        let scouting = if self.multicast_scouting {
            "true"
        } else {
            "false"
        };
        set(&mut z, "scouting/multicast/enabled", scouting)?;
        Ok(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<GatewayConfig, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.ron");
        std::fs::write(&path, text).unwrap();
        GatewayConfig::load(&path)
    }

    #[test]
    fn a_topic_both_ways_or_nowhere_to_reach_is_refused_by_name() {
        let e = load(r#"(listen: ["tcp/127.0.0.1:7447"], export: [pose, map], import: [map])"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("topic map is in both"), "{e}");
        let e = load("(export: [pose])").unwrap_err().to_string();
        assert!(e.contains("no peer can be reached"), "{e}");
        let e = load(r#"(listen: [], export: [odom])"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("odom"), "{e}");
        let ok = load(r#"(connect: ["tcp/127.0.0.1:7447"], import: [cmd_vel])"#).unwrap();
        assert_eq!(ok.mode, Mode::Peer);
        assert!(ok.zenoh().is_ok());
    }
}
