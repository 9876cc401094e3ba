//! Property tests: the mesh loaders never panic, whatever the bytes, and never accept a
//! mesh with indices out of range.

use proptest::prelude::*;
use std::path::Path;
use swarf::geom::mesh::box_mesh;
use swarf::geom::{load_mesh_bytes, stl, DVec3};

fn valid_binary() -> Vec<u8> {
    let mut v = Vec::new();
    stl::write_binary(&box_mesh(DVec3::ZERO, DVec3::ONE), &mut v).unwrap();
    v
}

fn valid_ascii() -> Vec<u8> {
    let mut v = Vec::new();
    stl::write_ascii(&box_mesh(DVec3::ZERO, DVec3::ONE), "b", &mut v).unwrap();
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2048), ext in "(stl|obj|bin)") {
        if let Ok(m) = load_mesh_bytes(&bytes, Path::new(&format!("f.{ext}"))) {
            prop_assert!(m.check_indices().is_ok());
        }
    }

    #[test]
    fn mutated_binary_stl_never_panics(pos in 0usize..684, val in any::<u8>(), cut in 0usize..700) {
        let mut b = valid_binary();
        b[pos] = val;
        b.truncate(cut.max(1));
        if let Ok(m) = load_mesh_bytes(&b, Path::new("m.stl")) {
            prop_assert!(m.check_indices().is_ok());
        }
    }

    #[test]
    fn mutated_text_formats_never_panic(pos in 0usize..4000, val in any::<u8>(), obj in any::<bool>()) {
        let mut t = if obj {
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n".to_vec()
        } else {
            valid_ascii()
        };
        let p = pos % t.len();
        t[p] = val;
        if let Ok(m) = load_mesh_bytes(&t, Path::new(if obj { "m.obj" } else { "m.stl" })) {
            prop_assert!(m.check_indices().is_ok());
        }
    }
}
