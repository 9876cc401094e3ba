//! `swarf plan MODEL|DRAWING --machine M --tools LIB [--material NAME] -o job.toml`: find
//! the part's machining features and write an editable job that cuts them, each
//! operation with a comment saying why it was chosen.

use crate::plan::features::{hole_groups, Features, SurfaceKind};
use crate::plan::{plan, PlanOptions};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf plan`.
#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The part: a model (STL, OBJ) or a drawing (DXF, SVG).
    pub source: PathBuf,
    /// Machine id (see machines/) or machine TOML file.
    #[arg(long)]
    pub machine: String,
    /// The tool library to choose tools from.
    #[arg(long)]
    pub tools: PathBuf,
    /// The workpiece material (shipped name or TOML file): feeds and speeds are computed
    /// for it.
    #[arg(long)]
    pub material: Option<String>,
    /// Where to write the job.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Stock around the part: x,y,z-above-the-top (mm); default 2,2,1 around a model,
    /// 2,2,0 around a drawing.
    #[arg(long, value_parser = super::check::parse_xyz, allow_hyphen_values = true)]
    pub margin: Option<glam::DVec3>,
    /// Stock the roughing passes leave for finishing (mm).
    #[arg(long, default_value_t = 0.2)]
    pub stock_to_leave: f64,
    /// Holding tabs on the outline.
    #[arg(long, default_value_t = 4)]
    pub tabs: u32,
    /// A drawing's plate thickness (mm).
    #[arg(long)]
    pub thickness: Option<f64>,
    /// How deep a drawing's inner shapes are pocketed (mm); without it they are cut
    /// through.
    #[arg(long)]
    pub pocket_depth: Option<f64>,
}

/// Runs `swarf plan`.
pub fn run(a: PlanArgs) -> crate::Result<super::ExitCode> {
    let opts = PlanOptions {
        machine: a.machine,
        tools: a.tools.to_string_lossy().into_owned(),
        material: a.material,
        margin: a.margin.map(|m| m.to_array()),
        stock_to_leave: a.stock_to_leave,
        tabs: a.tabs,
        thickness: a.thickness,
        pocket_depth: a.pocket_depth,
    };
    let p = plan(&a.source, &a.output, &opts)?;
    println!("features of {} (work coordinates, mm):", a.source.display());
    print_features(&p.features);
    p.spec.save(&a.output)?;
    println!(
        "planned {} operations into {}:",
        p.spec.operation.len(),
        a.output.display()
    );
    for (i, o) in p.spec.operation.iter().enumerate() {
        println!(
            "  {}. {} ({}, T{}): {}",
            i + 1,
            o.display_name(i),
            o.kind,
            o.tool,
            o.comment.as_deref().unwrap_or("")
        );
    }
    if !p.notes.is_empty() {
        println!("notes:");
        for n in &p.notes {
            println!("  {n}");
        }
    }
    println!(
        "check it by simulation: swarf run {} --sim",
        a.output.display()
    );
    Ok(0)
}

fn print_features(f: &Features) {
    if let Some(t) = &f.top {
        println!("  top face at Z {:.3} ({:.0} mm²)", t.z, t.area);
    }
    if let Some(o) = &f.outline {
        let b = o.region.bounds();
        println!(
            "  outline {:.3} × {:.3}, Z {:.3} to {:.3}",
            b.max.x - b.min.x,
            b.max.y - b.min.y,
            o.top,
            o.bottom
        );
    }
    for (i, p) in f.pockets.iter().enumerate() {
        let b = p.region.bounds();
        println!(
            "  pocket {} {:.1} × {:.1}: Z {:.3} to floor {:.3}, corners R{:.3}, narrowest {:.3}, {} island(s){}{}",
            i + 1,
            b.max.x - b.min.x,
            b.max.y - b.min.y,
            p.top,
            p.floor,
            p.corner_radius,
            p.min_width,
            p.islands.len(),
            match p.parent {
                Some(k) => format!(", in the floor of pocket {}", k + 1),
                None => String::new(),
            },
            match p.draft_deg > 0.05 {
                true => format!(", walls drafted {:.1}°", p.draft_deg),
                false => String::new(),
            }
        );
    }
    for g in hole_groups(&f.holes, 0.02) {
        let h = g[0];
        println!(
            "  {} hole(s) D{:.3} {}, Z {:.3} to {:.3}",
            g.len(),
            h.diameter,
            if h.through { "through" } else { "blind" },
            h.top,
            h.bottom
        );
    }
    for s in &f.slots {
        println!(
            "  {} slot {:.3} wide, ({:.3}, {:.3}) to ({:.3}, {:.3}), floor Z {:.3}",
            if s.open { "open" } else { "closed" },
            s.width,
            s.start.x,
            s.start.y,
            s.end.x,
            s.end.y,
            s.floor
        );
    }
    for s in &f.steps {
        let b = s.region.bounds();
        println!(
            "  step {:.1} × {:.1}, Z {:.3} to floor {:.3}",
            b.max.x - b.min.x,
            b.max.y - b.min.y,
            s.top,
            s.floor
        );
    }
    for s in &f.surfaces {
        println!(
            "  {} Z {:.3} to {:.3}{}",
            match s.kind {
                SurfaceKind::Fillet => "fillet",
                SurfaceKind::Chamfer => "slope",
                SurfaceKind::Freeform => "3D surface",
            },
            s.z_min,
            s.z_max,
            s.radius.map(|r| format!(", R{r:.3}")).unwrap_or_default()
        );
    }
}
