//! The ROS 2 side of the bridge: one DDS participant on `ROS_DOMAIN_ID`'s domain, one ROS
//! node (`/navone/bridge`), its topics with the QoS Nav2 gives them, and a poll set that holds
//! every subscription, whose descriptor wakes the node's event loop ([`Wire::fd`]).
//!
//! QoS: drivers publish odometry reliable or best effort ("sensor data"), so it is read best
//! effort, which matches both; `/tf` the same; `/tf_static` reliable and transient local, to
//! get the transforms published before the bridge started. Instructions and goal poses are
//! reliable and volatile: a restarted bridge never runs an old one again. A camera's images
//! and calibration are read best effort, with room for the newest two images only. Out, `cmd_vel` is reliable;
//! the map, plan, goal and status are reliable and transient local, so that RViz or
//! `ros2 topic echo` started later sees the current ones.

use crate::config::BridgeConfig;
use navone_recording::ros_msgs::{
    CameraInfo, Image, OccupancyGrid, Odometry, Path, PoseStamped, StringMsg, TfMessage, Twist,
    TwistStamped,
};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::os::fd::AsRawFd;
use std::time::Duration;
use thiserror::Error;

/// The environment variable that picks the DDS domain, as in ROS 2.
pub const DOMAIN_ENV: &str = "ROS_DOMAIN_ID";

#[derive(Debug, Error)]
pub enum WireError {
    #[error("{DOMAIN_ENV}={0:?}: expected a domain id from 0 to 232")]
    Domain(String),
    #[error("ROS 2 {what} {name}: {detail}")]
    Dds {
        what: &'static str,
        name: String,
        detail: String,
    },
}

fn dds(what: &'static str, name: &str, e: impl std::fmt::Debug) -> WireError {
    WireError::Dds {
        what,
        name: name.into(),
        detail: format!("{e:?}"),
    }
}

/// The DDS domain `ROS_DOMAIN_ID` names (0 when unset).
pub fn domain_from_env() -> Result<u16, WireError> {
    match std::env::var(DOMAIN_ENV) {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => s
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or(WireError::Domain(s)),
    }
}

/// `cmd_vel` as the base takes it.
pub enum CmdVel {
    Twist(Publisher<Twist>),
    Stamped(Publisher<TwistStamped>),
}

/// An RGB-D camera's topics, read best effort (sensor data), which matches every driver.
pub struct CameraSubs {
    pub image: Subscription<Image>,
    pub info: Subscription<CameraInfo>,
    pub depth: Subscription<Image>,
}

pub struct Wire {
    pub odom: Subscription<Odometry>,
    pub tf: Subscription<TfMessage>,
    pub tf_static: Subscription<TfMessage>,
    pub instruction: Subscription<StringMsg>,
    pub goal_pose: Subscription<PoseStamped>,
    pub camera: Option<CameraSubs>,
    pub cmd_vel: CmdVel,
    pub map: Publisher<OccupancyGrid>,
    pub plan: Publisher<Path>,
    pub goal: Publisher<PoseStamped>,
    pub status: Publisher<StringMsg>,
    poll: Poll,
    events: Events,
    // Declared last: the endpoints above are dropped before their node.
    node: Node,
}

fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(20)))
        .history(History::KeepLast { depth: 10 })
}

fn latched() -> QosProfile {
    reliable()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

fn best_effort() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 10 })
}

/// Images are large: only the newest few wait.
fn images() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 2 })
}

impl Wire {
    /// Joins `domain` and makes every topic of `cfg` (the camera's only with `camera`).
    pub fn open(cfg: &BridgeConfig, domain: u16, camera: bool) -> Result<Self, WireError> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain))
            .map_err(|e| dds("participant on domain", &domain.to_string(), e))?;
        let name = NodeName::new("/navone", "bridge").map_err(|e| dds("node", "bridge", e))?;
        let mut node = context
            .new_node(name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| dds("node", "/navone/bridge", e))?;
        let t = &cfg.topics;
        let mut make = Maker { node: &mut node };
        let cmd_vel = match cfg.cmd_vel_stamped {
            true => CmdVel::Stamped(make.publisher(
                &t.cmd_vel,
                "geometry_msgs",
                "TwistStamped",
                reliable(),
            )?),
            false => {
                CmdVel::Twist(make.publisher(&t.cmd_vel, "geometry_msgs", "Twist", reliable())?)
            }
        };
        let c = &cfg.camera;
        let camera = match camera {
            false => None,
            true => Some(CameraSubs {
                image: make.subscription(&c.image, "sensor_msgs", "Image", images())?,
                info: make.subscription(
                    &c.camera_info,
                    "sensor_msgs",
                    "CameraInfo",
                    best_effort(),
                )?,
                depth: make.subscription(&c.depth, "sensor_msgs", "Image", images())?,
            }),
        };
        let mut wire = Self {
            odom: make.subscription(&t.odom, "nav_msgs", "Odometry", best_effort())?,
            tf: make.subscription(&t.tf, "tf2_msgs", "TFMessage", best_effort())?,
            tf_static: make.subscription(&t.tf_static, "tf2_msgs", "TFMessage", latched())?,
            instruction: make.subscription(&t.instruction, "std_msgs", "String", reliable())?,
            goal_pose: make.subscription(
                &t.goal_pose,
                "geometry_msgs",
                "PoseStamped",
                reliable(),
            )?,
            camera,
            cmd_vel,
            map: make.publisher(&t.map, "nav_msgs", "OccupancyGrid", latched())?,
            plan: make.publisher(&t.plan, "nav_msgs", "Path", latched())?,
            goal: make.publisher(&t.goal, "geometry_msgs", "PoseStamped", latched())?,
            status: make.publisher(&t.status, "std_msgs", "String", latched())?,
            poll: Poll::new().map_err(|e| dds("poll", "", e))?,
            events: Events::with_capacity(16),
            node,
        };
        wire.register()?;
        Ok(wire)
    }

    fn register(&mut self) -> Result<(), WireError> {
        let r = self.poll.registry();
        let err = |e| dds("poll registration", "", e);
        r.register(&mut self.odom, Token(0), Interest::READABLE)
            .map_err(err)?;
        r.register(&mut self.tf, Token(1), Interest::READABLE)
            .map_err(err)?;
        r.register(&mut self.tf_static, Token(2), Interest::READABLE)
            .map_err(err)?;
        r.register(&mut self.instruction, Token(3), Interest::READABLE)
            .map_err(err)?;
        r.register(&mut self.goal_pose, Token(4), Interest::READABLE)
            .map_err(err)?;
        if let Some(c) = &mut self.camera {
            r.register(&mut c.image, Token(5), Interest::READABLE)
                .map_err(err)?;
            r.register(&mut c.info, Token(6), Interest::READABLE)
                .map_err(err)?;
            r.register(&mut c.depth, Token(7), Interest::READABLE)
                .map_err(err)?;
        }
        Ok(())
    }

    /// The poll set's descriptor: readable while a subscription has news.
    pub fn fd(&self) -> std::os::fd::RawFd {
        self.poll.as_raw_fd()
    }

    /// Clears the poll set's readiness; the caller then takes from every subscription until
    /// it is empty (the registrations are edge-triggered).
    pub fn clear(&mut self) {
        if let Err(e) = self.poll.poll(&mut self.events, Some(Duration::ZERO)) {
            tracing::warn!("ros2: poll: {e}");
        }
    }

    /// How many subscribers `cmd_vel` has matched (a base that listens).
    pub fn cmd_vel_subscribers(&self) -> usize {
        match &self.cmd_vel {
            CmdVel::Twist(p) => p.get_subscription_count(&self.node),
            CmdVel::Stamped(p) => p.get_subscription_count(&self.node),
        }
    }
}

/// Makes the node's topics, each with its ROS name and type.
struct Maker<'a> {
    node: &'a mut Node,
}

impl Maker<'_> {
    fn topic(
        &mut self,
        name: &str,
        package: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, WireError> {
        let n = Name::parse(name).map_err(|e| dds("topic name", name, e))?;
        self.node
            .create_topic(&n, MessageTypeName::new(package, ty), qos)
            .map_err(|e| dds("topic", name, e))
    }

    fn subscription<M: DeserializeOwned + 'static>(
        &mut self,
        name: &str,
        package: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Result<Subscription<M>, WireError> {
        let topic = self.topic(name, package, ty, &qos)?;
        self.node
            .create_subscription(&topic, Some(qos))
            .map_err(|e| dds("subscription", name, e))
    }

    fn publisher<M: Serialize>(
        &mut self,
        name: &str,
        package: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Result<Publisher<M>, WireError> {
        let topic = self.topic(name, package, ty, &qos)?;
        self.node
            .create_publisher(&topic, Some(qos))
            .map_err(|e| dds("publisher", name, e))
    }
}

/// Read errors in a row after which a drain gives up until the next wake-up (a sample that
/// fails to decode must not hold the event loop).
const MAX_ERRORS: usize = 64;

/// Takes every message a subscription holds, passing each (or why it could not be read) on.
pub fn drain<M: DeserializeOwned + 'static>(
    sub: &Subscription<M>,
    mut f: impl FnMut(Result<M, String>),
) {
    let mut errors = 0;
    while errors < MAX_ERRORS {
        match sub.take() {
            Ok(Some((m, _info))) => f(Ok(m)),
            Ok(None) => return,
            Err(e) => {
                errors += 1;
                f(Err(format!("{e:?}")))
            }
        }
    }
}
