//! G-code throughput: parse + interpret typical CAM output on one core, and `swarf
//! check` (streamed lint) of a generated 1-million-line file.
//!
//! `cargo bench --no-default-features --bench gcode`

use std::io::Write;
use swarf::gcode::{check_reader, Dialect, Interpreter, LintOptions, Options};
use swarf::machine::Machine;

fn main() {
    divan::main();
}

/// Typical 3-axis finishing output: mostly G1 with three axes and sometimes a feed,
/// some arcs, rapids between passes.
fn program(lines: usize) -> String {
    let mut s = String::with_capacity(lines * 32);
    s.push_str("G21 G90 G94 G17 G54\nM3 S12000\nG0 X0 Y0 Z5\nG1 Z0 F600\n");
    body(&mut s, 0, lines);
    s.push_str("M5\nM30\n");
    s
}

/// Lines `from..to` of the program body.
fn body(s: &mut String, from: usize, to: usize) {
    let mut i = from;
    while i < to {
        let t = i as f64 * 0.013;
        match i % 50 {
            0 => s.push_str(&format!(
                "G0 Z5.000\nX{:.3} Y{:.3}\nG1 Z{:.3} F600\n",
                t.sin() * 40.0,
                t.cos() * 40.0,
                -t.sin().abs()
            )),
            25 => s.push_str(&format!(
                "G2 X{:.3} Y{:.3} I{:.3} J{:.3} F1200\n",
                t.sin() * 40.0,
                t.cos() * 40.0 + 0.5,
                -0.25,
                0.25
            )),
            _ => s.push_str(&format!(
                "G1 X{:.3} Y{:.3} Z{:.3}\n",
                t.sin() * 40.0,
                t.cos() * 40.0,
                -(t * 0.1).sin().abs() * 3.0
            )),
        }
        i += 1;
    }
}

#[divan::bench(sample_count = 10)]
fn parse_and_interpret(bencher: divan::Bencher) {
    let text = program(200_000);
    bencher
        .counter(divan::counter::BytesCount::new(text.len()))
        .bench(|| {
            let mut interp = Interpreter::new(Options::new(Dialect::Generic));
            let mut moves = Vec::with_capacity(8);
            let mut n = 0usize;
            for (i, line) in text.lines().enumerate() {
                moves.clear();
                let _ = interp.line_into(i as u32 + 1, line, &mut moves);
                n += moves.len();
            }
            divan::black_box(n)
        });
}

fn vm_hwm_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

#[divan::bench(sample_count = 3)]
fn check_one_million_lines(bencher: divan::Bencher) {
    let path = std::env::temp_dir().join(format!("swarf-bench-{}.nc", std::process::id()));
    {
        // Written in chunks, so the benchmark's own memory stays small.
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        f.write_all(b"G21 G90 G94 G17 G54\nM3 S12000\nG0 X0 Y0 Z5\nG1 Z0 F600\n")
            .unwrap();
        let mut chunk = String::new();
        for k in 0..100 {
            chunk.clear();
            body(&mut chunk, k * 10_000, (k + 1) * 10_000);
            f.write_all(chunk.as_bytes()).unwrap();
        }
        f.write_all(b"M5\nM30\n").unwrap();
    }
    let bytes = std::fs::metadata(&path).unwrap().len();
    let mut o = LintOptions::new(Machine::load("grblhal-router-800").unwrap());
    o.work_offset = Some(swarf::geom::DVec3::new(-400.0, -400.0, -50.0));
    let before = vm_hwm_kb();
    bencher.bench(|| {
        let f = std::fs::File::open(&path).unwrap();
        let r = check_reader(std::io::BufReader::with_capacity(1 << 16, f), &o).unwrap();
        assert!(r.lines > 1_000_000);
        divan::black_box(r.moves)
    });
    let after = vm_hwm_kb();
    eprintln!(
        "check of {} MB: peak RSS {} MB before the runs, {} MB after",
        bytes / 1_000_000,
        before / 1024,
        after / 1024
    );
    std::fs::remove_file(&path).ok();
}
