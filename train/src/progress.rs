//! The progress bar every long command shows on a terminal (indicatif), one style for all.

use indicatif::{ProgressBar, ProgressStyle};

/// A bar over `total` items called `unit`; hidden when `shown` is false (stderr is not a
/// terminal).
pub fn bar(total: u64, unit: &str, shown: bool) -> ProgressBar {
    if !shown {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    let template = format!(
        "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {unit} ({{per_sec}}, eta {{eta}}) {{msg}}"
    );
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}
