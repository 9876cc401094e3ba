//! `swarf info MODEL [--json]`: the mesh's measures and validity report.

use crate::geom::{self, validate};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The model (STL binary or ASCII, OBJ).
    pub model: PathBuf,
    /// The model's units: mm or inch.
    #[arg(long, default_value = "mm")]
    pub units: String,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: InfoArgs) -> crate::Result<i32> {
    let scale = super::units_scale(&a.units)?;
    let spin = super::spinner("loading");
    let mesh = geom::load_mesh(&a.model, scale)?;
    let r = validate::report(&mesh);
    if let Some(s) = spin {
        s.finish_and_clear();
    }
    if a.json {
        let mut v = serde_json::to_value(&r).expect("report serialises");
        v["file"] = serde_json::Value::String(a.model.display().to_string());
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
    } else {
        println!("{}", a.model.display());
        println!("  triangles        {}", r.triangles);
        println!("  vertices         {}", r.vertices);
        println!(
            "  bounds           X {:.4} .. {:.4}  Y {:.4} .. {:.4}  Z {:.4} .. {:.4}",
            r.bbox[0][0], r.bbox[1][0], r.bbox[0][1], r.bbox[1][1], r.bbox[0][2], r.bbox[1][2]
        );
        println!("  volume           {:.4} mm³", r.volume_mm3);
        println!("  area             {:.4} mm²", r.area_mm2);
        println!(
            "  watertight       {}",
            if r.watertight { "yes" } else { "no" }
        );
        println!("  shells           {}", r.shells);
        println!("  Euler χ, genus   {}, {}", r.euler_characteristic, r.genus);
        println!(
            "  edges            {} ({} boundary in {} loops, {} non-manifold, {} flipped)",
            r.edges, r.boundary_edges, r.boundary_loops, r.non_manifold_edges, r.inconsistent_edges
        );
        println!(
            "  degenerate       {}, duplicates {}",
            r.degenerate_triangles, r.duplicate_triangles
        );
        for w in &r.warnings {
            println!("  warning: {w}");
        }
    }
    Ok(0)
}
