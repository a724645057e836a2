//! Bundles `models/` into the binary: writes `$OUT_DIR/bundled_models.rs`, a sorted table of
//! (path relative to `models/`, bytes) for every file under `models/`, so `smal` runs from any
//! directory. A path on disk given by the user always wins over the bundled copy.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, root: &Path, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect(&path, root, out);
        } else if let Ok(rel) = path.strip_prefix(root) {
            let rel = rel.to_string_lossy().replace('\\', "/");
            out.push((rel, path.canonicalize().unwrap_or(path.clone())));
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let models = manifest.join("models");
    println!("cargo:rerun-if-changed=models");
    println!("cargo:rerun-if-changed=build.rs");
    let mut files = Vec::new();
    collect(&models, &models, &mut files);
    files.sort();
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets it"));
    let mut f = fs::File::create(out.join("bundled_models.rs")).expect("create bundled_models.rs");
    writeln!(
        f,
        "/// Every file under `models/`: (relative path, bytes), sorted by path."
    )
    .unwrap();
    writeln!(f, "pub static BUNDLED: &[(&str, &[u8])] = &[").unwrap();
    for (rel, path) in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        writeln!(
            f,
            "    ({rel:?}, include_bytes!({:?})),",
            path.display().to_string()
        )
        .unwrap();
    }
    writeln!(f, "];").unwrap();
}
