//! Progress bars on stderr (indicatif), hidden when disabled or when stderr is not a terminal.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Factory of progress bars that are either all visible or all hidden.
pub struct Progress {
    visible: bool,
}

impl Progress {
    /// Visible bars when `requested` and stderr is a terminal; hidden ones otherwise.
    pub fn new(requested: bool) -> Self {
        Self {
            visible: requested && std::io::stderr().is_terminal(),
        }
    }

    fn target(&self) -> ProgressDrawTarget {
        if self.visible {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        }
    }

    /// A bar of `len` steps.
    pub fn bar(&self, len: u64, message: &'static str) -> ProgressBar {
        let pb = ProgressBar::with_draw_target(Some(len), self.target());
        if let Ok(style) = ProgressStyle::with_template(
            "{msg:50} [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
        ) {
            pb.set_style(style);
        }
        pb.set_message(message);
        pb
    }

    /// A spinner for a stage without a step count.
    pub fn spinner(&self, message: &'static str) -> ProgressBar {
        let pb = ProgressBar::with_draw_target(None, self.target());
        if let Ok(style) = ProgressStyle::with_template("{msg:50} [{elapsed_precise}] {spinner}") {
            pb.set_style(style);
        }
        pb.set_message(message);
        pb.enable_steady_tick(std::time::Duration::from_millis(200));
        pb
    }
}
