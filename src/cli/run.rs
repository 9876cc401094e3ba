//! `swarf run JOB.toml`: load, check and run a job.

use crate::job::Job;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The job file (TOML).
    pub job: PathBuf,
    /// Write the job report (per operation: lengths, warnings, what was not cut) as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Post the program to this G-code file.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Post to use with `-o` (a shipped post or a post TOML file; default: the job's
    /// post, else the machine's default post).
    #[arg(long)]
    pub post: Option<String>,
    /// Simulate the program on the job's stock (implied by --png and --stl); the report
    /// gains a `simulation` key.
    #[arg(long)]
    pub sim: bool,
    #[command(flatten)]
    pub sim_options: super::sim::SimOptions,
}

pub fn run(a: RunArgs) -> crate::Result<i32> {
    let spin = super::spinner("loading job");
    let job = Job::load(&a.job)?;
    if let Some(s) = spin {
        s.finish_and_clear();
    }
    let (progress, bar) = super::progress_bar("operations");
    progress.start(job.operations.len() as u64);
    let out = job.run(&progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let lengths = out.toolpath.lengths(None);
    println!(
        "{}: {} operations, {} moves, feed {:.1} mm, rapid {:.1} mm",
        job.name,
        out.reports.len(),
        out.toolpath.len(),
        lengths.feed,
        lengths.rapid
    );
    for r in &out.reports {
        println!(
            "  {} ({}, T{}): cutting {:.1} mm, air {:.1} mm",
            r.name, r.kind, r.tool, r.cutting_mm, r.air_mm
        );
        if let Some(c) = &r.cutting_data {
            println!("    feeds and speeds: {}", c.describe());
        }
        if let Some(rest) = &r.rest {
            println!("    {}", rest.describe());
        }
        if let Some(s) = &r.steep_shallow {
            println!("    {}", s.describe());
        }
        let feeds_warnings = r.cutting_data.iter().flat_map(|c| &c.warnings);
        for w in r.warnings.iter().chain(feeds_warnings) {
            println!("    warning: {w}");
        }
        for u in &r.uncut {
            println!("    not cut: {u}");
        }
    }
    if let Some(path) = &a.output {
        post_program(&job, &out.toolpath, path, a.post.as_deref())?;
    }
    let simulation = if a.sim || a.sim_options.png.is_some() || a.sim_options.stl.is_some() {
        Some(super::sim::simulate_and_write(
            &job.name,
            &out.toolpath,
            &crate::sim::SimTools::library(&job.tools),
            &job.stock,
            Some(&job.machine),
            job.model.as_ref(),
            &a.sim_options,
        )?)
    } else {
        None
    };
    if let Some(p) = &a.report {
        let mut v = serde_json::json!({ "job": job.name, "operations": out.reports });
        if let Some(s) = &simulation {
            v["simulation"] = serde_json::to_value(&s.report).unwrap_or_default();
        }
        std::fs::write(p, serde_json::to_string_pretty(&v).expect("json"))
            .map_err(|e| crate::Error::io(p, &e))?;
    }
    Ok(simulation.as_ref().map(super::sim::verdict).unwrap_or(0))
}

/// Posts the job's toolpath to `path` and says what the post rewrote.
fn post_program(
    job: &Job,
    toolpath: &crate::toolpath::Toolpath,
    path: &std::path::Path,
    post: Option<&str>,
) -> crate::Result<()> {
    let (post, posted) = job.post_program(toolpath, post)?;
    std::fs::write(path, &posted.text).map_err(|e| crate::Error::io(path, &e))?;
    println!(
        "posted {} lines for {} to {}",
        posted.lines,
        post.def.name,
        path.display()
    );
    for r in &posted.rewrites {
        println!("  rewrite: {r}");
    }
    Ok(())
}
