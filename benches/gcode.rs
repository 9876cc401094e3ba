//! G-code throughput: parse + interpret typical CAM output on one core (line by line, and
//! as a whole program in the LinuxCNC dialect, whose language front end must leave plain
//! programs as fast), `swarf check` (streamed lint) of a generated 1-million-line file,
//! and a 10-million-iteration O-word loop.
//!
//! `cargo bench --no-default-features --bench gcode`

use std::io::Write;
use swarf::gcode::{
    check_reader, interpret, ngc, Diagnostic, Dialect, Interpreter, LintOptions, Options,
};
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

/// Lines `from..to` of the program body. Every arc is sound: a clockwise half circle
/// from the point the line before ended at (as written, to three decimals) around the
/// centre I-0.25 J0.25 away, so it ends diametrically opposite, 0.5 left and 0.5 up. (The
/// earlier generator's arcs ended off their circle, so every 50th line was rejected and
/// the benchmark partly measured the formatting of that error message.)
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
            25 => {
                // Line 24 of the 50 is an ordinary G1: its end as written starts the arc.
                let (x, y) = written_xy(i - 1);
                s.push_str(&format!(
                    "G2 X{:.3} Y{:.3} I{:.3} J{:.3} F1200\n",
                    x - 0.5,
                    y + 0.5,
                    -0.25,
                    0.25
                ))
            }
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

/// X and Y of body line `i` (an ordinary G1) as the program writes them.
fn written_xy(i: usize) -> (f64, f64) {
    let t = i as f64 * 0.013;
    let w = |v: f64| format!("{v:.3}").parse::<f64>().unwrap();
    (w(t.sin() * 40.0), w(t.cos() * 40.0))
}

#[divan::bench(sample_count = 10)]
fn parse_and_interpret(bencher: divan::Bencher) {
    let text = program(200_000);
    let lines = || {
        let mut interp = Interpreter::new(Options::new(Dialect::Generic));
        let mut moves = Vec::with_capacity(8);
        let mut errors = 0;
        for (i, line) in text.lines().enumerate() {
            moves.clear();
            errors += interp.line_into(i as u32 + 1, line, &mut moves).is_err() as usize;
        }
        // A rejected line would measure the formatting of its diagnostic instead.
        assert_eq!(
            errors, 0,
            "the benchmark's program has lines the interpreter rejects"
        );
    };
    cpu_rate("parse_and_interpret", text.len(), lines);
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

#[divan::bench(sample_count = 10)]
fn interpret_plain_program_linuxcnc(bencher: divan::Bencher) {
    let text = program(200_000);
    let o = Options::new(Dialect::LinuxCnc);
    {
        // Dropped before the runs, so the loop bench's peak RSS does not count it.
        let r = interpret(&text, &o).unwrap();
        assert!(r.diagnostics.is_empty(), "{:?}", &r.diagnostics[..1]);
    }
    cpu_rate("interpret_plain_program_linuxcnc", text.len(), || {
        divan::black_box(interpret(&text, &o).unwrap());
    });
    bencher
        .counter(divan::counter::BytesCount::new(text.len()))
        .bench(|| divan::black_box(interpret(&text, &o).unwrap().toolpath.sections.len()));
}

/// Counts the moves and keeps nothing, as a streaming caller does.
#[derive(Default)]
struct Count {
    moves: usize,
    errors: usize,
}

impl ngc::Sink for Count {
    fn block(&mut self, _line: u32, _from: swarf::geom::DVec3, moves: &[swarf::toolpath::Move]) {
        self.moves += moves.len();
    }
    fn diagnostic(&mut self, d: Diagnostic) {
        self.errors += d.is_error() as usize;
    }
}

#[divan::bench(sample_count = 3)]
fn while_loop_ten_million_iterations(bencher: divan::Bencher) {
    // 10 million passes of a move and an assignment: 30 million blocks.
    let text = "G21 G90 F1000\n#1 = 0\no100 while [#1 LT 10000000]\n  G1 X[#1 MOD 10]\n  \
                #1 = [#1 + 1]\no100 endwhile\nM2\n";
    let before = vm_hwm_kb();
    let t = cpu_seconds();
    let runs = std::sync::atomic::AtomicUsize::new(0);
    bencher.bench(|| {
        runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let mut interp = Interpreter::new(Options::new(Dialect::LinuxCnc));
        let mut sink = Count::default();
        ngc::run(&mut interp, text, 1, 0, &mut sink);
        assert_eq!((sink.moves, sink.errors), (10_000_000, 0));
        divan::black_box(sink.moves)
    });
    eprintln!(
        "10-million-pass loop: {:.1} s CPU a run; peak RSS {} MB before the runs, {} MB after",
        (cpu_seconds() - t) / runs.into_inner().max(1) as f64,
        before / 1024,
        vm_hwm_kb() / 1024
    );
}

/// CPU seconds this process has used (user + system): a figure that a loaded, shared
/// machine disturbs less than wall time.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let u = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut u);
        u
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// Best CPU time of three runs of `f`, printed as MB/s of `bytes`.
fn cpu_rate(name: &str, bytes: usize, mut f: impl FnMut()) {
    let best = (0..3)
        .map(|_| {
            let t = cpu_seconds();
            f();
            cpu_seconds() - t
        })
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "{name}: best CPU time {:.1} ms, {:.1} MB/s",
        best * 1e3,
        bytes as f64 / best / 1e6
    );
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
