//! The material library: `materials/*.toml`, compiled into the binary and loadable by
//! path. A material gives cutting speeds by tool material, chip loads by tool diameter,
//! drill feeds per revolution by drill diameter, the plunge fraction and the most flutes
//! that still clear their chips.

use crate::error::{from_toml, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The materials shipped with swarf: (id, file text).
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "aluminium-6061",
        include_str!("../../materials/aluminium-6061.toml"),
    ),
    (
        "mild-steel",
        include_str!("../../materials/mild-steel.toml"),
    ),
    (
        "stainless-304",
        include_str!("../../materials/stainless-304.toml"),
    ),
    ("brass-360", include_str!("../../materials/brass-360.toml")),
    ("acrylic", include_str!("../../materials/acrylic.toml")),
    ("hdpe", include_str!("../../materials/hdpe.toml")),
    ("pom", include_str!("../../materials/pom.toml")),
    ("mdf", include_str!("../../materials/mdf.toml")),
    ("hardwood", include_str!("../../materials/hardwood.toml")),
    ("softwood", include_str!("../../materials/softwood.toml")),
    ("plywood", include_str!("../../materials/plywood.toml")),
];

/// Cutting speeds (m/min) by the material the tool is made of.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceSpeeds {
    pub carbide: f64,
    pub hss: f64,
}

/// A workpiece material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Short identifier (file stem), e.g. `aluminium-6061`.
    #[serde(default)]
    pub id: String,
    pub name: String,
    /// Other names the material is found by (case-insensitive).
    #[serde(default)]
    pub aliases: Vec<String>,
    pub surface_speed: SurfaceSpeeds,
    /// (tool diameter mm, chip load per tooth mm) for a full-width cut, diameters rising.
    pub chip_load: Vec<[f64; 2]>,
    /// (drill diameter mm, feed per revolution mm), diameters rising.
    pub drill_feed_per_rev: Vec<[f64; 2]>,
    /// Plunge and ramp feed as a fraction of the cutting feed.
    pub plunge_factor: f64,
    /// Most flutes that still clear their chips in this material.
    pub max_flutes: u32,
}

impl Material {
    /// Parses a material file; `path` names it in errors.
    pub fn parse(text: &str, id: &str, path: Option<&Path>) -> Result<Material> {
        let mut m: Material = toml::from_str(text).map_err(|e| from_toml(e, text, path))?;
        if m.id.is_empty() {
            m.id = id.to_string();
        }
        m.validate().map_err(|e| {
            let e = e.locate_key(text);
            match path {
                Some(p) => e.in_file(p),
                None => e,
            }
        })?;
        Ok(m)
    }

    /// A shipped material by id or alias (any case), or a material file by path.
    pub fn load(name_or_path: &str) -> Result<Material> {
        let wanted = name_or_path.trim().to_ascii_lowercase();
        for (id, text) in BUILTIN {
            let m = Material::parse(text, id, Some(Path::new(&format!("materials/{id}.toml"))))?;
            if m.id == wanted || m.aliases.iter().any(|a| a.to_ascii_lowercase() == wanted) {
                return Ok(m);
            }
        }
        let path = Path::new(name_or_path);
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
            let id = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("material");
            return Material::parse(&text, id, Some(path));
        }
        Err(crate::error::not_named("material", name_or_path, BUILTIN))
    }

    /// Checks that every figure is positive and every table rises in diameter.
    pub fn validate(&self) -> Result<()> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(
                    Error::invalid(format!("`{name}` must be positive, not {v}"))
                        .at_key(name.split(' ').next().unwrap_or(name)),
                )
            }
        };
        positive("surface_speed.carbide", self.surface_speed.carbide)?;
        positive("surface_speed.hss", self.surface_speed.hss)?;
        positive("plunge_factor", self.plunge_factor)?;
        if self.plunge_factor > 1.0 {
            return Err(Error::invalid(format!(
                "`plunge_factor` is a fraction of the feed (at most 1), not {}",
                self.plunge_factor
            ))
            .at_key("plunge_factor"));
        }
        if self.max_flutes == 0 {
            return Err(Error::invalid("`max_flutes` must be at least 1").at_key("max_flutes"));
        }
        for (name, table) in [
            ("chip_load", &self.chip_load),
            ("drill_feed_per_rev", &self.drill_feed_per_rev),
        ] {
            if table.is_empty() {
                return Err(Error::invalid(format!("`{name}` needs at least one point"))
                    .at_key(name.to_string()));
            }
            for (i, [d, v]) in table.iter().enumerate() {
                positive(&format!("{name}[{i}] diameter"), *d)?;
                positive(&format!("{name}[{i}] value"), *v)?;
                if i > 0 && *d <= table[i - 1][0] {
                    return Err(Error::invalid(format!(
                        "`{name}`: diameters must rise, but {d} follows {}",
                        table[i - 1][0]
                    ))
                    .at_key(format!("{name}[{i}]")));
                }
            }
        }
        Ok(())
    }

    /// Chip load per tooth (mm) for a full-width cut with a tool of `diameter` (mm).
    pub fn chip_load_at(&self, diameter: f64) -> f64 {
        interpolate(&self.chip_load, diameter)
    }

    /// Drill feed per revolution (mm) for a drill of `diameter` (mm).
    pub fn drill_feed_per_rev_at(&self, diameter: f64) -> f64 {
        interpolate(&self.drill_feed_per_rev, diameter)
    }
}

/// Linear interpolation in a table of (x, y) points with rising x, held at the ends.
fn interpolate(table: &[[f64; 2]], x: f64) -> f64 {
    let first = table[0];
    let last = table[table.len() - 1];
    if x <= first[0] {
        return first[1];
    }
    if x >= last[0] {
        return last[1];
    }
    let i = table.partition_point(|p| p[0] <= x);
    let [x0, y0] = table[i - 1];
    let [x1, y1] = table[i];
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Every shipped material, in the order of [`BUILTIN`].
pub fn builtin() -> Vec<Material> {
    BUILTIN
        .iter()
        .map(|(id, text)| Material::parse(text, id, None).expect("shipped material parses"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_material_loads_by_id_and_alias() {
        for m in builtin() {
            assert_eq!(Material::load(&m.id).unwrap().id, m.id);
            for a in &m.aliases {
                let by_alias = Material::load(&a.to_ascii_uppercase()).unwrap();
                assert_eq!(by_alias.id, m.id, "alias {a}");
            }
        }
    }

    #[test]
    fn no_alias_names_two_materials() {
        let all = builtin();
        let mut names: Vec<String> = all
            .iter()
            .flat_map(|m| std::iter::once(m.id.clone()).chain(m.aliases.iter().cloned()))
            .map(|n| n.to_ascii_lowercase())
            .collect();
        let n = names.len();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n);
    }

    #[test]
    fn chip_load_interpolates_between_points_and_holds_at_the_ends() {
        let m = Material::load("aluminium-6061").unwrap();
        assert_eq!(m.chip_load_at(6.0), 0.05);
        // Halfway between 6 mm (0.05) and 10 mm (0.075).
        assert!((m.chip_load_at(8.0) - 0.0625).abs() < 1e-12);
        assert_eq!(m.chip_load_at(0.2), 0.008);
        assert_eq!(m.chip_load_at(50.0), 0.12);
    }

    #[test]
    fn a_bad_material_file_names_its_key() {
        let text = "name = \"x\"\nsurface_speed = { carbide = 100.0, hss = 30.0 }\n\
                    chip_load = [[6.0, 0.05], [3.0, 0.02]]\n\
                    drill_feed_per_rev = [[6.0, 0.1]]\nplunge_factor = 0.3\nmax_flutes = 2\n";
        let e = Material::parse(text, "x", None).unwrap_err().to_string();
        assert!(e.contains("chip_load") && e.contains("rise"), "{e}");
        let e = Material::parse("name = 3", "x", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("name"), "{e}");
        let e = Material::load("unobtainium").unwrap_err().to_string();
        assert!(e.contains("unobtainium"), "{e}");
    }
}
