//! `navone-controller replay`: the controller node stepped again along a recording of a run
//! (a bag folder or `.mcap` file), with the node's settings or others, printing each command
//! the replay gives otherwise (or every one) beside the recorded one, and a summary.

use anyhow::{bail, Result};
use navone_controller::critics::from_config;
use navone_controller::replay::{replay, ArcRow, Compared, Summary};
use navone_controller::report::reported;
use navone_recording::read_control;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The run's recording: a bag folder (`{out}/run`) or an `.mcap` file.
    #[arg(long)]
    bag: PathBuf,
    /// The settings: the live node's to check it, others to see what they do.
    #[command(flatten)]
    settings: super::ConfigArgs,
    /// Only commands from this many seconds after the recording's first message.
    #[arg(long, default_value_t = 0.0)]
    from: f64,
    /// Only commands up to this many seconds after the recording's first message.
    #[arg(long)]
    to: Option<f64>,
    /// Print every command in the window, not only those the replay gives otherwise.
    #[arg(long)]
    all: bool,
    /// Explain the first step this many seconds after the recording's first message or
    /// later: every arc its search sampled, cheapest first, with each critic's score.
    #[arg(long)]
    explain: Option<f64>,
}

pub fn run(a: ReplayArgs) -> Result<()> {
    let cfg = a.settings.load()?;
    let events = read_control(&a.bag)?;
    let Some(t0) = events.iter().map(|e| e.stamp_s()).reduce(f64::min) else {
        bail!(
            "{}: the recording holds no map, plan, pose or command",
            a.bag.display()
        );
    };
    let to = a.to.unwrap_or(f64::INFINITY);
    let critics: Vec<&str> = from_config(&cfg).iter().map(|k| k.critic.name()).collect();
    let (mut out, mut explained, mut last) = (Printer::default(), false, t0);
    out.print(format_args!(
        "t_s\tlive_v\tlive_w\tlive_status\treplay_v\treplay_w\treplay_status\tclearance_m\tprogress_m"
    ));
    let sum = replay(cfg, &events, a.explain.map(|t| t0 + t), |c| {
        let t = c.t - t0;
        (explained, last) = (explained || c.arcs.is_some(), c.t);
        if c.arcs.is_some() || ((a.from..=to).contains(&t) && (a.all || !c.same())) {
            out.print(format_args!("{}", line(t, c)));
        }
        match c.arcs.as_deref() {
            Some([]) => out.print(format_args!(
                "  (no search: turning in place, at the goal or stopped)"
            )),
            Some(arcs) => out.print(format_args!("{}", arcs_table(arcs, &critics).trim_end())),
            None => {}
        }
    });
    if let Some(s) = a.explain.filter(|_| !explained) {
        let end = last - t0;
        out.print(format_args!(
            "--explain {s}: no step stepped at or after {s} s (the last command is at {end:.2} s)"
        ));
    }
    out.print(format_args!("{}", summary(&sum, t0)));
    out.finish()
}

/// Standard output, line by line, until it fails: a reader that went away (`| head`) ends
/// the printing quietly; any other failure is the command's error.
#[derive(Default)]
struct Printer {
    failed: Option<std::io::Error>,
}

impl Printer {
    fn print(&mut self, line: std::fmt::Arguments) {
        if self.failed.is_none() {
            if let Err(e) = writeln!(std::io::stdout().lock(), "{line}") {
                self.failed = Some(e);
            }
        }
    }

    fn finish(self) -> Result<()> {
        match self.failed {
            Some(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
            _ => Ok(()),
        }
    }
}

/// A command's line: time, the recorded command and status, the replay's, the clearance
/// beyond the footprint and the progress along the plan.
fn line(t: f64, c: &Compared) -> String {
    let live = c
        .live_status
        .map_or("-".to_string(), |(s, why)| words(s, why));
    let (v, w, status, progress) = match &c.replay {
        None => ("-".into(), "-".into(), "held".into(), "-".into()),
        Some(o) => {
            let (s, why) = reported(o.status);
            let progress = format!("{:.2}/{:.2}", o.progress, o.plan_length);
            (
                format!("{:.3}", o.cmd.v),
                format!("{:.3}", o.cmd.w),
                words(s.name(), why),
                progress,
            )
        }
    };
    let clear = c.clearance.map_or("-".into(), |d| format!("{d:.3}"));
    let (lv, lw) = c.live;
    format!("{t:.2}\t{lv:.3}\t{lw:.3}\t{live}\t{v}\t{w}\t{status}\t{clear}\t{progress}")
}

/// An explained step's arcs, cheapest first, the inadmissible last.
fn arcs_table(arcs: &[ArcRow], critics: &[&str]) -> String {
    let mut rows: Vec<&ArcRow> = arcs.iter().collect();
    rows.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    let mut out = format!("  v\tw\tcost\tmin_clearance_m\t{}\n", critics.join("\t"));
    for r in rows {
        let scores: Vec<String> = r.scores.iter().map(|s| format!("{s:.3}")).collect();
        let clear = r
            .min_clearance
            .map_or("inadmissible".into(), |d| format!("{d:.3}"));
        out += &format!(
            "  {:.3}\t{:.3}\t{:.3}\t{clear}\t{}\n",
            r.v,
            r.w,
            r.cost,
            scores.join("\t")
        );
    }
    out
}

fn words(state: &str, reason: &str) -> String {
    match reason {
        "" => state.to_string(),
        why => format!("{state}/{why}"),
    }
}

fn summary(s: &Summary, t0: f64) -> String {
    let stepped = s.commands - s.held;
    let first = s
        .first_differ
        .map_or(String::new(), |t| format!(", the first at {:.2} s", t - t0));
    format!(
        "replayed {} commands ({} held, not stepped): {} of {stepped} as recorded, {} otherwise{first}",
        s.commands,
        s.held,
        stepped - s.differ,
        s.differ,
    )
}
