//! `docs/configuration.md` against the config structs: every field a struct reads has a
//! line in its table, and every line names a field the struct reads. The field lists come
//! from serde itself (what `deserialize_struct` is asked for), so a field added to a struct
//! without a line in the reference fails here.

use serde::de::{self, DeserializeOwned, Visitor};
use std::collections::BTreeSet;

/// The error a [`FieldNames`] deserializer stops with once it has the names.
#[derive(Debug)]
struct Stop(String);

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Stop {}

impl de::Error for Stop {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Stop(msg.to_string())
    }
}

/// A deserializer that only records the field names a struct asks for.
struct FieldNames<'a>(&'a mut Vec<&'static str>);

impl<'de> de::Deserializer<'de> for FieldNames<'_> {
    type Error = Stop;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Stop> {
        Err(Stop("not a struct".into()))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, Stop> {
        self.0.extend_from_slice(fields);
        Err(Stop("recorded".into()))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 u8 u16 u32 u64 f32 f64 char str string bytes byte_buf option
        unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

/// The fields serde reads for `T`.
fn fields<T: DeserializeOwned>() -> BTreeSet<&'static str> {
    let mut names = Vec::new();
    let _ = T::deserialize(FieldNames(&mut names));
    assert!(
        !names.is_empty(),
        "{} is not a struct",
        std::any::type_name::<T>()
    );
    names.into_iter().collect()
}

/// The field names of the table under `### \`name\`` in the reference.
fn documented(reference: &str, name: &str) -> BTreeSet<String> {
    let heading = format!("### `{name}`");
    let start = reference
        .find(&heading)
        .unwrap_or_else(|| panic!("docs/configuration.md has no section {heading}"));
    reference[start + heading.len()..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .filter_map(|l| l.split('`').nth(1).map(str::to_string))
        .collect()
}

#[test]
fn every_config_field_has_a_line_in_the_reference_and_every_line_a_field() {
    use navone_mapper::config::{FloorConfig, MapperConfig, StereoConfig};
    use navone_supervisor::config::{
        EpisodeRef, LaunchConfig, NodeConfig, PhaseConfig, ReplanRule,
    };
    let reference =
        std::fs::read_to_string(navone_tests::workspace().join("docs/configuration.md")).unwrap();
    let structs: Vec<(&str, BTreeSet<&str>)> = vec![
        ("Body", fields::<navone_runtime::body::Body>()),
        ("LaunchConfig", fields::<LaunchConfig>()),
        ("PhaseConfig", fields::<PhaseConfig>()),
        ("NodeConfig", fields::<NodeConfig>()),
        ("EpisodeRef", fields::<EpisodeRef>()),
        ("ReplanRule", fields::<ReplanRule>()),
        (
            "ControllerConfig",
            fields::<navone_controller::config::ControllerConfig>(),
        ),
        ("Weights", fields::<navone_controller::config::Weights>()),
        ("Profile", fields::<navone_controller::config::Profile>()),
        ("MapperConfig", fields::<MapperConfig>()),
        ("FloorConfig", fields::<FloorConfig>()),
        ("StereoConfig", fields::<StereoConfig>()),
        (
            "ModelConfig",
            fields::<navone_planner::model::config::ModelConfig>(),
        ),
        (
            "TrainConfig",
            fields::<navone_planner::train::trainer::TrainConfig>(),
        ),
        (
            "BridgeConfig",
            fields::<navone_ros2::config::BridgeConfig>(),
        ),
        ("Topics", fields::<navone_ros2::config::Topics>()),
        ("Frames", fields::<navone_ros2::config::Frames>()),
        (
            "CameraTopics",
            fields::<navone_ros2::config::CameraTopics>(),
        ),
        (
            "GatewayConfig",
            fields::<navone_gateway::config::GatewayConfig>(),
        ),
    ];
    let mut problems = Vec::new();
    for (name, read) in &structs {
        let doc = documented(&reference, name);
        for f in read.iter().filter(|f| !doc.contains(**f)) {
            problems.push(format!("{name}.{f} has no line"));
        }
        for f in doc.iter().filter(|f| !read.contains(f.as_str())) {
            problems.push(format!("{name}.{f} is documented but not read"));
        }
    }
    assert!(problems.is_empty(), "docs/configuration.md: {problems:#?}");
}

#[test]
fn a_field_missing_from_the_reference_is_found() {
    let table = "### `X`\n\n| field | type |\n|---|---|\n| `a` | `f64` |\n\nafter\n";
    assert_eq!(documented(table, "X"), BTreeSet::from(["a".to_string()]));
    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Two {
        a: f64,
        b: f64,
    }
    assert_eq!(fields::<Two>(), BTreeSet::from(["a", "b"]));
}
