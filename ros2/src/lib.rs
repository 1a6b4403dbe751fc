//! NavOne's ROS 2 bridge: the loop drives any ROS 2 robot over DDS (`ros2-client`, pure Rust).
//! It stands on the runtime, RGB-D frames, the IPC layer and the recording's ROS 2 message
//! structs; it must not depend on another node or the supervisor.
//!
//! A TurtleBot 4, a Clearpath base, anything Nav2 drives: no ROS installation is needed.
//!
//! Odometry and TF in become the loop's pose, instructions in become the loop's instructions;
//! the controller's commands go out on `cmd_vel`, the map, the plan, its goal and the
//! mission's status go out for RViz and scripts; an RGB-D camera's frames, placed by TF and
//! the odometry at their stamps, go to the live mapper. Frames turn between ROS's Z-up and the
//! loop's Y-up in `navone_recording::zup`.

pub mod bench;
pub mod camera;
pub mod command;
pub mod config;
pub mod history;
pub mod localisation;
pub mod serve;
pub mod stamp;
pub mod status;
pub mod tf_tree;
pub mod wire;
