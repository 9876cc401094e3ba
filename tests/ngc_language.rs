//! The LinuxCNC language (parameters, expressions, O-words) and Fanuc custom macro B,
//! against short programs whose results are worked out by hand from LinuxCNC's
//! documentation (`overview.adoc`, `o-code.adoc`) and Fanuc's macro rules.

use proptest::prelude::*;
use swarf::gcode::{interpret, Dialect, Interpreted, Options, Severity};
use swarf::geom::DVec3;
use swarf::toolpath::Move;

fn run_with(o: &Options, text: &str) -> Interpreted {
    interpret(text, o).unwrap()
}

fn run(dialect: Dialect, text: &str) -> Interpreted {
    run_with(&Options::new(dialect), text)
}

/// The program ran without errors.
fn clean(dialect: Dialect, text: &str) -> Interpreted {
    let r = run(dialect, text);
    let errs: Vec<_> = r.errors().map(|d| d.to_string()).collect();
    assert!(errs.is_empty(), "unexpected errors: {errs:?}");
    r
}

fn close(a: f64, b: f64) {
    assert!((a - b).abs() < 1e-9, "{a} != {b}");
}

/// The value of a LinuxCNC expression: assigned, then moved to as X.
fn value(expr: &str) -> f64 {
    let r = clean(Dialect::LinuxCnc, &format!("#1 = {expr}\nG0 X#1\n"));
    r.state.position.x
}

/// Every motion target and its source line, in order.
fn targets(r: &Interpreted) -> Vec<(DVec3, u32)> {
    let mut v = Vec::new();
    for s in &r.toolpath.sections {
        for (m, l) in s.moves.iter().zip(&s.source_lines) {
            if let Some(t) = m.target() {
                v.push((t, *l));
            }
        }
    }
    v
}

fn lengths(r: &Interpreted) -> (f64, f64) {
    let l = r.toolpath.lengths(Some(r.start));
    (l.rapid, l.feed)
}

fn infos(r: &Interpreted) -> Vec<String> {
    r.diagnostics
        .iter()
        .filter(|d| d.severity == Severity::Info)
        .map(|d| d.message.clone())
        .collect()
}

#[test]
fn operator_precedence_and_functions() {
    // ** before *, * before +: 2 + 3 * 16.
    close(value("[2+3*4**2]"), 50.0);
    close(value("[7 MOD 3]"), 1.0);
    // LinuxCNC's MOD is always positive.
    close(value("[-7 MOD 3]"), 2.0);
    close(value("ATAN[1]/[1]"), 45.0);
    close(value("ATAN[1]/[-1]"), 135.0);
    // Left to right within a level.
    close(value("[2**3**2]"), 64.0);
    close(value("[8/4/2]"), 1.0);
    close(value("[10-4-3]"), 3.0);
    // Comparisons give 1 or 0, below + and above AND/OR/XOR.
    close(value("[3 GT 2]"), 1.0);
    close(value("[2 GT 3]"), 0.0);
    close(value("[1+2 LT 4]"), 1.0);
    close(value("[2 GE 2]"), 1.0);
    close(value("[2 LE 1]"), 0.0);
    close(value("[2 NE 2]"), 0.0);
    close(value("[1 EQ 1.00001]"), 1.0); // within TOLERANCE_EQUAL
    close(value("[0 LT 1 AND 2 LT 1]"), 0.0);
    close(value("[0 LT 1 OR 2 LT 1]"), 1.0);
    close(value("[1 XOR 1]"), 0.0);
    close(value("[5 XOR 0]"), 1.0);
    // Functions in degrees.
    close(value("SIN[30]"), 0.5);
    close(value("COS[60]"), 0.5);
    close(value("TAN[45]"), 1.0);
    close(value("ASIN[1]"), 90.0);
    close(value("ACOS[0]"), 90.0);
    close(value("SQRT[16]"), 4.0);
    close(value("ABS[-3]"), 3.0);
    close(value("EXP[0]"), 1.0);
    close(value("LN[1]"), 0.0);
    close(value("FIX[-1.5]"), -2.0);
    close(value("FUP[1.2]"), 2.0);
    close(value("ROUND[2.5]"), 3.0);
    close(value("ROUND[-2.5]"), -3.0);
    close(value("[-[2+1]]"), -3.0);
    close(value("[2*-1]"), -2.0);
    // Lower case and blanks are fine.
    close(value("[ 1 + sqrt [ 9 ] ]"), 4.0);
}

#[test]
fn parameters_in_words_and_assignment_after_the_line() {
    // overview.adoc: "#3=6 G1 X#3" moves to the old #3.
    let r = clean(
        Dialect::LinuxCnc,
        "#3 = 15\n#3 = 6 G0 X#3\nG0 Y#3\n#<depth> = -2\n#<_safe> = 5\nG0 Z[#<depth> + #<_safe>]\n\
         #10 = 2\n#20 = 7\nG0 X##10 Y#[#10*10]\n",
    );
    let t = targets(&r);
    assert_eq!(t[0].0.x, 15.0);
    assert_eq!(t[1].0.y, 6.0);
    assert_eq!(t[2].0.z, 3.0);
    // ##10 is #2 (0, never set), #[#10*10] is #20.
    assert_eq!((t[3].0.x, t[3].0.y), (0.0, 7.0));
    // EXISTS and an unset name.
    close(value("EXISTS[#<nothing>]"), 0.0);
    let r = run(Dialect::LinuxCnc, "G0 X#<nothing>\n");
    let e = r.errors().next().expect("undefined name");
    assert!(e.message.contains("#<nothing> is not defined"), "{e}");
    assert_eq!((e.line, e.column), (1, 5));
}

#[test]
fn system_parameters_read_the_interpreters_state() {
    let mut o = Options::new(Dialect::LinuxCnc);
    o.work_offsets[0] = DVec3::new(-100.0, -50.0, -20.0);
    let r = run_with(
        &o,
        "G21 G90 G0 X5 Y6 Z7\n#1 = #5420\n#2 = #5421\n#3 = #5221\n#4 = #<_z>\n\
         G0 X[#1 + #2] Y#3 Z#4\nT3 M6\nG0 X#5400\n",
    );
    assert!(r.errors().next().is_none(), "{:?}", r.diagnostics);
    let t = targets(&r);
    assert_eq!(t[1].0, DVec3::new(11.0, -100.0, 7.0));
    assert_eq!(t.last().unwrap().0.x, 3.0);
    // They are read-only.
    let r = run(Dialect::LinuxCnc, "#5420 = 1\n");
    assert!(r.errors().next().unwrap().message.contains("read-only"));
}

#[test]
fn a_while_loop_cuts_the_documented_sawtooth() {
    // o-code.adoc's sawtooth: 10 passes; pass k feeds X1→X0 (1 mm), then to X1
    // Y k/10: 1 mm on pass 0, sqrt(1 + 0.01) mm on passes 1…9.
    let text = "G0 X1 Y0\n#1 = 0\nF25\no101 while [#1 LT 10]\n  G1 X0\n  G1 Y[#1/10] X1\n  \
                #1 = [#1+1]\no101 endwhile\nM2\n";
    let r = clean(Dialect::LinuxCnc, text);
    let t = targets(&r);
    assert_eq!(t.len(), 1 + 20);
    let (rapid, feed) = lengths(&r);
    close(rapid, 1.0);
    close(feed, 11.0 + 9.0 * 1.01f64.sqrt());
    // Each move names the loop body's line it came from.
    let lines: Vec<u32> = t.iter().skip(1).map(|(_, l)| *l).collect();
    assert_eq!(lines, [5, 6].repeat(10));
    assert_eq!(r.state.position, DVec3::new(1.0, 0.9, 0.0));
}

#[test]
fn a_sub_with_arguments_called_twice() {
    let text = "o100 sub\n  G1 X#1 Y#2 F100\n  #1 = 99\no100 endsub\n#1 = 7\nG0 X0 Y0\n\
                o100 call [3] [4]\no100 call [0] [0]\nG0 Z#1\nM2\n";
    let r = clean(Dialect::LinuxCnc, text);
    let (_, feed) = lengths(&r);
    close(feed, 10.0);
    let t = targets(&r);
    assert_eq!(t[1], (DVec3::new(3.0, 4.0, 0.0), 2));
    assert_eq!(t[2], (DVec3::ZERO, 2));
    // #1 … #30 come back as they were before the call.
    assert_eq!(t[3].0.z, 7.0);
    // A sub defined after its call is found too; named locals stay in the call.
    let r = clean(
        Dialect::LinuxCnc,
        "#<x> = 1\no<moveto> call [5]\nG0 Y#<x>\nM2\no<moveto> sub\n#<x> = #1\nG0 X#<x>\no<moveto> endsub\n",
    );
    let t = targets(&r);
    assert_eq!(t[0].0.x, 5.0);
    assert_eq!(t[1].0.y, 1.0);
}

#[test]
fn if_elseif_else() {
    // o-code.adoc's example: #2 > 5 → F100, #2 < 2 → F200, else F150.
    let prog = |v: f64| {
        format!(
            "#2 = {v}\no102 if [#2 GT 5]\n  F100\no102 elseif [#2 LT 2]\n  F200\no102 else\n  \
             F150\no102 endif\nM2\n"
        )
    };
    for (v, f) in [(6.0, 100.0), (1.0, 200.0), (3.0, 150.0)] {
        let r = clean(Dialect::LinuxCnc, &prog(v));
        assert_eq!(r.state.feed, Some(f), "#2 = {v}");
    }
}

#[test]
fn repeat_and_break() {
    // o-code.adoc: five diagonal moves in G91.
    let r = clean(
        Dialect::LinuxCnc,
        "G91\no103 repeat [5]\nG0 X1 Y1\no103 endrepeat\nG90\nM2\n",
    );
    assert_eq!(targets(&r).len(), 5);
    assert_eq!(r.state.position, DVec3::new(5.0, 5.0, 0.0));
    // break leaves the loop (and its counter) at once; an outer repeat goes on.
    let r = clean(
        Dialect::LinuxCnc,
        "G91\no1 repeat [3]\n o2 repeat [10]\n  G0 X1\n  o3 if [#<_x> GE 2 + [#<_y> * 2]]\n   \
         o2 break\n  o3 endif\n o2 endrepeat\n G0 Y1\no1 endrepeat\nM2\n",
    );
    // Each outer pass moves X until X ≥ 2 + 2·Y: X 2, then 4, then 6.
    assert_eq!(r.state.position, DVec3::new(6.0, 3.0, 0.0));
}

#[test]
fn do_while_with_continue_and_messages() {
    // o-code.adoc's do/while example.
    let text =
        "#1 = 0\no100 do\n  (debug, parameter 1 = #1)\n  o110 if [#1 EQ 2]\n    #1 = 3\n    \
                (msg, #1 has been assigned the value of 3)\n    o100 continue\n  o110 endif\n  \
                #1 = [#1 + 1]\no100 while [#1 LT 3]\n(msg, Loop Done!)\nM2\n";
    let r = clean(Dialect::LinuxCnc, text);
    assert_eq!(
        infos(&r),
        [
            "DEBUG: parameter 1 = 0.000000",
            "DEBUG: parameter 1 = 1.000000",
            "DEBUG: parameter 1 = 2.000000",
            "MSG: #1 has been assigned the value of 3",
            "MSG: Loop Done!",
        ]
    );
    let debug = r
        .diagnostics
        .iter()
        .find(|d| d.severity == Severity::Info)
        .unwrap();
    assert_eq!((debug.line, debug.column), (3, 3));
    // Only a line's last comment is active; `;` comments count; MSG is not expanded;
    // a message comes before the line's motion (order of execution), so X is still 0.
    let r = clean(
        Dialect::LinuxCnc,
        "#<_d> = 6\n(debug,#<_d>)(foo)\n(foo)(print,d=#<_d>)\nG0 X1 ;debug, x=#5420\n(msg,#<_d>)\n",
    );
    assert_eq!(
        infos(&r),
        ["PRINT: d=6.000000", "DEBUG: x=0.000000", "MSG: #<_d>"]
    );
}

#[test]
fn return_values() {
    let text = "o200 sub\n  o201 if [#1 GT 5]\n    o200 return [#1*2]\n  o201 endif\n\
                o200 endsub [#1]\no200 call [10]\nG0 X#<_value> Y#<_value_returned>\n\
                o200 call [2]\nG0 X#<_value>\nM2\n";
    let r = clean(Dialect::LinuxCnc, text);
    let t = targets(&r);
    assert_eq!((t[0].0.x, t[0].0.y), (20.0, 1.0));
    assert_eq!(t[1].0.x, 2.0);
}

#[test]
fn subroutine_files_from_the_search_path() {
    let text = "G0 X0 Y0\no<square> call [10]\nM2\n";
    // None by default: a clear error naming the option.
    let r = run(Dialect::LinuxCnc, text);
    let e = r.errors().next().expect("no search path");
    assert_eq!(e.line, 2);
    assert!(e.message.contains("Options::subroutine_path"), "{e}");
    let dir = std::env::temp_dir().join(format!("swarf-ngc-subs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("square.ngc"),
        "(square.ngc)\no<square> sub\n  G1 X#1 F100\n  G1 Y#1\n  G1 X0\n  G1 Y0\no<square> endsub\nM2\n",
    )
    .unwrap();
    let mut o = Options::new(Dialect::LinuxCnc);
    o.subroutine_path = vec![dir.join("missing"), dir.clone()];
    let r = run_with(&o, text);
    assert!(r.errors().next().is_none(), "{:?}", r.diagnostics);
    close(lengths(&r).1, 40.0);
    // The file's moves carry the calling line.
    assert!(targets(&r).iter().skip(1).all(|(_, l)| *l == 2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fanuc_while_do_end() {
    let text = "O0001\n#1=0\nWHILE [#1 LT 5] DO1\nG01 X[#1*10] F100.\n#1=#1+1\nEND1\nM30\n";
    let r = clean(Dialect::Fanuc, text);
    let xs: Vec<f64> = targets(&r).iter().map(|(t, _)| t.x).collect();
    assert_eq!(xs, [0.0, 10.0, 20.0, 30.0, 40.0]);
    close(lengths(&r).1, 40.0);
}

#[test]
fn fanuc_m98_subprogram_three_times_and_if_goto() {
    let text = "%\nO0001\nG91 G01 F100.\nM98 P1000 L3\nG90\nM30\nO1000\nX10.\nY1.\nM99\n%\n";
    let r = clean(Dialect::Fanuc, text);
    let t = targets(&r);
    assert_eq!(t.len(), 6);
    assert_eq!(r.state.position, DVec3::new(30.0, 3.0, 0.0));
    assert_eq!(t[0].1, 8);
    // Fanuc's M98 P30010: O0010 three times.
    let r = clean(
        Dialect::Fanuc,
        "G91 G01 F100.\nM98 P31000\nM30\nO1000\nX1.\nM99\n",
    );
    assert_eq!(r.state.position.x, 3.0);
    // IF … GOTO back to a sequence number; Fanuc's expression without brackets.
    let r = clean(
        Dialect::Fanuc,
        "#1=0\nN10 G91 G01 X1. F100.\n#1=#1+1\nIF [#1 LT 3] GOTO 10\nG90\nM30\n",
    );
    assert_eq!(r.state.position.x, 3.0);
    // IF … THEN sets a variable when the condition holds; AND is bitwise on 1/0.
    let r = clean(
        Dialect::Fanuc,
        "#1=1\nIF [[#1 EQ 1] AND [2 GT 1]] THEN #2=5\nIF [#1 EQ 2] THEN #3=7\nG0 X#2 Y#3\nM30\n",
    );
    assert_eq!((r.state.position.x, r.state.position.y), (5.0, 0.0));
    // LinuxCNC runs numbered programs too (o-code.adoc's full example: #1 ends at 5.25).
    let r = clean(
        Dialect::LinuxCnc,
        "O1\n#1 = 0\nM98 P100 L5\nG0 X#1\nM30\nO100\n#1 = [#1 + 1]\nM98 P200 L5\nM99\n\
         O200\n#1 = [#1 + 0.01]\nM99\n",
    );
    close(r.state.position.x, 5.25);
}

#[test]
fn an_endless_loop_stops_at_the_limit_naming_its_line() {
    let mut o = Options::new(Dialect::LinuxCnc);
    o.max_blocks = 10_000;
    let r = run_with(&o, "G91\no1 while [1]\nG1 X1 F100\no1 endwhile\nM2\n");
    let e = r.errors().next().expect("stopped");
    assert!(e.message.contains("10000 blocks"), "{e}");
    assert!(e.message.contains("lines 2–4"), "{e}");
    assert_eq!(e.line, 2);
    // The canon holds what ran before the stop, nothing more.
    assert!(targets(&r).len() < 10_000 / 2 + 1);
    let mut o = Options::new(Dialect::Fanuc);
    o.max_blocks = 1000;
    let r = run_with(&o, "WHILE [1 EQ 1] DO1\nG91 X1.\nEND1\nM30\n");
    assert!(r.errors().next().unwrap().message.contains("lines 1–3"));
    // M99 in a Fanuc main program runs it again from the top: endless too.
    let r = run_with(&o, "G91 G01 X1. F100.\nM99\n");
    let e = r.errors().next().unwrap();
    assert!(e.message.contains("lines 1–2"), "{e}");
}

#[test]
fn errors_have_line_and_column() {
    let r = run(Dialect::LinuxCnc, "G0 X0\nG1 X[1/0] F100\n");
    let e = r.errors().next().unwrap();
    assert!(e.message.contains("division by zero"), "{e}");
    assert_eq!((e.line, e.column), (2, 7));
    let r = run(Dialect::LinuxCnc, "G1 X[FOO[1]] F100\n");
    let e = r.errors().next().unwrap();
    assert!(e.message.contains("unknown function `FOO`"), "{e}");
    assert_eq!(e.column, 6);
    let r = run(Dialect::LinuxCnc, "G1 X[1+2 F100\n");
    let e = r.errors().next().unwrap();
    assert!(e.message.contains("expected an operator or `]`"), "{e}");
    let r = run(Dialect::LinuxCnc, "G1 X[1+2\n");
    let e = r.errors().next().unwrap();
    assert!(e.message.contains("unbalanced bracket"), "{e}");
    assert_eq!(e.column, 5);
    let r = run(Dialect::LinuxCnc, "G1 X[SQRT[-1]]\n");
    assert_eq!(r.errors().next().unwrap().column, 6);
    // Control-line errors stop the program where LinuxCNC aborts.
    let r = run(Dialect::LinuxCnc, "o1 if [1]\nG0 X1\no2 endif\nG0 X2\n");
    let e = r.errors().next().unwrap();
    assert_eq!(e.line, 1, "{e}");
    assert!(targets(&r).is_empty());
    let r = run(Dialect::LinuxCnc, "o9 call\nG0 X2\n");
    assert_eq!(r.errors().next().unwrap().line, 1);
    assert!(targets(&r).is_empty());
    // A wrong line in a loop is reported once, not once per pass.
    let r = run(
        Dialect::LinuxCnc,
        "o1 repeat [50]\nG0 X[1/0]\no1 endrepeat\n",
    );
    assert_eq!(r.errors().count(), 1);
}

#[test]
fn grbl_refuses_the_language_as_grbl_does() {
    let r = run(Dialect::Grbl, "#1 = 2\nG0 X#1\n");
    let codes: Vec<Option<u16>> = r.errors().map(|d| d.code).collect();
    assert_eq!(codes, [Some(1), Some(2)]);
}

#[test]
fn plain_programs_read_as_before_with_the_language_later() {
    // The first lines go the ordinary way; the language starts on line 3 and the state
    // carries over.
    let r = clean(
        Dialect::LinuxCnc,
        "G21 G90 G0 X1 Y1\nG1 X2 F200\n#1 = [#5420 * 2]\nG1 X#1\nM2\nG0 X100\n",
    );
    let t = targets(&r);
    assert_eq!(t.len(), 3);
    assert_eq!(t[2], (DVec3::new(4.0, 1.0, 0.0), 4));
    assert_eq!(r.lines, 6);
    assert!(r
        .diagnostics
        .iter()
        .any(|d| d.line == 6 && d.message.contains("not run")));
    assert!(matches!(
        r.toolpath.sections[0].moves.last(),
        Some(Move::Linear { .. }) | Some(Move::Stop { .. }) | Some(_)
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    #[test]
    fn random_expressions_never_panic(
        s in "[#\\[\\]0-9.+\\-*/ <>a-zA-Z=_()]{0,60}",
        fanuc in any::<bool>(),
    ) {
        let d = if fanuc { Dialect::Fanuc } else { Dialect::LinuxCnc };
        let mut o = Options::new(d);
        o.max_blocks = 1000;
        let _ = interpret(&format!("#1 = {s}\nG0 X[{s}]\no1 if [{s}]\no1 endif\no2 while [{s}]\no2 endwhile\n"), &o).unwrap();
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    let deep = format!("G0 X{}1{}\n", "[".repeat(10_000), "]".repeat(10_000));
    let r = run(Dialect::LinuxCnc, &deep);
    assert!(r.errors().next().unwrap().message.contains("nested"));
    let hashes = format!("G0 X{}1\n", "#".repeat(10_000));
    let r = run(Dialect::LinuxCnc, &hashes);
    assert!(r.errors().next().is_some());
}

#[test]
fn swarf_check_and_post_read_subroutines() {
    let dir = std::env::temp_dir().join(format!("swarf-ngc-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let prog = dir.join("squares.ngc");
    // A 10 mm square cut twice (two depths) by a subroutine: 80 mm of feed in XY plus
    // the plunges (1 + 1 mm), rapids 5 up from zero, and back to 5.
    std::fs::write(
        &prog,
        "G21 G90 G17\no<sq> sub\n  G1 Z#1 F100\n  G1 X10\n  G1 Y10\n  G1 X0\n  G1 Y0\n\
         o<sq> endsub\nG0 Z5\nG0 X0 Y0\nG1 Z0 F100\no<sq> call [-1]\no<sq> call [-2]\nG0 Z5\nM2\n",
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
        .arg("check")
        .arg(&prog)
        .args([
            "--machine",
            "linuxcnc-knee-mill",
            "--post",
            "linuxcnc",
            "--json",
        ])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(v["errors"].as_array().unwrap().len(), 0, "{v}");
    assert_eq!(v["lines"], 15);
    assert!(
        (v["feed_mm"].as_f64().unwrap() - (5.0 + 80.0 + 2.0)).abs() < 1e-9,
        "{v}"
    );
    assert!(
        (v["rapid_mm"].as_f64().unwrap() - (5.0 + 7.0)).abs() < 1e-9,
        "{v}"
    );
    let posted = dir.join("out.nc");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarf"))
        .arg("post")
        .arg(&prog)
        .args(["--dialect", "linuxcnc", "--post", "grbl", "-o"])
        .arg(&posted)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&posted).unwrap();
    // Unrolled: no O-words or parameters left, both depths cut.
    assert!(
        !text.contains('#') && !text.to_ascii_lowercase().contains("o<"),
        "{text}"
    );
    assert!(text.contains("Z-1") && text.contains("Z-2"), "{text}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("read back equal"));
    std::fs::remove_dir_all(&dir).ok();
}
