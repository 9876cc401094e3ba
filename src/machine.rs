//! Machine definitions (`machines/*.toml`): travel envelope, rates, acceleration, spindle,
//! tool changer, controller kind, serial settings and default post.
//!
//! The shipped machines are compiled into the binary, so `--machine grbl-3018` works from
//! any directory; a path to a TOML file works too.

use crate::error::{from_toml, Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The controller family a machine runs; decides protocol and G-code dialect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    Grbl,
    GrblHal,
    FluidNc,
    LinuxCnc,
    Mach3,
    Fanuc,
    Haas,
    Marlin,
    Smoothieware,
}

/// Per-axis limits of motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisLimits {
    /// Machine coordinates (mm) of the two ends of travel.
    pub min: f64,
    pub max: f64,
    /// Maximum rate (mm/min), used for rapids.
    pub max_rate: f64,
    /// Acceleration (mm/s²).
    pub acceleration: f64,
}

/// Spindle limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpindleLimits {
    pub min_rpm: f64,
    pub max_rpm: f64,
    /// Time to reach speed after M3/M4 (s).
    #[serde(default)]
    pub spin_up_s: f64,
}

/// Tool changer, if any.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolChanger {
    /// Pockets in the magazine.
    pub pockets: u32,
    /// Time of one change (s).
    pub change_time_s: f64,
}

/// Serial link settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialSettings {
    pub baud: u32,
    /// Controller receive buffer (bytes), a default until the controller reports its own.
    pub rx_buffer: usize,
    /// Planner blocks, likewise.
    pub planner_blocks: usize,
    /// Longest line the controller accepts (characters).
    pub max_line_length: usize,
}

/// A machine definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Machine {
    /// Short identifier (file stem), e.g. `grbl-3018`.
    #[serde(default)]
    pub id: String,
    pub name: String,
    pub controller: ControllerKind,
    /// Name of the post used unless another is asked for.
    pub default_post: String,
    /// Where machine zero is, in words ("back right top after homing").
    #[serde(default)]
    pub machine_zero: String,
    pub x: AxisLimits,
    pub y: AxisLimits,
    pub z: AxisLimits,
    /// Maximum cutting feed (mm/min).
    pub max_feed: f64,
    /// Junction deviation (mm) of the controller's cornering model.
    pub junction_deviation: f64,
    pub spindle: SpindleLimits,
    /// Manual tool changes when absent.
    pub tool_changer: Option<ToolChanger>,
    pub serial: Option<SerialSettings>,
}

/// The machines shipped with swarf: (id, file text).
pub const BUILTIN: &[(&str, &str)] = &[
    ("grbl-3018", include_str!("../machines/grbl-3018.toml")),
    (
        "grblhal-router-800",
        include_str!("../machines/grblhal-router-800.toml"),
    ),
    (
        "linuxcnc-knee-mill",
        include_str!("../machines/linuxcnc-knee-mill.toml"),
    ),
    ("fanuc-vmc", include_str!("../machines/fanuc-vmc.toml")),
];

impl Machine {
    /// Parses a machine file; `path` names it in errors.
    pub fn parse(text: &str, id: &str, path: Option<&Path>) -> Result<Machine> {
        let mut m: Machine = toml::from_str(text).map_err(|e| from_toml(e, text, path))?;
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

    /// A shipped machine by id, or a machine file by path.
    pub fn load(name_or_path: &str) -> Result<Machine> {
        if let Some((id, text)) = BUILTIN.iter().find(|(id, _)| *id == name_or_path) {
            return Machine::parse(text, id, Some(Path::new(&format!("machines/{id}.toml"))));
        }
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, &e))?;
            let id = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("machine");
            return Machine::parse(&text, id, Some(path));
        }
        Err(crate::error::not_named("machine", name_or_path, BUILTIN))
    }

    /// Checks that limits are consistent; an error names the setting it is about
    /// ([`Error::at_key`]).
    pub fn validate(&self) -> Result<()> {
        for (axis, a) in [("x", &self.x), ("y", &self.y), ("z", &self.z)] {
            if !(a.min.is_finite() && a.max.is_finite() && a.min < a.max) {
                return Err(Error::invalid(format!(
                    "axis {axis}: min ({}) must be below max ({})",
                    a.min, a.max
                ))
                .at_key(format!("{axis}.max")));
            }
            for (name, v) in [("max_rate", a.max_rate), ("acceleration", a.acceleration)] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::invalid(format!(
                        "axis {axis}: {name} must be a positive number, not {v}"
                    ))
                    .at_key(format!("{axis}.{name}")));
                }
            }
        }
        if !(self.max_feed.is_finite() && self.max_feed > 0.0) {
            return Err(Error::invalid(format!(
                "max_feed must be a positive number, not {}",
                self.max_feed
            ))
            .at_key("max_feed"));
        }
        if !(self.junction_deviation.is_finite() && self.junction_deviation >= 0.0) {
            return Err(Error::invalid(format!(
                "junction_deviation must be a number of 0 or more, not {}",
                self.junction_deviation
            ))
            .at_key("junction_deviation"));
        }
        if !(self.spindle.min_rpm >= 0.0
            && self.spindle.max_rpm.is_finite()
            && self.spindle.max_rpm >= self.spindle.min_rpm)
        {
            return Err(
                Error::invalid("spindle: need 0 <= min_rpm <= max_rpm").at_key("spindle.max_rpm")
            );
        }
        let time = |what: &str, t: f64| {
            if t.is_finite() && t >= 0.0 {
                Ok(())
            } else {
                Err(
                    Error::invalid(format!("{what} is a time of 0 s or more, not {t}"))
                        .at_key(what),
                )
            }
        };
        time("spindle.spin_up_s", self.spindle.spin_up_s)?;
        if let Some(c) = &self.tool_changer {
            time("tool_changer.change_time_s", c.change_time_s)?;
        }
        if let Some(s) = &self.serial {
            for (name, v) in [
                ("baud", s.baud as usize),
                ("rx_buffer", s.rx_buffer),
                ("planner_blocks", s.planner_blocks),
                ("max_line_length", s.max_line_length),
            ] {
                if v == 0 {
                    return Err(Error::invalid(format!("serial: {name} must be above 0"))
                        .at_key(format!("serial.{name}")));
                }
            }
        }
        Ok(())
    }

    /// Travel envelope in machine coordinates: (min corner, max corner).
    pub fn envelope(&self) -> (DVec3, DVec3) {
        (
            DVec3::new(self.x.min, self.y.min, self.z.min),
            DVec3::new(self.x.max, self.y.max, self.z.max),
        )
    }

    /// Per-axis maximum rates (mm/min).
    pub fn max_rates(&self) -> DVec3 {
        DVec3::new(self.x.max_rate, self.y.max_rate, self.z.max_rate)
    }

    /// Per-axis accelerations (mm/s²).
    pub fn accelerations(&self) -> DVec3 {
        DVec3::new(
            self.x.acceleration,
            self.y.acceleration,
            self.z.acceleration,
        )
    }

    /// The slowest axis's rapid rate, a safe figure for naive time estimates.
    pub fn rapid_rate(&self) -> f64 {
        self.x.max_rate.min(self.y.max_rate).min(self.z.max_rate)
    }

    /// True when the machine changes tools by itself.
    pub fn has_tool_changer(&self) -> bool {
        self.tool_changer.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_machine_loads() {
        for (id, _) in BUILTIN {
            let m = Machine::load(id).unwrap();
            assert_eq!(&m.id, id);
        }
    }
}
