//! What each strategy's parameters are: key, meaning, unit, limits and default, as the
//! strategy itself reads and checks them. An editor builds its forms from this; the
//! tests in `tests/job_edit.rs` hold every entry against the strategy's own parser.

/// What a parameter's value is measured in, or what kind of value it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unit {
    /// A length or an absolute Z in millimetres.
    Mm,
    /// A feed rate (mm/min).
    MmPerMin,
    /// Spindle speed (rev/min).
    Rpm,
    /// An angle in degrees.
    Degrees,
    /// A time in seconds.
    Seconds,
    /// A whole number.
    Count,
    /// One of these names.
    Choice(&'static [&'static str]),
    /// true or false.
    Bool,
    /// A structured value (list or table) written as TOML, e.g. a region.
    Toml,
}

impl Unit {
    /// The unit's symbol for a field's suffix ("" when it has none).
    pub fn symbol(&self) -> &'static str {
        match self {
            Unit::Mm => "mm",
            Unit::MmPerMin => "mm/min",
            Unit::Rpm => "rpm",
            Unit::Degrees => "°",
            Unit::Seconds => "s",
            _ => "",
        }
    }
}

/// One end of a parameter's range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// No limit on this side.
    Open,
    /// The value may equal the limit.
    Inclusive(f64),
    /// The value must stay strictly beyond the limit.
    Exclusive(f64),
}

impl Limit {
    /// The limit's value, if it has one.
    pub fn value(&self) -> Option<f64> {
        match *self {
            Limit::Open => None,
            Limit::Inclusive(v) | Limit::Exclusive(v) => Some(v),
        }
    }
}

/// What a parameter is when the job does not give it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FieldDefault {
    /// The operation needs it.
    Required,
    /// Unset: the strategy works it out as described.
    Derived(&'static str),
    Number(f64),
    Bool(bool),
    Choice(&'static str),
}

/// One parameter of a strategy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    /// The key in the job file's `[[operation]]` table.
    pub key: &'static str,
    /// What it means.
    pub doc: &'static str,
    pub unit: Unit,
    pub min: Limit,
    pub max: Limit,
    pub default: FieldDefault,
    /// Keys that may not be given together with this one.
    pub conflicts: &'static [&'static str],
    /// A value that suits a small part at the work origin (TOML text), where the limits
    /// and default do not give one.
    pub example: Option<&'static str>,
}

impl Field {
    const fn new(key: &'static str, unit: Unit, doc: &'static str) -> Field {
        Field {
            key,
            doc,
            unit,
            min: Limit::Open,
            max: Limit::Open,
            default: FieldDefault::Derived("not set"),
            conflicts: &[],
            example: None,
        }
    }
    const fn positive(mut self) -> Field {
        self.min = Limit::Exclusive(0.0);
        self
    }
    const fn non_negative(mut self) -> Field {
        self.min = Limit::Inclusive(0.0);
        self
    }
    const fn min(mut self, min: Limit) -> Field {
        self.min = min;
        self
    }
    const fn max(mut self, max: Limit) -> Field {
        self.max = max;
        self
    }
    const fn required(mut self) -> Field {
        self.default = FieldDefault::Required;
        self
    }
    const fn derived(mut self, how: &'static str) -> Field {
        self.default = FieldDefault::Derived(how);
        self
    }
    const fn number(mut self, v: f64) -> Field {
        self.default = FieldDefault::Number(v);
        self
    }
    const fn flag(mut self, v: bool) -> Field {
        self.default = FieldDefault::Bool(v);
        self
    }
    const fn choice(key: &'static str, names: &'static [&'static str], doc: &'static str) -> Field {
        let mut f = Field::new(key, Unit::Choice(names), doc);
        f.default = FieldDefault::Choice(names[0]);
        f
    }
    const fn conflicts(mut self, keys: &'static [&'static str]) -> Field {
        self.conflicts = keys;
        self
    }
    const fn example(mut self, toml: &'static str) -> Field {
        self.example = Some(toml);
        self
    }

    /// True when `v` lies within the field's limits.
    pub fn admits(&self, v: f64) -> bool {
        let above = match self.min {
            Limit::Open => true,
            Limit::Inclusive(m) => v >= m,
            Limit::Exclusive(m) => v > m,
        };
        let below = match self.max {
            Limit::Open => true,
            Limit::Inclusive(m) => v <= m,
            Limit::Exclusive(m) => v < m,
        };
        v.is_finite() && above && below
    }
}

const REGION: &str = "the area, as a table: rectangle = [x0, y0, x1, y1] (with corner_radius), \
circle = [x, y, r] or polygon = [[x, y], …], with islands and island_circles";
const REGION_EXAMPLE: &str = "{ rectangle = [5.0, 5.0, 25.0, 15.0] }";

const LAYER_DOC: &str = "the drawing's layer (or list of layers) to take shapes from";
const COLOR_DOC: &str =
    "the drawing's colour to take shapes of: ACI number, \"#rrggbb\", or a list";
const LAYER: Field = Field::new("layer", Unit::Toml, LAYER_DOC)
    .derived("every layer, when the job has a drawing and no model")
    .conflicts(&["region"])
    .example("\"CUT\"");
const COLOR: Field = Field::new("color", Unit::Toml, COLOR_DOC)
    .derived("every colour")
    .conflicts(&["region"])
    .example("1");

const STEPDOWN: Field = Field::new("stepdown", Unit::Mm, "largest axial step")
    .positive()
    .derived("the tool's step-down");
const STEPOVER: Field = Field::new("stepover", Unit::Mm, "radial step between passes")
    .positive()
    .derived("the tool's step-over");
const CLIMB: Field = Field::new("climb", Unit::Bool, "climb milling").flag(true);
const DEPTH: Field = Field::new("depth", Unit::Mm, "depth below the top")
    .positive()
    .derived("give depth or bottom")
    .conflicts(&["bottom"]);
const BOTTOM: Field = Field::new("bottom", Unit::Mm, "absolute Z of the floor")
    .derived("give depth or bottom")
    .conflicts(&["depth"])
    .example("-4.0");
const TOP: Field = Field::new("top", Unit::Mm, "absolute Z where cutting starts")
    .derived("the stock top")
    .example("-1.0");
const STOCK_TO_LEAVE: Field = Field::new("stock_to_leave", Unit::Mm, "radial stock left on walls")
    .non_negative()
    .number(0.0);
const AXIAL_STOCK: Field = Field::new("axial_stock_to_leave", Unit::Mm, "stock left on floors")
    .non_negative()
    .number(0.0);
const CLEARING_PATTERN: Field = Field::choice(
    "pattern",
    &["contour", "zigzag"],
    "contour-parallel offsets (inside out) or zigzag rows and a finishing contour",
);
const ANGLE: Field =
    Field::new("angle", Unit::Degrees, "direction of zigzag rows from X").number(0.0);
const ENTRY: Field = Field::choice("entry", &["helix", "ramp", "plunge"], "how the tool enters");
const RAMP_ANGLE: Field = Field::new(
    "ramp_angle",
    Unit::Degrees,
    "helix and ramp angle from horizontal",
)
.positive()
.max(Limit::Exclusive(45.0))
.number(3.0);
const HELIX_RADIUS: Field = Field::new("helix_radius", Unit::Mm, "preferred helix radius")
    .positive()
    .derived("0.8 × the tool radius");
const ALLOW_PLUNGE: Field = Field::new(
    "allow_plunge",
    Unit::Bool,
    "plunge straight down where neither helix nor ramp fits",
)
.derived("true for tools that cut at the centre");
const TOLERANCE: Field = Field::new("tolerance", Unit::Mm, "largest deviation from the surface")
    .positive()
    .derived("the job's chordal tolerance");
const SAMPLE: Field = Field::new("sample", Unit::Mm, "spacing of drop-cutter samples")
    .positive()
    .derived("from the step-over and tool radius");

const REST: Field = Field::choice(
    "rest",
    &["none", "previous"],
    "cut the whole area, or only where the stock the operations before left is still thicker than the threshold",
);
const REST_THRESHOLD: Field = Field::new(
    "rest_threshold",
    Unit::Mm,
    "rest material thinner than this (down or across) is left",
)
.positive()
.number(crate::cam::rest::DEFAULT_THRESHOLD);
const REST_RESOLUTION: Field = Field::new(
    "rest_resolution",
    Unit::Mm,
    "cell size of the simulation of the operations before",
)
.positive()
.derived("the smaller of 0.25 mm and a quarter of the tool radius");

const FACE: &[Field] = &[
    Field::new("depth", Unit::Mm, "material to take off the stock top")
        .positive()
        .required(),
    STEPDOWN,
    Field::new(
        "stepover",
        Unit::Mm,
        "radial step between rows or rings (at most the tool diameter)",
    )
    .positive()
    .derived("the tool's step-over"),
    Field::choice(
        "pattern",
        &["zigzag", "spiral"],
        "rows or rectangular rings from the edge in",
    ),
    Field::choice(
        "direction",
        &["auto", "x", "y"],
        "zigzag rows along (auto: the longer side)",
    ),
    Field::new(
        "overhang",
        Unit::Mm,
        "how far the tool centre runs past the stock edge",
    )
    .non_negative()
    .derived("the tool radius + 1 mm"),
    Field::new("climb", Unit::Bool, "climb milling (spiral only)").flag(true),
];

const POCKET: &[Field] = &[
    Field::new("region", Unit::Toml, REGION)
        .derived("the model's pockets at each level")
        .conflicts(&["layer", "color"])
        .example(REGION_EXAMPLE),
    LAYER,
    COLOR,
    DEPTH,
    BOTTOM,
    TOP,
    STEPDOWN,
    STEPOVER,
    CLEARING_PATTERN,
    ANGLE,
    CLIMB,
    STOCK_TO_LEAVE,
    AXIAL_STOCK,
    ENTRY,
    RAMP_ANGLE,
    HELIX_RADIUS,
    ALLOW_PLUNGE,
    Field::new(
        "skip_through_holes",
        Unit::Bool,
        "leave holes through the whole part for drilling",
    )
    .flag(true),
    Field::new(
        "within",
        Unit::Toml,
        "with the model's pockets: clear only their part inside this area",
    )
    .derived("every pocket of the model")
    .conflicts(&["region", "layer", "color"])
    .example(REGION_EXAMPLE),
    REST,
    REST_THRESHOLD,
    REST_RESOLUTION,
];

/// The smallest engagement limit adaptive clearing takes (degrees).
pub const MIN_ENGAGEMENT_DEG: f64 = 5.0;

const MAX_ENGAGEMENT: Field = Field::new(
    "max_engagement_deg",
    Unit::Degrees,
    "largest radial engagement (angle of the cutter's circle in material)",
)
.min(Limit::Inclusive(MIN_ENGAGEMENT_DEG))
.max(Limit::Exclusive(180.0))
.derived("from the step-over")
.conflicts(&["stepover"]);

const ADAPTIVE: &[Field] = &[
    Field::new("region", Unit::Toml, REGION)
        .required()
        .example(REGION_EXAMPLE),
    DEPTH,
    BOTTOM,
    TOP,
    STEPDOWN,
    MAX_ENGAGEMENT,
    Field::new(
        "stepover",
        Unit::Mm,
        "step-over of a straight cut at the engagement limit: R (1 − cos θ)",
    )
    .positive()
    .derived("the tool's step-over, at most its radius")
    .conflicts(&["max_engagement_deg"]),
    CLIMB,
    STOCK_TO_LEAVE,
    AXIAL_STOCK,
    RAMP_ANGLE,
    Field::new(
        "helix_radius",
        Unit::Mm,
        "largest helix radius of the entry",
    )
    .positive()
    .derived("0.8 × the tool radius"),
];

const DRILL: &[Field] = &[
    Field::new("points", Unit::Toml, "hole positions [[x, y], …]")
        .derived("none: holes are found in the model")
        .conflicts(&["layer", "color"])
        .example("[[10.0, 10.0], [20.0, 10.0]]"),
    Field::new(
        "layer",
        Unit::Toml,
        "the drawing's layer (or list) whose circles are drilled",
    )
    .derived("every layer, when the job has a drawing and no model")
    .conflicts(&["points"])
    .example("\"CUT\""),
    Field::new("color", Unit::Toml, COLOR_DOC)
        .derived("every colour")
        .conflicts(&["points"])
        .example("1"),
    Field::new("find", Unit::Bool, "find holes in the model").derived("true without points"),
    Field::new("diameter_min", Unit::Mm, "smallest hole diameter to find")
        .derived("the tool diameter − 0.5 mm")
        .example("5.5"),
    Field::new("diameter_max", Unit::Mm, "largest hole diameter to find")
        .derived("the tool diameter + 0.5 mm")
        .example("6.5"),
    Field::new("depth", Unit::Mm, "depth of given holes below their top")
        .positive()
        .derived("give depth or bottom with points")
        .conflicts(&["bottom"]),
    Field::new(
        "bottom",
        Unit::Mm,
        "absolute Z of the tip at the bottom of given holes",
    )
    .derived("give depth or bottom with points")
    .conflicts(&["depth"])
    .example("-5.0"),
    Field::new("top", Unit::Mm, "absolute Z of the top of given holes")
        .derived("the stock top")
        .example("-1.0"),
    Field::choice(
        "cycle",
        &["simple", "dwell", "peck", "chip_break"],
        "drilling cycle (G81, G82, G83, G73)",
    ),
    Field::new("peck", Unit::Mm, "peck depth")
        .positive()
        .derived("the tool diameter"),
    Field::new("dwell", Unit::Seconds, "dwell at the bottom (dwell cycle)")
        .non_negative()
        .number(0.5),
    Field::new(
        "chip_break_retract",
        Unit::Mm,
        "back-off after each peck (chip_break)",
    )
    .positive()
    .number(0.5),
    Field::new("breakthrough", Unit::Mm, "extra depth below through holes")
        .non_negative()
        .derived("the drill point length + 0.5 mm"),
    Field::choice(
        "return_to",
        &["clearance", "r_plane"],
        "between holes: back to the retract plane (G98) or 1 mm above the hole (G99)",
    ),
];

const PROFILE: &[Field] = &[
    Field::new("region", Unit::Toml, REGION)
        .derived("the model's silhouette")
        .conflicts(&["layer", "color", "slice_z"])
        .example(REGION_EXAMPLE),
    Field::new("layer", Unit::Toml, LAYER_DOC)
        .derived("every layer, when the job has a drawing and no model")
        .conflicts(&["region", "slice_z"])
        .example("\"CUT\""),
    Field::new("color", Unit::Toml, COLOR_DOC)
        .derived("every colour")
        .conflicts(&["region", "slice_z"])
        .example("1"),
    Field::new(
        "slice_z",
        Unit::Mm,
        "follow the model's section just below this Z",
    )
    .derived("the silhouette")
    .example("-5.0"),
    Field::choice("side", &["outside", "inside", "on"], "where the tool runs"),
    Field::new("depth", Unit::Mm, "depth below the top")
        .positive()
        .derived("the model's bottom (outside profile of the model)")
        .conflicts(&["bottom"]),
    Field::new("bottom", Unit::Mm, "absolute Z of the last pass")
        .derived("the model's bottom (outside profile of the model)")
        .conflicts(&["depth"])
        .example("-8.0"),
    TOP,
    STEPDOWN,
    CLIMB,
    Field::new(
        "stock_to_leave",
        Unit::Mm,
        "radial stock left by the roughing passes",
    )
    .non_negative()
    .number(0.0),
    Field::new(
        "finish",
        Unit::Bool,
        "one more full-depth pass on the final wall",
    )
    .flag(false),
    Field::new(
        "lead_radius",
        Unit::Mm,
        "tangent lead-in and lead-out arcs (0: none)",
    )
    .non_negative()
    .derived("the tool radius"),
    Field::new(
        "ramp_angle",
        Unit::Degrees,
        "ramp along the contour, from horizontal",
    )
    .positive()
    .number(3.0),
    Field::new("tabs", Unit::Count, "holding tabs per loop")
        .non_negative()
        .number(0.0),
    Field::new(
        "tab_spacing",
        Unit::Mm,
        "distance between tabs (instead of a count)",
    )
    .positive()
    .derived("none")
    .example("30.0"),
    Field::new("tab_width", Unit::Mm, "material left in each tab")
        .positive()
        .number(4.0),
    Field::new("tab_height", Unit::Mm, "tab height above the bottom")
        .positive()
        .number(1.5),
    Field::new("tab_ramp_angle", Unit::Degrees, "slope of the tab sides")
        .positive()
        .number(30.0),
];

const RASTER: &[Field] = &[
    Field::new("angle", Unit::Degrees, "direction of the lines from X").number(0.0),
    Field::choice(
        "pattern",
        &["zigzag", "one_way"],
        "every other line reversed, or all one way",
    ),
    Field::new(
        "stepover",
        Unit::Mm,
        "distance between lines (at most the tool diameter)",
    )
    .positive()
    .derived("the tool's step-over")
    .conflicts(&["scallop", "scallop_height"]),
    Field::new(
        "scallop",
        Unit::Mm,
        "scallop height that sizes the step-over on a flat floor",
    )
    .positive()
    .derived("none")
    .conflicts(&["stepover", "scallop_height"]),
    Field::new(
        "scallop_height",
        Unit::Mm,
        "constant scallop: lines added where the surface slopes across",
    )
    .positive()
    .derived("none")
    .conflicts(&["stepover", "scallop"]),
    SAMPLE,
    TOLERANCE,
    Field::new(
        "min_segment",
        Unit::Mm,
        "shortest segment when refining a line",
    )
    .positive()
    .derived("sample / 64"),
    Field::new("stock_to_leave", Unit::Mm, "stock left on the surface")
        .non_negative()
        .number(0.0),
    Field::choice(
        "boundary",
        &["model", "silhouette", "stock"],
        "where lines run: the model's bounds, its shadow, or the stock",
    ),
    Field::new(
        "bounds",
        Unit::Toml,
        "a rectangle [xmin, ymin, xmax, ymax] instead",
    )
    .derived("none")
    .example("[0.0, 0.0, 20.0, 15.0]"),
    Field::new("region", Unit::Toml, "a polygon [[x, y], …] instead")
        .derived("none")
        .example("[[0.0, 0.0], [20.0, 0.0], [20.0, 15.0]]"),
    Field::new(
        "min_slope",
        Unit::Degrees,
        "cut only where the surface is at least this steep",
    )
    .non_negative()
    .max(Limit::Inclusive(90.0))
    .number(0.0),
    Field::new(
        "max_slope",
        Unit::Degrees,
        "cut only where the surface is at most this steep",
    )
    .non_negative()
    .max(Limit::Inclusive(90.0))
    .number(90.0),
    Field::new("floor_z", Unit::Mm, "Z where nothing is under the cutter")
        .derived("the model's bottom")
        .example("-11.0"),
];

const WATERLINE: &[Field] = &[
    Field::new("stepdown", Unit::Mm, "distance between levels")
        .positive()
        .derived("the tool's step-down")
        .conflicts(&["scallop"]),
    Field::new(
        "scallop",
        Unit::Mm,
        "scallop height on walls that sizes the levels",
    )
    .positive()
    .derived("none")
    .conflicts(&["stepdown"]),
    Field::new("min_stepdown", Unit::Mm, "smallest level step with scallop")
        .positive()
        .derived("stepdown / 16"),
    Field::new("top_z", Unit::Mm, "highest level")
        .derived("the model's top")
        .example("-2.0"),
    Field::new("bottom_z", Unit::Mm, "lowest level")
        .derived("the model's bottom")
        .example("-8.0"),
    Field::new("sample", Unit::Mm, "grid spacing of the level search")
        .positive()
        .derived("tool radius / 6, at most 0.5 mm"),
    TOLERANCE,
    Field::new("stock_to_leave", Unit::Mm, "stock left on the surface")
        .non_negative()
        .number(0.0),
    Field::choice(
        "direction",
        &["climb", "conventional"],
        "material on the cutter's right (climb) or left",
    ),
];

const STEEP_SHALLOW: &[Field] = &[
    Field::new(
        "steep_angle",
        Unit::Degrees,
        "steeper than this (from horizontal) is cut by waterline",
    )
    .min(Limit::Exclusive(0.0))
    .max(Limit::Exclusive(90.0))
    .number(45.0),
    Field::new("stepdown", Unit::Mm, "distance between waterline levels")
        .positive()
        .derived("the tool's step-down")
        .conflicts(&["scallop_height"]),
    Field::new("stepover", Unit::Mm, "distance between raster lines")
        .positive()
        .derived("the tool's step-over")
        .conflicts(&["scallop_height"]),
    Field::new(
        "scallop_height",
        Unit::Mm,
        "scallop height that spaces levels and lines (constant scallop)",
    )
    .positive()
    .derived("none")
    .conflicts(&["stepdown", "stepover"]),
    Field::new(
        "min_stepdown",
        Unit::Mm,
        "smallest level step with scallop_height",
    )
    .positive()
    .derived("the wall step / 16"),
    Field::new(
        "overlap",
        Unit::Mm,
        "how far each area reaches into the other",
    )
    .non_negative()
    .derived("the step-over plus two samples"),
    Field::new(
        "angle",
        Unit::Degrees,
        "direction of the raster lines from X",
    )
    .number(0.0),
    Field::choice(
        "pattern",
        &["zigzag", "one_way"],
        "every other raster line reversed, or all one way",
    ),
    Field::choice(
        "direction",
        &["climb", "conventional"],
        "waterline: material on the cutter's right (climb) or left",
    ),
    Field::new(
        "sample",
        Unit::Mm,
        "spacing of the slope grid and the samples",
    )
    .positive()
    .derived("tool radius / 6, at most 0.5 mm"),
    TOLERANCE,
    Field::new("stock_to_leave", Unit::Mm, "stock left on the surface")
        .non_negative()
        .number(0.0),
    Field::new(
        "bounds",
        Unit::Toml,
        "a rectangle [xmin, ymin, xmax, ymax] to cut in",
    )
    .derived("the model's bounds")
    .example("[0.0, 0.0, 20.0, 15.0]"),
];

const PENCIL: &[Field] = &[
    Field::new(
        "sample",
        Unit::Mm,
        "spacing of the drop-cutter grid that finds the corners",
    )
    .positive()
    .derived("tool radius / 6, at most 0.5 mm"),
    Field::new(
        "min_angle",
        Unit::Degrees,
        "smallest turn between the two faces of a corner",
    )
    .min(Limit::Exclusive(0.0))
    .max(Limit::Exclusive(180.0))
    .number(10.0),
    Field::new("min_length", Unit::Mm, "shorter passes are dropped")
        .positive()
        .derived("the tool radius"),
    Field::new("stock_to_leave", Unit::Mm, "stock left on the surface")
        .non_negative()
        .number(0.0),
    TOLERANCE,
    Field::new(
        "bounds",
        Unit::Toml,
        "a rectangle [xmin, ymin, xmax, ymax] to look in",
    )
    .derived("the model's bounds")
    .example("[0.0, 0.0, 20.0, 15.0]"),
    REST,
    REST_THRESHOLD,
    REST_RESOLUTION,
];

const ZLEVEL: &[Field] = &[
    STEPDOWN,
    STEPOVER,
    STOCK_TO_LEAVE,
    AXIAL_STOCK,
    Field::new("top", Unit::Mm, "absolute Z where roughing starts")
        .derived("the stock top")
        .example("-1.0"),
    Field::new("bottom", Unit::Mm, "absolute Z of the last level")
        .derived("the model's bottom")
        .example("-6.0"),
    Field::choice(
        "pattern",
        &["contour", "zigzag", "adaptive"],
        "contour-parallel offsets, zigzag rows, or adaptive clearing at a bounded engagement \
         (the default when `max_engagement_deg` is given)",
    ),
    MAX_ENGAGEMENT,
    ANGLE,
    CLIMB,
    ENTRY,
    RAMP_ANGLE,
    HELIX_RADIUS,
    ALLOW_PLUNGE,
    REST,
    REST_THRESHOLD,
    REST_RESOLUTION,
];

const ENGRAVE: &[Field] = &[
    Field::new(
        "layer",
        Unit::Toml,
        "the drawing's layer (or list) to follow",
    )
    .derived("every layer")
    .conflicts(&["path"])
    .example("\"CUT\""),
    Field::new(
        "color",
        Unit::Toml,
        "the drawing's colour (ACI number, \"#rrggbb\", or a list) to follow",
    )
    .derived("every colour")
    .conflicts(&["path"])
    .example("1"),
    Field::new(
        "path",
        Unit::Toml,
        "a polyline [[x, y], …] to follow instead of the drawing",
    )
    .derived("the drawing's shapes")
    .conflicts(&["layer", "color"])
    .example("[[5.0, 5.0], [25.0, 15.0]]"),
    DEPTH,
    BOTTOM,
    TOP,
    Field::new("stepdown", Unit::Mm, "largest axial step")
        .positive()
        .derived("the whole depth in one pass"),
    RAMP_ANGLE,
];

const VCARVE: &[Field] = &[
    Field::new("region", Unit::Toml, REGION)
        .derived("the drawing's closed shapes")
        .conflicts(&["layer", "color"])
        .example(REGION_EXAMPLE),
    LAYER,
    COLOR,
    TOP,
    Field::new(
        "max_depth",
        Unit::Mm,
        "deepest cut; wider parts keep a flat floor",
    )
    .positive()
    .derived("as deep as the V-bit's cone reaches"),
    Field::new("stepdown", Unit::Mm, "largest axial step")
        .positive()
        .derived("the whole depth in one pass"),
    Field::new(
        "sample",
        Unit::Mm,
        "boundary sample spacing of the medial axis",
    )
    .positive()
    .derived("0.1"),
];

/// The keys every operation may have besides `kind`, `name`, `tool` and `enabled`.
pub const COMMON: &[Field] = &[
    Field::new("feed", Unit::MmPerMin, "cutting feed")
        .positive()
        .derived("the tool's feed"),
    Field::new("plunge_feed", Unit::MmPerMin, "plunge and ramp feed")
        .positive()
        .derived("the tool's plunge feed"),
    Field::new("spindle_rpm", Unit::Rpm, "spindle speed")
        .positive()
        .derived("the tool's speed"),
];

/// The parameters of strategy `kind` (empty for a kind swarf does not have).
pub fn fields(kind: &str) -> &'static [Field] {
    match kind {
        "face" => FACE,
        "adaptive" => ADAPTIVE,
        "pocket" => POCKET,
        "drill" => DRILL,
        "engrave" => ENGRAVE,
        "profile" => PROFILE,
        "raster" => RASTER,
        "steep_shallow" => STEEP_SHALLOW,
        "waterline" => WATERLINE,
        "zlevel" => ZLEVEL,
        "pencil" => PENCIL,
        "vcarve" => VCARVE,
        _ => &[],
    }
}

/// The parameter `key` of strategy `kind`.
pub fn field(kind: &str, key: &str) -> Option<&'static Field> {
    fields(kind).iter().find(|f| f.key == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_a_schema_with_unique_keys() {
        for kind in crate::cam::known_kinds() {
            let fs = fields(kind);
            assert!(!fs.is_empty(), "{kind}");
            for (i, f) in fs.iter().enumerate() {
                assert!(
                    fs[i + 1..].iter().all(|g| g.key != f.key),
                    "{kind}.{}",
                    f.key
                );
                for c in f.conflicts {
                    assert!(
                        field(kind, c).is_some(),
                        "{kind}.{} conflicts with {c}",
                        f.key
                    );
                }
            }
        }
    }

    #[test]
    fn limits_admit_what_they_say() {
        assert!(RAMP_ANGLE.admits(3.0));
        assert!(!RAMP_ANGLE.admits(0.0));
        assert!(!RAMP_ANGLE.admits(45.0));
        assert!(STOCK_TO_LEAVE.admits(0.0));
        assert!(!STOCK_TO_LEAVE.admits(-0.1));
    }
}
