//! `swarf info MODEL|DRAWING [--json]`: the mesh's measures and validity report, or a
//! drawing's (DXF, SVG) units, bounds and shapes per layer.

use crate::geom::{self, validate};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The model (STL binary or ASCII, OBJ) or drawing (DXF, SVG).
    pub model: PathBuf,
    /// The model's units (and a unitless DXF's): mm or inch.
    #[arg(long, default_value = "mm")]
    pub units: String,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn drawing_info(a: &InfoArgs, scale: f64) -> crate::Result<i32> {
    let opts = geom::drawing::LoadOptions {
        unitless_scale: scale,
        ..Default::default()
    };
    let d = geom::drawing::load(&a.model, &opts)?;
    let r = d.report(opts.tolerance);
    if a.json {
        let mut v = serde_json::to_value(&r).expect("report serialises");
        v["file"] = serde_json::Value::String(a.model.display().to_string());
        println!("{}", serde_json::to_string_pretty(&v).expect("json"));
        return Ok(0);
    }
    println!("{}", a.model.display());
    println!("  units            {}", r.units);
    println!(
        "  bounds           X {:.4} .. {:.4}  Y {:.4} .. {:.4}",
        r.bounds[0][0], r.bounds[1][0], r.bounds[0][1], r.bounds[1][1]
    );
    for l in &r.layers {
        println!(
            "  layer {:<10} {} closed ({} circles), {} open, length {:.3} mm, area {:.3} mm²",
            l.layer, l.closed, l.circles, l.open, l.length_mm, l.area_mm2
        );
    }
    for w in &r.warnings {
        println!("  warning: {w}");
    }
    Ok(0)
}

pub fn run(a: InfoArgs) -> crate::Result<i32> {
    let scale = super::units_scale(&a.units)?;
    if geom::drawing::is_drawing(&a.model) {
        return drawing_info(&a, scale);
    }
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
