//! The editable job: the spec saves and reloads to the same spec and the same toolpath,
//! disabled operations are skipped and said so, a cached run re-runs only what an edit
//! affects and equals a whole run, and the strategy schemas agree with the strategies.

use std::path::{Path, PathBuf};
use swarf::cam::schema::{self, FieldDefault, Limit, Unit};
use swarf::geom::DVec3;
use swarf::job::{Job, JobSpec, OperationCache, OperationSpec};
use swarf::progress::Progress;
use swarf::tool::ToolSpec;

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-job-edit-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

/// Saves `spec` (made for `from`) as `to` and loads it back.
fn save_and_load(spec: &JobSpec, from: &Path, to: &Path) -> (JobSpec, Job) {
    let rebased = spec.rebased(from, to);
    rebased.save(to).unwrap();
    let text = std::fs::read_to_string(to).unwrap();
    let again = JobSpec::parse(&text, to).unwrap();
    assert_eq!(again, rebased, "the saved text:\n{text}");
    (again, Job::load(to).unwrap())
}

#[test]
fn example_jobs_save_and_reload_to_the_same_spec() {
    for name in ["pocket_block.toml", "hemisphere_finish.toml"] {
        let path = examples().join(name);
        let text = std::fs::read_to_string(&path).unwrap();
        let spec = JobSpec::parse(&text, &path).unwrap();
        let again = JobSpec::parse(&spec.to_toml().unwrap(), &path).unwrap();
        assert_eq!(again, spec, "{name}");
        // The same job, operation for operation.
        let (a, b) = (
            Job::load(&path).unwrap(),
            Job::from_spec(&again, &path).unwrap(),
        );
        assert_eq!(a.operations.len(), b.operations.len());
        for (x, y) in a.operations.iter().zip(&b.operations) {
            assert_eq!((&x.kind, &x.name, &x.params), (&y.kind, &y.name, &y.params));
        }
        assert_eq!(a.stock.bounds(), b.stock.bounds());
        assert_eq!(a.tools, b.tools);
    }
}

#[test]
fn pocket_block_saved_elsewhere_gives_the_same_toolpath() {
    let path = examples().join("pocket_block.toml");
    let job = Job::load(&path).unwrap();
    let before = job.run(&Progress::none()).unwrap();
    let out = tmp_dir("elsewhere").join("saved.toml");
    let (spec, again) = save_and_load(&job.spec, &path, &out);
    // The model and the tool library are named from the new folder.
    assert!(Path::new(spec.model.as_deref().unwrap()).is_absolute());
    let after = again.run(&Progress::none()).unwrap();
    assert_eq!(before.toolpath.sections, after.toolpath.sections);
    assert!(before.toolpath.len() > 100, "{}", before.toolpath.len());
}

/// A 30 × 20 × 10 box part with a 2 mm margin, and two tools.
fn box_job(dir: &Path) -> (JobSpec, PathBuf) {
    let m = swarf::geom::mesh::box_mesh(DVec3::ZERO, DVec3::new(30.0, 20.0, 10.0));
    let mut bytes = Vec::new();
    swarf::geom::stl::write_binary(&m, &mut bytes).unwrap();
    std::fs::write(dir.join("box.stl"), bytes).unwrap();
    let text = r#"
model = "box.stl"
machine = "grbl-3018"
[stock]
margin = [2, 2, 1]
[tolerances]
chordal = 0.02
[[tool]]
number = 1
kind = "bull"
diameter = 6
corner_radius = 1
stepover = 2.0
stepdown = 2.0
[[tool]]
number = 2
kind = "flat"
diameter = 4
"#;
    let path = dir.join("job.toml");
    std::fs::write(&path, text).unwrap();
    (JobSpec::parse(text, &path).unwrap(), path)
}

fn op(kind: &str, tool: u32, params: &str) -> OperationSpec {
    let mut o = OperationSpec::new(kind, tool);
    o.params = toml::from_str(params).unwrap();
    o
}

#[test]
fn generated_jobs_save_and_reload_to_the_same_toolpath() {
    let dir = tmp_dir("generated");
    let (base, path) = box_job(&dir);
    // A small deterministic generator: operations, their order, tools, parameters,
    // enabled flags and names vary from case to case.
    let mut seed = 0x2545_f491_u64;
    let mut next = move |n: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed % n
    };
    for case in 0..6 {
        let mut spec = base.clone();
        spec.heights.clearance = 5.0 + next(10) as f64;
        spec.origin.z = ["top", "bottom", "center"][next(3) as usize].into();
        for k in 0..1 + next(3) {
            let tool = 1 + next(2) as u32;
            let mut o = match next(3) {
                0 => op(
                    "face",
                    tool,
                    &format!("depth = {}\nstepover = {}", 0.5 + next(3) as f64 * 0.25, 1.0 + next(3) as f64 * 0.5),
                ),
                1 => op(
                    "pocket",
                    tool,
                    &format!(
                        "region = {{ rectangle = [8.0, 6.0, 26.0, 18.0] }}\ndepth = {}\npattern = \"{}\"",
                        1 + next(3),
                        ["contour", "zigzag"][next(2) as usize]
                    ),
                ),
                _ => op(
                    "profile",
                    tool,
                    &format!("depth = {}.5\nside = \"outside\"\ntabs = {}", 1 + next(3), next(3)),
                ),
            };
            o.enabled = next(4) != 0;
            if next(2) == 0 {
                o.name = Some(format!("op {case}.{k}"));
            }
            if next(2) == 0 {
                o.feed = Some(500.0 + next(5) as f64 * 100.0);
            }
            spec.operation.push(o);
        }
        let job = Job::from_spec(&spec, &path).unwrap();
        let before = job.run(&Progress::none()).unwrap();
        let sub = dir.join(format!("case-{case}"));
        std::fs::create_dir_all(&sub).unwrap();
        let (_, again) = save_and_load(&spec, &path, &sub.join("job.toml"));
        let after = again.run(&Progress::none()).unwrap();
        assert_eq!(
            before.toolpath.sections, after.toolpath.sections,
            "case {case}"
        );
        assert_eq!(before.reports, after.reports, "case {case}");
    }
}

#[test]
fn a_disabled_operation_is_skipped_and_said_so() {
    let dir = tmp_dir("disabled");
    let (mut spec, path) = box_job(&dir);
    spec.operation.push(op("face", 1, "depth = 0.5"));
    spec.operation.push(op("profile", 2, "depth = 3.0"));
    let all = Job::from_spec(&spec, &path)
        .unwrap()
        .run(&Progress::none())
        .unwrap();
    spec.operation[0].enabled = false;
    // Written as `enabled = false` and read back so.
    let text = spec.to_toml().unwrap();
    assert!(text.contains("enabled = false"), "{text}");
    let job = Job::parse(&text, &path).unwrap();
    assert!(!job.operations[0].enabled);
    let out = job.run(&Progress::none()).unwrap();
    assert_eq!(out.toolpath.sections.len(), 1);
    assert_eq!(out.toolpath.sections[0].name, "profile 2");
    assert_eq!(out.reports.len(), 2);
    assert!(
        out.reports[0].warnings[0].contains("disabled"),
        "{:?}",
        out.reports[0]
    );
    // The profile's own moves are those of the whole run; the tool change now comes first.
    let strip = |s: &swarf::toolpath::Section| {
        s.moves
            .iter()
            .filter(|m| !matches!(m, swarf::toolpath::Move::Comment(_)))
            .filter(|m| {
                matches!(
                    m,
                    swarf::toolpath::Move::Linear { .. } | swarf::toolpath::Move::Arc { .. }
                )
            })
            .cloned()
            .collect::<Vec<_>>()
    };
    assert_eq!(
        strip(&out.toolpath.sections[0]),
        strip(&all.toolpath.sections[1])
    );
    assert!(out.toolpath.len() < all.toolpath.len());
}

#[test]
fn cached_runs_rerun_only_what_an_edit_affects_and_equal_a_whole_run() {
    let dir = tmp_dir("cached");
    let (mut spec, path) = box_job(&dir);
    spec.operation.push(op("face", 1, "depth = 0.5"));
    spec.operation.push(op(
        "pocket",
        1,
        "region = { rectangle = [8.0, 6.0, 26.0, 18.0] }\ndepth = 2",
    ));
    spec.operation.push(op("profile", 2, "depth = 3.0"));
    let mut cache = OperationCache::default();
    let check = |spec: &JobSpec, cache: &mut OperationCache| {
        let job = Job::from_spec(spec, &path).unwrap();
        let cached = job.run_cached(cache, &Progress::none()).unwrap();
        let whole = job.run(&Progress::none()).unwrap();
        assert_eq!(cached.toolpath, whole.toolpath);
        assert_eq!(cached.reports, whole.reports);
        cache.last_run.clone()
    };
    assert_eq!(check(&spec, &mut cache), [0, 1, 2]);
    assert_eq!(
        check(&spec, &mut cache),
        [] as [usize; 0],
        "nothing changed"
    );
    // An operation's own parameter: that operation.
    spec.operation[1]
        .params
        .insert("stepover".into(), 1.5.into());
    assert_eq!(check(&spec, &mut cache), [1]);
    // A renamed operation reuses its result.
    spec.operation[1].name = Some("the pocket".into());
    assert_eq!(check(&spec, &mut cache), [] as [usize; 0]);
    // A tool: the operations using it.
    spec.tool[0].feed = Some(700.0);
    assert_eq!(check(&spec, &mut cache), [0, 1]);
    // Moving operations: nothing to recompute, the program is re-assembled.
    spec.operation.swap(0, 2);
    assert_eq!(check(&spec, &mut cache), [] as [usize; 0]);
    // Heights, stock, tolerances: all.
    spec.heights.clearance = 12.0;
    assert_eq!(check(&spec, &mut cache), [0, 1, 2]);
    spec.stock.as_mut().unwrap().margin = Some([3.0, 2.0, 1.0]);
    assert_eq!(check(&spec, &mut cache), [0, 1, 2]);
    // The machine is not read by the strategies.
    spec.machine = "grblhal-router-800".into();
    assert_eq!(check(&spec, &mut cache), [] as [usize; 0]);
    assert_eq!(cache.len(), 3);
}

#[test]
fn a_cancelled_cached_run_keeps_what_it_finished() {
    let dir = tmp_dir("cancel");
    let (mut spec, path) = box_job(&dir);
    spec.operation.push(op("face", 1, "depth = 0.5"));
    let job = Job::from_spec(&spec, &path).unwrap();
    let p = Progress::none();
    p.cancel();
    let mut cache = OperationCache::default();
    let e = job.run_cached(&mut cache, &p).unwrap_err();
    assert_eq!(e.kind, swarf::error::ErrorKind::Cancelled);
    assert!(cache.is_empty());
}

#[test]
fn errors_of_a_spec_name_the_job_file() {
    let dir = tmp_dir("spec-errors");
    let (mut spec, path) = box_job(&dir);
    spec.operation.push(op("face", 9, "depth = 0.5"));
    let e = Job::from_spec(&spec, &path).unwrap_err();
    assert!(e.to_string().contains("tool 9 is not defined"), "{e}");
    assert_eq!(e.location.file.as_deref(), Some(path.as_path()));
    // From text, the line of the operation.
    let text = spec.to_toml().unwrap();
    let e = Job::parse(&text, &path).unwrap_err();
    let line = text.lines().position(|l| l == "[[operation]]").unwrap() + 1;
    assert_eq!(e.location.line, Some(line), "{e}\n{text}");
}

// ------------------------------------------------------------------ schemas

/// The base parameters each kind needs to run on the box job (tool 1, a bull nose; tool 3,
/// a V-bit, for `vcarve`).
fn base_params(kind: &str) -> &'static str {
    match kind {
        "face" => "depth = 0.5",
        "pocket" | "adaptive" => "region = { rectangle = [8.0, 6.0, 26.0, 18.0] }\ndepth = 2.0",
        "drill" => "points = [[10.0, 10.0]]\ndepth = 3.0",
        "profile" => "depth = 2.0",
        "raster" => "stepover = 2.0\nbounds = [0.0, 0.0, 34.0, 24.0]",
        "waterline" => "stepdown = 3.0",
        "steep_shallow" => "stepdown = 3.0\nstepover = 2.0",
        "zlevel" => "stepdown = 3.0",
        "pencil" => "",
        "engrave" => "path = [[5.0, 5.0], [25.0, 15.0]]\ndepth = 1.0",
        "vcarve" => "region = { rectangle = [8.0, 6.0, 26.0, 18.0] }",
        _ => panic!("no base for {kind}"),
    }
}

struct Runner {
    job: Job,
}

impl Runner {
    fn new() -> Self {
        let dir = tmp_dir("schema");
        let (mut spec, path) = box_job(&dir);
        spec.operation.push(OperationSpec::new("face", 1));
        let mut vbit = ToolSpec::new(3, "vbit", 6.0);
        vbit.angle = Some(90.0);
        spec.tool.push(vbit);
        // A drawing for the keys that pick geometry from one (`layer`, `color`): on layer
        // CUT in colour 1, a 20 × 10 outline with a D6 circle inside it.
        let mut dxf = String::from("0\nSECTION\n2\nENTITIES\n");
        dxf += "0\nLWPOLYLINE\n8\nCUT\n62\n1\n90\n4\n70\n1\n10\n5\n20\n5\n10\n25\n20\n5\n10\n25\n20\n15\n10\n5\n20\n15\n";
        dxf += "0\nCIRCLE\n8\nCUT\n62\n1\n10\n15\n20\n10\n30\n0\n40\n3\n";
        dxf += "0\nENDSEC\n0\nEOF\n";
        std::fs::write(dir.join("box.dxf"), dxf).unwrap();
        spec.drawing = Some("box.dxf".into());
        Runner {
            job: Job::from_spec(&spec, &path).unwrap(),
        }
    }

    /// Runs `kind` with `base` plus `key = value` (conflicting keys taken out).
    fn run(&mut self, kind: &str, key: &str, value: toml::Value) -> swarf::Result<()> {
        let mut params: toml::Table = toml::from_str(base_params(kind)).unwrap();
        if let Some(f) = schema::field(kind, key) {
            for c in f.conflicts {
                params.remove(*c);
            }
        }
        params.insert(key.into(), value);
        let op = &mut self.job.operations[0];
        op.tool = if kind == "vcarve" { 3 } else { 1 };
        op.kind = kind.into();
        op.params = params;
        self.job.run_operation(0, &Progress::none()).map(|_| ())
    }
}

fn number(v: f64, unit: Unit) -> toml::Value {
    if unit == Unit::Count {
        toml::Value::Integer(v as i64)
    } else {
        toml::Value::Float(v)
    }
}

/// A value the schema says is valid for `f`.
fn valid_value(f: &schema::Field) -> Vec<toml::Value> {
    if let Some(e) = f.example {
        let t: toml::Table = toml::from_str(&format!("v = {e}")).unwrap();
        return vec![t["v"].clone()];
    }
    match (f.unit, f.default) {
        (Unit::Bool, _) => vec![true.into(), false.into()],
        (Unit::Choice(names), _) => names.iter().map(|n| toml::Value::from(*n)).collect(),
        (u, FieldDefault::Number(v)) => vec![number(v, u)],
        (u, _) => vec![number(f.min.value().unwrap_or(0.0) + 1.0, u)],
    }
}

#[test]
fn schemas_agree_with_the_strategies() {
    let mut r = Runner::new();
    for kind in swarf::cam::known_kinds() {
        r.run(kind, "no_such_key", 1.0.into())
            .expect_err("a key not in the schema is refused");
        for f in schema::fields(kind) {
            for v in valid_value(f) {
                if let Err(e) = r.run(kind, f.key, v.clone()) {
                    panic!("{kind}.{} = {v} is refused: {e}", f.key);
                }
            }
            let limits = [(f.min, -1.0), (f.max, 1.0)];
            for (limit, outward) in limits {
                let (refused, accepted) = match limit {
                    Limit::Open => continue,
                    Limit::Exclusive(m) => (m, None),
                    Limit::Inclusive(m) if f.unit == Unit::Count => (m + outward, Some(m)),
                    Limit::Inclusive(m) => (m + outward * 0.5, Some(m)),
                };
                assert!(
                    r.run(kind, f.key, number(refused, f.unit)).is_err(),
                    "{kind}.{} = {refused} is outside the schema's limits but accepted",
                    f.key
                );
                if let Some(m) = accepted {
                    if let Err(e) = r.run(kind, f.key, number(m, f.unit)) {
                        panic!(
                            "{kind}.{} = {m} is on the schema's limit but refused: {e}",
                            f.key
                        );
                    }
                }
            }
            if let Unit::Choice(_) = f.unit {
                assert!(
                    r.run(kind, f.key, "no_such_choice".into()).is_err(),
                    "{kind}.{}",
                    f.key
                );
            }
        }
    }
}

#[test]
fn common_keys_have_schema_entries_and_are_checked() {
    let dir = tmp_dir("common");
    let (_, path) = box_job(&dir);
    for f in schema::COMMON {
        let text = format!(
            "machine = \"grbl-3018\"\n[stock]\nmin = [0, 0, 0]\nmax = [10, 10, 10]\n[[tool]]\nnumber = 1\nkind = \"flat\"\ndiameter = 3\n[[operation]]\nkind = \"face\"\ntool = 1\ndepth = 1\n{} = 0\n",
            f.key
        );
        let e = Job::parse(&text, &path).unwrap_err();
        assert!(e.to_string().contains(f.key), "{e}");
        assert_eq!(f.min, Limit::Exclusive(0.0));
    }
    // A tool spec writes only what it says.
    let t = ToolSpec::new(3, "ball", 3.0);
    let text = toml::to_string(&t).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
}
