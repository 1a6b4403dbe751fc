//! Command-line helpers every binary shares: the one parser of comma-separated numbers
//! (`X,Z,YAW`, `ROW,COL`, `AT,DISTANCE`, a list of noise levels), usable as a clap
//! `value_parser`, the arguments that name an episode, and the check that every argument
//! of a command line has a help line.

use crate::{DatasetLayout, Episode, EpisodeError};
use std::path::PathBuf;
use std::str::FromStr;

/// `--data DIR [--split S] --episode ID`: an episode of a dataset, for the nodes that take
/// one (the simulated robot's house and start, the oracle's reference path).
#[derive(clap::Args, Debug, Clone)]
pub struct EpisodeArgs {
    /// Dataset folder (navone-sim generate).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Split of --episode.
    #[arg(long, default_value = "val_unseen")]
    pub split: String,
    /// Episode id.
    #[arg(long)]
    pub episode: Option<String>,
}

impl EpisodeArgs {
    /// The dataset and the episode, when both are given.
    pub fn load(&self) -> Result<Option<(DatasetLayout, Episode)>, EpisodeError> {
        match (&self.data, &self.episode) {
            (Some(d), Some(id)) => {
                let layout = DatasetLayout::new(d);
                let ep = layout.episode(&self.split, id)?;
                Ok(Some((layout, ep)))
            }
            _ => Ok(None),
        }
    }
}

/// A number a command line may carry; floats must be finite.
pub trait Number: FromStr + Copy {
    fn valid(self) -> bool {
        true
    }
}

impl Number for f64 {
    fn valid(self) -> bool {
        self.is_finite()
    }
}
impl Number for i64 {}
impl Number for u32 {}
impl Number for usize {}

/// Numbers separated by commas (spaces around them allowed), at least one.
pub fn number_list<T: Number>(text: &str) -> Result<Vec<T>, String> {
    text.split(',')
        .map(|f| {
            f.trim()
                .parse::<T>()
                .ok()
                .filter(|v| v.valid())
                .ok_or_else(|| format!("{:?} is not a finite number", f.trim()))
        })
        .collect()
}

/// Exactly `N` numbers separated by commas.
pub fn numbers<T: Number, const N: usize>(text: &str) -> Result<[T; N], String> {
    let v = number_list::<T>(text)?;
    let found = v.len();
    v.try_into()
        .map_err(|_| format!("expected {N} numbers separated by commas, found {found}"))
}

/// Panics naming every argument (and subcommand) of `cmd` that has no help text: the test
/// each binary runs on its own command line.
pub fn assert_documented(cmd: &clap::Command) {
    let mut missing = Vec::new();
    collect_undocumented(cmd, cmd.get_name(), &mut missing);
    assert!(missing.is_empty(), "without a help line: {missing:?}");
}

fn collect_undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
    cmd.clone().debug_assert();
    for a in cmd.get_arguments() {
        let builtin = matches!(a.get_id().as_str(), "help" | "version");
        if !builtin && a.get_help().is_none() && a.get_long_help().is_none() {
            out.push(format!("{path} {}", a.get_id()));
        }
    }
    for sub in cmd.get_subcommands() {
        if sub.get_name() == "help" {
            continue;
        }
        let sub_path = format!("{path} {}", sub.get_name());
        if sub.get_about().is_none() && sub.get_long_about().is_none() {
            out.push(sub_path.clone());
        }
        collect_undocumented(sub, &sub_path, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_counted_checked_and_named() {
        assert_eq!(numbers::<f64, 3>("1, -2.5,0.3"), Ok([1.0, -2.5, 0.3]));
        assert_eq!(numbers::<i64, 2>("4,7"), Ok([4, 7]));
        let e = numbers::<f64, 3>("1,2").unwrap_err();
        assert!(e.contains("expected 3") && e.contains("found 2"), "{e}");
        let e = numbers::<f64, 2>("1,NaN").unwrap_err();
        assert!(e.contains("\"NaN\""), "{e}");
        assert!(numbers::<i64, 2>("1.5,2").is_err());
        assert_eq!(number_list::<f64>("0.05,0.1"), Ok(vec![0.05, 0.1]));
    }
}
