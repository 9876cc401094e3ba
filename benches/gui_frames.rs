//! Frame time of the 3D view: a window showing a 500,000-move finishing raster over a wavy
//! surface (the surface as a shaded model of about 5,000 triangles, the stock as a box, one
//! move selected, the last quarter after the playback position, a dozen markers and the
//! live tool) orbits the camera a little every frame and prints the frames per second
//! (median and worst frame).
//!
//! Needs a display; on a machine without one, under Xvfb with Mesa's software renderer:
//! `Xvfb :99 & DISPLAY=:99 cargo bench --profile dev --bench gui_frames`.
//! `SWARF_FRAMES_SHOT=view.png` also saves the last frame as a picture;
//! `SWARF_FRAMES_MODEL=200` draws a finer model (80,000 triangles);
//! `SWARF_FRAMES_ZOOM=20` orbits zoomed in twenty times from the fitted view.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use swarf::geom::{extrude::heightfield_block, Aabb3, DVec3};
use swarf::gui::scene::{Marker, StockShape};
use swarf::gui::view::{MoveRef, ToolGlyph, View3d};
use swarf::toolpath::{Section, Toolpath};

/// Frames measured after the geometry is on the GPU.
const FRAMES: usize = 300;
/// Frames drawn first and not counted (the upload, shader compilation).
const WARM_UP: usize = 10;
/// Raster rows, and moves in each (two rapids and the feeds).
const ROWS: usize = 708;
const PER_ROW: usize = 708;
const SIZE: f64 = 100.0;
/// The model's height-field grid (2·n² top triangles); `SWARF_FRAMES_MODEL` changes it.
const MODEL_GRID: usize = 50;

fn surface(x: f64, y: f64) -> f64 {
    -2.0 + (x / 7.0).sin() * (y / 9.0).cos()
}

/// Rows along X over the surface, each entered and left by rapids at Z 5.
fn program() -> Toolpath {
    let mut s = Section::new("finish");
    s.moves.reserve(ROWS * PER_ROW);
    let feeds = PER_ROW - 2;
    let step = SIZE / (feeds - 1) as f64;
    for row in 0..ROWS {
        let y = row as f64 * SIZE / (ROWS - 1) as f64;
        let xs = |k: usize| {
            let i = if row % 2 == 0 { k } else { feeds - 1 - k };
            i as f64 * step
        };
        s.rapid(DVec3::new(xs(0), y, 5.0));
        for k in 0..feeds {
            let x = xs(k);
            s.linear(DVec3::new(x, y, surface(x, y)), 2000.0);
        }
        s.rapid(DVec3::new(xs(feeds - 1), y, 5.0));
    }
    Toolpath {
        name: "finish".into(),
        sections: vec![s],
    }
}

/// What the run measured.
struct Summary {
    frames: Vec<Duration>,
    error: Option<String>,
}

struct Bench {
    view: View3d,
    ready_frames: usize,
    last: Option<Instant>,
    frames: Vec<Duration>,
    summary: Arc<Mutex<Option<Summary>>>,
    shot: Option<String>,
    zoom: f64,
}

impl eframe::App for Bench {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        if self.view.building() {
            self.view.update();
        } else {
            self.ready_frames += 1;
            if self.ready_frames == 2 {
                // The first frame fitted the view; zoom in from there if asked.
                self.view.camera.zoom(self.zoom);
            }
        }
        if self.ready_frames > WARM_UP {
            if let Some(last) = self.last {
                self.frames.push(now - last);
            }
            self.last = Some(now);
        }
        self.view.camera.yaw += std::f64::consts::TAU / FRAMES as f64;
        egui::CentralPanel::default()
            .frame(egui::Frame::NONE)
            .show(ui, |ui| {
                self.view.show(ui);
            });
        let error = self.view.gpu_error();
        if self.frames.len() == FRAMES - 1 {
            if let Some(path) = self.shot.take() {
                ui.ctx()
                    .request_screenshot(move |image| save_png(&path, &image));
            }
        }
        if self.frames.len() >= FRAMES || error.is_some() {
            *self.summary.lock().unwrap() = Some(Summary {
                frames: std::mem::take(&mut self.frames),
                error,
            });
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
        ui.ctx().request_repaint();
    }
}

fn save_png(path: &str, image: &egui::ColorImage) {
    let [w, h] = image.size;
    let data: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
    let file = std::fs::File::create(path).expect("screenshot file");
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()
        .and_then(|mut wr| wr.write_image_data(&data))
        .expect("screenshot written");
    eprintln!("gui_frames: saved the last frame to {path}");
}

fn main() {
    let started = Instant::now();
    let tp = Arc::new(program());
    let moves = tp.len();
    let grid = std::env::var("SWARF_FRAMES_MODEL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(MODEL_GRID);
    let model = Arc::new(heightfield_block(grid, SIZE, -6.0, surface));
    let triangles = model.triangles.len();
    let mut view = View3d::new();
    view.set_model(Some(model));
    view.set_stock(Some(StockShape::Box(Aabb3::new(
        DVec3::new(-2.0, -2.0, -6.0),
        DVec3::new(SIZE + 2.0, SIZE + 2.0, 0.0),
    ))));
    view.set_toolpath(Some(tp));
    view.set_selected(Some(MoveRef {
        section: 0,
        index: ROWS / 2 * PER_ROW + 300,
    }));
    view.set_playback(Some(MoveRef {
        section: 0,
        index: moves * 3 / 4,
    }));
    // A few gouge-like marks and the live tool, as while streaming.
    view.set_markers(
        (0..12)
            .map(|k| {
                let (x, y) = (8.0 * k as f64, 50.0 + 20.0 * (k as f64).sin());
                Marker {
                    position: DVec3::new(x, y, surface(x, y)),
                    color: egui::Color32::from_rgb(255, 60, 200),
                }
            })
            .collect(),
    );
    view.set_tool(Some(ToolGlyph {
        tip: DVec3::new(50.0, 50.0, surface(50.0, 50.0)),
        diameter: 6.0,
        length: 15.0,
    }));
    let built = Instant::now();
    view.wait();
    let build_time = built.elapsed();
    let segments = view.path_geometry().map_or(0, |p| p.segments.len());
    if let Some(p) = view.path_geometry() {
        let lines: Vec<String> = p
            .levels
            .iter()
            .map(|l| {
                let n: u32 = l.ranges.iter().flatten().map(|r| r.len() as u32 / 2).sum();
                format!("{n} at {} mm", l.tolerance)
            })
            .collect();
        println!(
            "gui_frames: lines per level of detail: {}",
            lines.join(", ")
        );
    }
    let made = started.elapsed();

    let summary = Arc::new(Mutex::new(None));
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("swarf frame bench"),
        depth_buffer: swarf::gui::gl::DEPTH_BITS,
        glow_options: eframe::egui_glow::GlowConfiguration {
            vsync: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let zoom = std::env::var("SWARF_FRAMES_ZOOM")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let bench = Bench {
        view,
        ready_frames: 0,
        last: None,
        frames: Vec::new(),
        summary: summary.clone(),
        shot: std::env::var("SWARF_FRAMES_SHOT").ok(),
        zoom,
    };
    if let Err(e) = eframe::run_native(
        "swarf-frame-bench",
        options,
        Box::new(move |_cc| Ok(Box::new(bench))),
    ) {
        eprintln!("gui_frames: could not open the window (is DISPLAY set?): {e}");
        std::process::exit(2);
    }
    let Some(summary) = summary.lock().unwrap().take() else {
        eprintln!("gui_frames: the window closed before the run finished");
        std::process::exit(2);
    };
    if let Some(e) = summary.error {
        eprintln!("gui_frames: {e}");
        std::process::exit(1);
    }
    let mut ms: Vec<f64> = summary
        .frames
        .iter()
        .map(|d| d.as_secs_f64() * 1e3)
        .collect();
    ms.sort_by(f64::total_cmp);
    let median = ms[ms.len() / 2];
    let worst = ms[ms.len() - 1];
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!(
        "gui_frames: {moves} moves ({segments} segments) and {triangles} model triangles, \
         program made and view geometry built in {:.2} s (build {:.2} s)",
        made.as_secs_f64(),
        build_time.as_secs_f64()
    );
    println!(
        "gui_frames: {} orbiting frames at 1280x800, zoom {zoom}: median {median:.1} ms \
         ({:.1} fps), mean {mean:.1} ms ({:.1} fps), worst {worst:.1} ms",
        ms.len(),
        1e3 / median,
        1e3 / mean
    );
}
