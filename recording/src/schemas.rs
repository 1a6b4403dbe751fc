//! The `.msg` definitions of every type a recording holds, and the `ros2msg` schema of each:
//! its own definition followed by those of every type it uses, each after a line of 80 `=`
//! and `MSG: package/Type`, which is how rosbag2 and Foxglove concatenate them. Nested types
//! are written with their package, so the dependencies are read off the definitions.

/// `(type, definition)`; types as `package/msg/Type`.
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/msg/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    (
        "geometry_msgs/msg/Point",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Vector3",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
    (
        "geometry_msgs/msg/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    ),
    (
        "geometry_msgs/msg/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
    ),
    (
        "nav_msgs/msg/Path",
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    ),
    (
        "geometry_msgs/msg/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    ),
    (
        "geometry_msgs/msg/TwistStamped",
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
    ),
    (
        "nav_msgs/msg/MapMetaData",
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n\
         uint32 height\ngeometry_msgs/Pose origin\n",
    ),
    (
        "nav_msgs/msg/OccupancyGrid",
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
    ),
    (
        "sensor_msgs/msg/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
         uint8 is_bigendian\nuint32 step\nuint8[] data\n",
    ),
    (
        "sensor_msgs/msg/RegionOfInterest",
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    ),
    (
        "sensor_msgs/msg/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
         float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n\
         uint32 binning_y\nsensor_msgs/RegionOfInterest roi\n",
    ),
    ("std_msgs/msg/String", "string data\n"),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/msg/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    ),
    (
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "navone_msgs/msg/Instruction",
        "# An instruction in plain language; the planner answers it with plans.\n\
         std_msgs/Header header\nuint64 id\nstring text\n",
    ),
    (
        "navone_msgs/msg/PlanInfo",
        "# What the plan on /plan with the same stamp answers and how it was made.\n\
         std_msgs/Header header\nuint64 id\nuint64 instruction_id\nuint64 map_seq\n\
         uint64 request_id\n# network | reextract\nstring kind\nfloat64 plan_ms\n\
         geometry_msgs/Point goal\n",
    ),
    (
        "navone_msgs/msg/ControllerStatus",
        "std_msgs/Header header\nuint64 plan_id\n# following | reached | blocked | stopped\n\
         string state\nstring reason\nfloat64 cross_track_m\nfloat64 progress_m\n\
         float64 plan_length_m\n",
    ),
    (
        "navone_msgs/msg/Replan",
        "std_msgs/Header header\nuint64 id\nuint64 instruction_id\nstring reason\n\
         string kind\n",
    ),
    (
        "navone_msgs/msg/RejectCount",
        "string channel\nuint64 count\n",
    ),
    (
        "navone_msgs/msg/Heartbeat",
        "std_msgs/Header header\nstring node\n# starting | ready | stopping | holding\n\
         string state\nuint32 pid\nuint64 seq\n# how long the worker has been on its job, s\n\
         float64 busy_s\n# inputs let go unprocessed because the node was behind\n\
         uint64 dropped\nuint64 rejected\nnavone_msgs/RejectCount[] rejected_by\n",
    ),
];

/// The definition of `package/msg/Type` (`None` for a type this module does not know).
pub fn definition(ty: &str) -> Option<&'static str> {
    DEFINITIONS.iter().find(|(t, _)| *t == ty).map(|(_, d)| *d)
}

/// The nested types a definition uses, as `package/msg/Type`, in order of first use.
fn nested(definition: &str) -> impl Iterator<Item = String> + '_ {
    definition
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| l.split_whitespace().next())
        .map(|t| t.split('[').next().unwrap_or(t))
        .filter_map(|t| t.split_once('/'))
        .map(|(package, name)| format!("{package}/msg/{name}"))
}

/// The `ros2msg` schema of `ty`: its definition, then each type it uses (at any depth) once.
pub fn schema(ty: &str) -> Option<String> {
    let mut out = definition(ty)?.to_string();
    let mut seen = vec![ty.to_string()];
    let mut todo: Vec<String> = nested(definition(ty)?).collect();
    todo.reverse();
    while let Some(t) = todo.pop() {
        if seen.contains(&t) {
            continue;
        }
        let d = definition(&t)?;
        out.push_str(&"=".repeat(80));
        out.push_str(&format!("\nMSG: {}\n{d}", t.replacen("/msg/", "/", 1)));
        let mut more: Vec<String> = nested(d).collect();
        more.reverse();
        todo.extend(more);
        seen.push(t);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_nested_type_is_defined_and_appears_once_in_the_schema() {
        for (ty, _) in DEFINITIONS {
            let s = schema(ty).unwrap_or_else(|| panic!("{ty}: a nested type is missing"));
            let sections: Vec<&str> = s.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
            let mut unique = sections.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(sections.len(), unique.len(), "{ty}: {sections:?}");
        }
        let path = schema("nav_msgs/msg/Path").unwrap();
        for t in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/PoseStamped",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
        ] {
            assert!(
                path.contains(&format!("\nMSG: {t}\n")),
                "{t} missing:\n{path}"
            );
        }
        assert!(path.starts_with("std_msgs/Header header\n"));
    }
}
