//! `swarf slice MODEL --z 5,10,15 [--json]`: per level, the number of outer loops and
//! holes, the area and the perimeter of the section (see `geom::slice` for the rule at
//! flat faces: a level exactly at a face gives the section just below it).

use crate::geom::{self, slice};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `swarf slice`.
#[derive(Args, Debug)]
pub struct SliceArgs {
    /// The model (STL binary or ASCII, OBJ).
    pub model: PathBuf,
    /// Heights to slice at (mm), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub z: Vec<f64>,
    /// The model's units: mm or inch.
    #[arg(long, default_value = "mm")]
    pub units: String,
    /// Close gaps between open chain ends up to this distance (mm).
    #[arg(long, default_value_t = 0.01)]
    pub gap_tolerance: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: SliceArgs) -> crate::Result<i32> {
    let scale = super::units_scale(&a.units)?;
    if let Some(z) = a.z.iter().find(|z| !z.is_finite()) {
        return Err(crate::Error::invalid(format!(
            "--z {z}: heights must be finite numbers"
        )));
    }
    if a.gap_tolerance.is_nan() || a.gap_tolerance < 0.0 {
        return Err(crate::Error::invalid(
            "--gap-tolerance must be zero or more",
        ));
    }
    let mesh = geom::load_mesh(&a.model, scale)?;
    let opts = slice::SliceOptions {
        gap_tolerance: a.gap_tolerance,
        ..Default::default()
    };
    let (progress, bar) = super::progress_bar("slicing");
    let levels = slice::SliceIndex::new(&mesh).slice_many(&a.z, &opts, &progress)?;
    drop(bar);
    if a.json {
        let v: Vec<serde_json::Value> = levels
            .iter()
            .map(|l| {
                serde_json::json!({
                    "z": l.z,
                    "loops": l.region.outers().count(),
                    "holes": l.region.holes().count(),
                    "area": l.region.area(),
                    "perimeter": l.region.perimeter(),
                    "segments": l.segments,
                    "gaps_closed": l.gaps_closed,
                    "max_gap": l.max_gap,
                    "open_chains": l.open_chains,
                })
            })
            .collect();
        let out = serde_json::json!({ "file": a.model.display().to_string(), "levels": v });
        println!("{}", serde_json::to_string_pretty(&out).expect("json"));
    } else {
        println!("{}", a.model.display());
        println!(
            "  {:>10} {:>6} {:>6} {:>18} {:>14}  notes",
            "z", "loops", "holes", "area mm²", "perimeter mm"
        );
        for l in &levels {
            let mut notes = String::new();
            if l.gaps_closed > 0 {
                notes += &format!("{} gaps closed (max {:.3e} mm) ", l.gaps_closed, l.max_gap);
            }
            if l.open_chains > 0 {
                notes += &format!("{} open chains dropped", l.open_chains);
            }
            println!(
                "  {:>10.4} {:>6} {:>6} {:>18.9} {:>14.6}  {}",
                l.z,
                l.region.outers().count(),
                l.region.holes().count(),
                l.region.area(),
                l.region.perimeter(),
                notes
            );
        }
    }
    Ok(0)
}
