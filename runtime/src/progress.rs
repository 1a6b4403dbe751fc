//! The one look of every long command's progress (dataset generation, rendering, mapping,
//! evaluation, training): a bar when the length is known, a counter when it is not, on
//! standard error and only when that is a terminal (a log file or a pipe gets none).

pub use indicatif::ProgressBar;
use indicatif::ProgressStyle;

/// A bar over `len` items of `unit` ("episodes", "houses", …); `set_message` names the stage.
pub fn bar(len: u64, unit: &str) -> ProgressBar {
    styled(
        ProgressBar::new(len),
        &format!("{{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{elapsed}} elapsed, ETA {{eta}}"),
    )
}

/// A running count of `unit` whose total is not known in advance.
pub fn counter(unit: &str) -> ProgressBar {
    styled(
        ProgressBar::new_spinner(),
        &format!("{{spinner}} {{msg}} {{pos}} {unit}, {{elapsed}} elapsed"),
    )
}

fn styled(bar: ProgressBar, template: &str) -> ProgressBar {
    bar.with_style(
        ProgressStyle::with_template(template)
            .expect("the templates above are valid")
            .progress_chars("=> "),
    )
}
