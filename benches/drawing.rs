//! Drawing loader benchmark: a DXF of 100,000 entities generated in code (a grid of
//! squares, each four LINEs to be chained, with a CIRCLE in it and an ARC-rounded
//! LWPOLYLINE beside it) loads, chains and nests in under a second.
//! Run: `cargo bench --no-default-features --bench drawing`.

use std::path::Path;
use std::sync::LazyLock;
use swarf::geom::drawing::{load_bytes, Drawing, LoadOptions};

/// Entities per grid cell: four lines, one circle, one polyline.
const PER_CELL: usize = 6;

/// The DXF text of `cells` cells, `cells * PER_CELL` entities.
fn grid_dxf(cells: usize) -> String {
    let mut s = String::from(
        "0\nSECTION\n2\nHEADER\n9\n$ACADVER\n1\nAC1015\n9\n$INSUNITS\n70\n4\n0\nENDSEC\n0\nSECTION\n2\nENTITIES\n",
    );
    let side = (cells as f64).sqrt().ceil() as usize;
    for k in 0..cells {
        let (x, y) = ((k % side) as f64 * 20.0, (k / side) as f64 * 20.0);
        let c = [(x, y), (x + 8.0, y), (x + 8.0, y + 8.0), (x, y + 8.0)];
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            s += &format!(
                "0\nLINE\n8\nSQUARES\n10\n{}\n20\n{}\n30\n0\n11\n{}\n21\n{}\n31\n0\n",
                a.0, a.1, b.0, b.1
            );
        }
        s += &format!(
            "0\nCIRCLE\n8\nHOLES\n10\n{}\n20\n{}\n30\n0\n40\n2\n",
            x + 4.0,
            y + 4.0
        );
        s += &format!(
            "0\nLWPOLYLINE\n8\nSLOTS\n90\n4\n70\n1\n10\n{}\n20\n{}\n10\n{}\n20\n{}\n42\n1\n10\n{}\n20\n{}\n10\n{}\n20\n{}\n42\n1\n",
            x + 10.0, y, x + 16.0, y, x + 16.0, y + 4.0, x + 10.0, y + 4.0
        );
    }
    s += "0\nENDSEC\n0\nEOF\n";
    s
}

static DXF: LazyLock<String> = LazyLock::new(|| grid_dxf(100_000 / PER_CELL + 1));

fn load() -> Drawing {
    load_bytes(
        DXF.as_bytes(),
        Path::new("grid.dxf"),
        &LoadOptions::default(),
    )
    .unwrap()
}

fn main() {
    let t = std::time::Instant::now();
    let d = load();
    let secs = t.elapsed().as_secs_f64();
    let entities = (100_000 / PER_CELL + 1) * PER_CELL;
    println!(
        "load {entities} DXF entities ({:.1} MB): {secs:.3} s, {} shapes ({} closed), {} warnings",
        DXF.len() as f64 / 1e6,
        d.shapes.len(),
        d.shapes.iter().filter(|s| s.closed).count(),
        d.warnings.len()
    );
    divan::main();
}

#[divan::bench(sample_count = 5)]
fn load_dxf_100k_entities(b: divan::Bencher) {
    let _ = &*DXF;
    b.bench(|| load().shapes.len());
}
