//! `swarf sim FILE.nc`: simulate a G-code program on stock — material removal, crashes,
//! gouges against the part, cycle time — and write pictures, the stock mesh and a report.
//! The program is read and simulated as a stream: memory holds the stock, not the program.

use crate::error::{Error, Result};
use crate::gcode::{self, Dialect, Options};
use crate::geom::{self, DVec3, Stock};
use crate::machine::Machine;
use crate::sim::verify::VerifyConfig;
use crate::sim::{self, Outcome, SimConfig, SimTools};
use crate::tool::{Cutter, ToolLibrary};
use crate::toolpath::{Move, Toolpath};
use clap::Args;
use std::path::{Path, PathBuf};

/// Simulation options shared by `swarf sim` and `swarf run`.
#[derive(Args, Debug, Clone)]
pub struct SimOptions {
    /// Cell size of the stock model (mm); coarsened with a message if memory runs short.
    #[arg(long, default_value_t = 0.25)]
    pub resolution: f64,
    /// Memory the simulation may use (MB).
    #[arg(long, default_value_t = 2048)]
    pub memory_mb: usize,
    /// Refuse a resolution that does not fit the memory instead of coarsening it.
    #[arg(long)]
    pub no_coarsen: bool,
    /// Removal deeper than this into the part is a gouge (mm).
    #[arg(long, default_value_t = 0.02)]
    pub gouge_tolerance: f64,
    /// Material the program is meant to leave on the part (mm).
    #[arg(long, default_value_t = 0.0)]
    pub stock_to_leave: f64,
    /// Material above the stock to leave thicker than this is a leftover (mm).
    #[arg(long, default_value_t = 0.05)]
    pub leftover_tolerance: f64,
    /// Write pictures of the cut stock (isometric and top view) as PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Height of the PNG in pixels (the width is twice that).
    #[arg(long, default_value_t = 800)]
    pub png_size: usize,
    /// Write the cut stock's surface as binary STL.
    #[arg(long)]
    pub stl: Option<PathBuf>,
    /// Where the tool is before the program (set by `swarf sim --start`; `None`: at the
    /// first motion's target).
    #[arg(skip)]
    pub start: Option<DVec3>,
}

impl SimOptions {
    fn config(&self) -> SimConfig {
        SimConfig {
            resolution: self.resolution,
            memory_budget: self.memory_mb.saturating_mul(1 << 20),
            coarsen: !self.no_coarsen,
            start: self.start,
            ..Default::default()
        }
    }
    fn check(&self) -> VerifyConfig {
        VerifyConfig {
            gouge_tolerance: self.gouge_tolerance,
            stock_to_leave: self.stock_to_leave,
            leftover_tolerance: self.leftover_tolerance,
            ..Default::default()
        }
    }
}

/// Arguments of `swarf sim`.
#[derive(Args, Debug)]
pub struct SimArgs {
    /// The G-code program.
    pub program: PathBuf,
    /// Machine (shipped id or TOML file): dialect and cycle-time model.
    #[arg(long)]
    pub machine: Option<String>,
    /// Stock: a box `XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX`, a cylinder
    /// `cylinder:CX,CY,RADIUS,ZMIN,ZMAX`, or a mesh file (STL/OBJ) in work coordinates.
    #[arg(long, allow_hyphen_values = true)]
    pub stock: String,
    /// The one tool of the program: flat:D, ball:D, bull:D:R, vbit:D:ANGLE, drill:D[:ANGLE].
    #[arg(long, conflicts_with = "tools")]
    pub tool: Option<String>,
    /// A tool library (TOML) giving the program's T numbers.
    #[arg(long)]
    pub tools: Option<PathBuf>,
    /// The part (STL/OBJ, work coordinates) to check for gouges and leftovers.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub reading: super::check::ReadingArgs,
    #[command(flatten)]
    pub options: SimOptions,
}

/// Runs the simulation and writes the pictures and the stock mesh; prints a summary.
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate_and_write(
    name: &str,
    toolpath: &Toolpath,
    tools: &SimTools,
    stock: &Stock,
    machine: Option<&Machine>,
    part: Option<&geom::Mesh>,
    options: &SimOptions,
) -> Result<Outcome> {
    with_bar(options, |progress| {
        sim::run_program(
            name,
            toolpath,
            tools,
            stock,
            machine,
            part,
            &options.config(),
            &options.check(),
            progress,
        )
    })
}

/// Runs `simulate` under a progress bar, then writes the pictures and the stock mesh and
/// prints a summary.
fn with_bar(
    options: &SimOptions,
    simulate: impl FnOnce(&crate::progress::Progress) -> Result<Outcome>,
) -> Result<Outcome> {
    let (progress, bar) = super::progress_bar("simulating");
    let out = simulate(&progress);
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let out = out?;
    if let Some(p) = &options.png {
        sim::render::render(out.sim.stock(), out.verification.as_ref(), options.png_size)
            .write_png(p)?;
    }
    if let Some(p) = &options.stl {
        let mesh = sim::output::stock_mesh(&out.sim);
        let f = std::fs::File::create(p).map_err(|e| Error::io(p, &e))?;
        let mut w = std::io::BufWriter::new(f);
        geom::stl::write_binary(&mesh, &mut w)
            .and_then(|_| std::io::Write::flush(&mut w))
            .map_err(|e| Error::io(p, &e))?;
    }
    print_summary(&out);
    Ok(out)
}

/// The interpreter's output handed to a streamed simulation: each move with where the
/// tool was and its line; the first 20 diagnostics printed.
struct Feeder<'a, 'f> {
    feed: &'a mut dyn FnMut(&Move, DVec3, Option<u32>),
    file: &'f Path,
    diagnostics: usize,
}

impl gcode::ngc::Sink for Feeder<'_, '_> {
    fn block(&mut self, line: u32, from: DVec3, moves: &[Move]) {
        let mut p = from;
        for m in moves {
            (self.feed)(m, p, Some(line));
            if let Some(t) = m.target() {
                p = t;
            }
        }
    }
    fn diagnostic(&mut self, d: gcode::Diagnostic) {
        if self.diagnostics < 20 {
            eprintln!("{}: {d}", self.file.display());
        }
        self.diagnostics += 1;
    }
}

fn print_summary(out: &Outcome) {
    let r = &out.report;
    for m in &r.messages {
        println!("note: {m}");
    }
    println!(
        "simulated {} moves at {} mm ({} cells, {:.1} MB) in {:.2} s",
        r.moves,
        r.resolution_mm,
        r.cells,
        r.memory_bytes as f64 / 1048576.0,
        r.simulation_s
    );
    println!(
        "removed {:.1} mm³ of {:.1} mm³",
        r.removed_volume_mm3, r.stock_volume_mm3
    );
    if let (Some(t), Some(n)) = (r.time_s, r.naive_time_s) {
        println!("cycle time {} (naive length/feed {})", hms(t), hms(n));
    }
    let line = |at: &sim::MoveRef| match at.line {
        Some(l) => format!("line {l}"),
        None => format!("move {}", at.index + 1),
    };
    for (what, list) in [
        ("rapid into material", &r.rapid_collisions),
        ("plunge of a tool that cannot plunge", &r.plunges),
        ("shank rubbing above the flutes", &r.shank_contacts),
        ("holder contact", &r.holder_contacts),
    ] {
        for e in list.iter().take(20) {
            println!("  {}: {what}, {:.2} mm³", line(&e.at), e.volume_mm3);
        }
        if list.len() > 20 {
            println!("  … {} more: {what}", list.len() - 20);
        }
    }
    for (c, limit) in r
        .engagement
        .iter()
        .filter_map(|c| c.limit_deg.map(|l| (c, l)))
    {
        let worst = c
            .over_limit
            .iter()
            .map(|o| o.engagement_deg)
            .fold(limit, f64::max);
        println!(
            "engagement of {}: {} moves over its {limit:.2}° limit, its helix entries among them{}",
            c.name,
            c.over_limit.len(),
            match c.over_limit.first() {
                Some(o) => format!(" (the first at {}, the largest {worst:.2}°)", line(&o.at)),
                None => String::new(),
            }
        );
    }
    if r.gouges.checked {
        println!(
            "gouges: {} (deepest {:.3} mm); leftovers: {} regions (thickest {:.3} mm)",
            r.gouges.count, r.gouges.max_depth_mm, r.leftovers.count, r.leftovers.max_mm
        );
        for g in r.gouges.list.iter().take(20) {
            let cause = g.cause.as_ref().map(line).unwrap_or_else(|| "?".into());
            println!(
                "  gouge {:.3} mm deep at X{:.3} Y{:.3} Z{:.3} ({:.2} mm²) by {cause}",
                g.depth_mm, g.position[0], g.position[1], g.position[2], g.area_mm2
            );
        }
    }
}

fn hms(s: f64) -> String {
    let t = s.round() as u64;
    format!("{}:{:02}:{:02} ({s:.1} s)", t / 3600, t / 60 % 60, t % 60)
}

/// Writes `value` as pretty JSON to `path`.
pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::invalid(format!("cannot write the report: {e}")))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, &e))
}

/// The exit code of a finished simulation: 1 when it found crashes or gouges.
pub(crate) fn verdict(out: &Outcome) -> i32 {
    let r = &out.report;
    if !r.rapid_collisions.is_empty() || !r.holder_contacts.is_empty() || r.gouges.count > 0 {
        1
    } else {
        0
    }
}

pub fn run(mut a: SimArgs) -> Result<i32> {
    let machine = a.machine.as_deref().map(Machine::load).transpose()?;
    let dialect = machine
        .as_ref()
        .map(|m| Dialect::of(m.controller))
        .unwrap_or_default();
    let mut opts = Options::new(dialect);
    opts.start = a.reading.start;
    opts.block_delete = a.reading.block_delete == super::check::Switch::On;
    opts.comments = false;
    opts.tool_table = a.reading.tool_table()?;
    a.options.start = Some(opts.start);
    opts.subroutine_path = a.reading.subroutine_path.clone();
    let tools = match (&a.tool, &a.tools) {
        (Some(t), _) => SimTools::one(Cutter::parse_short(t).map_err(|e| e.context("--tool"))?),
        (None, Some(p)) => SimTools::library(&ToolLibrary::load(p)?),
        (None, None) => {
            return Err(Error::invalid("no tool given")
                .hint("give --tool KIND:DIAMETER (e.g. flat:6) or --tools LIBRARY.toml"))
        }
    };
    let stock = Stock::parse(&a.stock)?;
    let part = a
        .model
        .as_deref()
        .map(|p| geom::load_mesh(p, 1.0))
        .transpose()?;
    let file = std::fs::File::open(&a.program).map_err(|e| Error::io(&a.program, &e))?;
    let name = a.program.display().to_string();
    let out = with_bar(&a.options, |progress| {
        sim::run_streamed(
            &name,
            &tools,
            &stock,
            machine.as_ref(),
            part.as_ref(),
            &a.options.config(),
            &a.options.check(),
            progress,
            |feed| {
                let mut sink = Feeder {
                    feed,
                    file: &a.program,
                    diagnostics: 0,
                };
                gcode::interpret_reader(std::io::BufReader::new(file), &opts, &mut sink)
                    .map_err(|e| e.in_file(&a.program))?;
                if sink.diagnostics > 20 {
                    eprintln!(
                        "{}: … {} more diagnostics",
                        a.program.display(),
                        sink.diagnostics - 20
                    );
                }
                Ok(())
            },
        )
    })?;
    if let Some(p) = &a.report {
        write_json(p, &out.report)?;
    }
    Ok(verdict(&out))
}
