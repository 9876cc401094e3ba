//! `swarf gui [JOB.toml]`: the workstation window.

use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf gui`.
#[derive(Args, Debug)]
pub struct GuiArgs {
    /// A job file to load at start.
    pub job: Option<PathBuf>,
    /// Run the job's operations as soon as it is loaded.
    #[arg(long, requires = "job")]
    pub run: bool,
}

pub fn run(a: GuiArgs) -> crate::Result<i32> {
    crate::gui::run(a.job, a.run)?;
    Ok(0)
}
