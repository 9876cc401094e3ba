//! The `swarf machine`, `swarf console`, `swarf level` and `swarf send --map` commands,
//! run as a user runs them against `swarf emulate` in another process. The names of the
//! commands, options and JSON keys are an interface.

use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn swarf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarf"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarf-machine-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

struct Emulator {
    child: std::process::Child,
    port: String,
}

impl Emulator {
    fn start(extra: &[&str]) -> Emulator {
        let mut child = swarf()
            .args(["emulate", "--speed", "50", "--seconds", "120"])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
        let mut port = String::new();
        out.read_line(&mut port).unwrap();
        let port = port.trim().to_string();
        assert!(port.starts_with("/dev/"), "{port}");
        Emulator { child, port }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `swarf machine SUB --port P ARGS…`; (exit code, stdout, stderr).
fn machine(e: &Emulator, sub: &str, args: &[&str]) -> (i32, String, String) {
    let o = swarf()
        .args(["machine", sub, "--port", &e.port])
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn status_json(e: &Emulator) -> serde_json::Value {
    let (c, out, err) = machine(e, "status", &["--json"]);
    assert_eq!(c, 0, "{err}");
    serde_json::from_str(&out).unwrap()
}

fn xyz(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

#[test]
fn a_whole_setup_from_the_command_line() {
    // The surface the probe finds: z = -30 + 0.002 x - 0.004 y (machine coordinates).
    let e = Emulator::start(&["--surface", "plane:-30,0.002,-0.004"]);
    let s = status_json(&e);
    for k in ["state", "mpos", "wpos", "wco"] {
        assert!(s.get(k).is_some(), "status --json has `{k}`: {s}");
    }
    assert_eq!(machine(&e, "home", &[]).0, 0);
    let (c, _, err) = machine(&e, "jog", &["X-100", "Y-50", "Z-10", "--feed", "1000"]);
    assert_eq!(c, 0, "{err}");
    assert_eq!(xyz(&status_json(&e)["mpos"]), [-100.0, -50.0, -10.0]);
    // Past the travel: refused before sending, exit 1.
    let (c, _, err) = machine(&e, "jog", &["Z20"]);
    assert_eq!(c, 1);
    assert!(err.contains("outside the travel"), "{err}");
    assert_eq!(machine(&e, "zero", &["X", "Y"]).0, 0);
    let w = xyz(&status_json(&e)["wpos"]);
    assert!(w[0].abs() < 1e-9 && w[1].abs() < 1e-9, "{w:?}");
    let (c, out, err) = machine(&e, "probe-z", &["--plate", "0"]);
    assert_eq!(c, 0, "{out}{err}");
    let wco = xyz(&status_json(&e)["wco"]);
    // Z0 is the surface under X-100 Y-50: -30 - 0.2 + 0.2.
    assert!((wco[2] + 30.0).abs() < 1e-3, "{wco:?}");
    let map = tmp("map.json");
    let (c, out, err) = machine(
        &e,
        "probe-grid",
        &[
            "--bounds",
            "0,0,40,20",
            "--step",
            "10",
            "-o",
            map.to_str().unwrap(),
            "--clearance",
            "3",
            "--depth",
            "-3",
            "--feed",
            "200",
        ],
    );
    assert_eq!(c, 0, "{out}{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&map).unwrap()).unwrap();
    let pts = m["points"].as_array().unwrap();
    assert_eq!(pts.len(), 15);
    for p in pts {
        let p = xyz(p);
        let expect = 0.002 * p[0] - 0.004 * p[1];
        assert!((p[2] - expect).abs() < 1e-3, "{p:?}");
    }
    // Level a program by the map and stream it levelled.
    let nc = tmp("engrave.nc");
    std::fs::write(
        &nc,
        "G21 G90\nG0 Z2\nG0 X2 Y2\nG1 Z-0.2 F200\nG1 X38 Y18 F500\nG0 Z2\nM2\n",
    )
    .unwrap();
    let out_nc = tmp("engrave-levelled.nc");
    let o = swarf()
        .args([
            "level",
            nc.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
        ])
        .args(["-o", out_nc.to_str().unwrap(), "--segment", "2"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = swarf()
        .args(["send", nc.to_str().unwrap(), "--port", &e.port])
        .args(["--map", map.to_str().unwrap(), "--segment", "2"])
        .output()
        .unwrap();
    let so = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{so}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(so.contains("levelled by"), "{so}");
    assert!(so.contains("done:"), "{so}");
}

/// A soft reset (Ctrl-X) is answered by the banner again, the same words as at power-up
/// (Grbl 1.1's `report_init_message` after every reset): `machine reset` waits for that
/// new banner, prints the state and exits 0, each time it is asked.
#[test]
fn a_reset_is_seen_by_its_banner_every_time() {
    let e = Emulator::start(&[]);
    for _ in 0..2 {
        let (c, out, err) = machine(&e, "reset", &[]);
        assert_eq!(c, 0, "{out}{err}");
        assert!(out.contains("WPos"), "{out}");
    }
}

#[test]
fn settings_backup_diff_and_restore() {
    let e = Emulator::start(&[]);
    let b = tmp("settings.txt");
    let (c, out, err) = machine(&e, "settings", &["--backup", b.to_str().unwrap()]);
    assert_eq!(c, 0, "{out}{err}");
    let text = std::fs::read_to_string(&b).unwrap();
    assert!(text.contains("$110=1000.000"), "{text}");
    // The emulator holds the machine file's values: no difference.
    let (c, out, _) = machine(&e, "settings", &["--diff"]);
    assert_eq!(c, 0, "{out}");
    // Change one, see the difference, restore the backup.
    let (c, _, err) = machine(&e, "settings", &["--set", "110=800"]);
    assert_eq!(c, 0, "{err}");
    let (c, out, _) = machine(&e, "settings", &["--diff"]);
    assert_eq!(c, 1, "{out}");
    assert!(out.contains("1 of"), "{out}");
    let (c, _, err) = machine(&e, "settings", &["--restore", b.to_str().unwrap()]);
    assert_eq!(c, 0, "{err}");
    assert_eq!(machine(&e, "settings", &["--diff"]).0, 0);
    // Values Grbl would refuse are refused before anything is sent.
    let (c, _, err) = machine(&e, "settings", &["--set", "110=-5"]);
    assert_eq!(c, 1);
    assert!(err.contains("error:4"), "{err}");
    let bad = tmp("bad-settings.txt");
    std::fs::write(&bad, "$110=800\n$0=1\n").unwrap();
    let (c, _, err) = machine(&e, "settings", &["--restore", bad.to_str().unwrap()]);
    assert_eq!(c, 1);
    assert!(err.contains("line 2") && err.contains("error:6"), "{err}");
}

#[test]
fn console_takes_mdi_and_commands_from_its_input() {
    let e = Emulator::start(&[]);
    let mut c = swarf()
        .args(["console", "--port", &e.port])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut i = c.stdin.take().unwrap();
        writeln!(i, "$G").unwrap();
        writeln!(i, ":jog X-5 F800").unwrap();
        writeln!(i, ":feed -10").unwrap();
        writeln!(i, "G4 P0.1").unwrap();
        writeln!(i, ":history").unwrap();
        writeln!(i, "?").unwrap();
    }
    let o = c.wait_with_output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("[GC:G0 G54"), "{out}");
    assert!(out.contains("G4 P0.1"), "{out}");
    assert!(out.contains("MPos    -5.000"), "{out}");
    assert!(out.contains("Ov 90/100/100"), "{out}");
}

#[test]
fn a_port_that_does_not_exist_is_named_and_fails() {
    let o = swarf()
        .args(["machine", "status", "--port", "/dev/swarf-no-such-port"])
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(0));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("/dev/swarf-no-such-port"), "{err}");
}
