//! `navone-ros2 serve --config configs/ros2.ron [--camera]`: the ROS 2 bridge node of the
//! loop; the DDS domain is `ROS_DOMAIN_ID`'s, as in ROS 2.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "navone-ros2",
    version,
    about = "ROS 2 bridge for the NavOne loop"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run as a node of the loop: odometry, TF, instructions (and a camera) in; cmd_vel,
    /// map, plan, goal and status out.
    Serve(navone_ros2::serve::ServeArgs),
    /// Time what one odometry message and one RGB-D camera frame cost the bridge's event
    /// loop, side by side.
    Bench(navone_ros2::bench::BenchArgs),
}

fn main() -> ExitCode {
    navone_runtime::logging::init();
    navone_runtime::exit::code(match Cli::parse().command {
        Command::Serve(a) => navone_ros2::serve::serve(&a),
        Command::Bench(a) => navone_ros2::bench::run(a),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_argument_has_help() {
        navone_runtime::cli::assert_documented(&<super::Cli as clap::CommandFactory>::command());
    }
}
