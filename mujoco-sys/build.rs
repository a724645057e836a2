//! Build script of `mujoco-sys`: checks for Debian's MuJoCo 2.2.2, links it, compiles the C error
//! trap and generates the bindings with bindgen. Debian ships no pkg-config file for MuJoCo, so the
//! paths are the Debian defaults unless `MUJOCO_INCLUDE_DIR` / `MUJOCO_LIB_DIR` say otherwise.

use std::env;
use std::path::PathBuf;
use std::process::exit;

const WANT_VERSION: &str = "222";

fn fail(msg: &str) -> ! {
    // one line, naming the package to install; cargo shows it as the build failure
    eprintln!("error: {msg}");
    println!("cargo::error={msg}");
    exit(1);
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=shim.c");
    println!("cargo:rerun-if-changed=shim.h");
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-env-changed=MUJOCO_INCLUDE_DIR");
    println!("cargo:rerun-if-env-changed=MUJOCO_LIB_DIR");

    // --- headers: present and version 2.2.2 ---
    let include_dir =
        PathBuf::from(env::var("MUJOCO_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into()));
    let header = include_dir.join("mujoco").join("mujoco.h");
    let text = match std::fs::read_to_string(&header) {
        Ok(t) => t,
        Err(_) => fail(&format!(
            "MuJoCo 2.2.2 headers not found at {}: install the Debian package libmujoco-dev \
             (apt-get install libmujoco-dev)",
            header.display()
        )),
    };
    let found = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("#define mjVERSION_HEADER"))
        .map(|v| v.trim().to_string());
    match found.as_deref() {
        Some(WANT_VERSION) => {}
        Some(v) => fail(&format!(
            "{} declares MuJoCo version {v}, but smal binds 2.2.2 ({WANT_VERSION}): install \
             Debian's libmujoco-dev 2.2.2 or point MUJOCO_INCLUDE_DIR at 2.2.2 headers",
            header.display()
        )),
        None => fail(&format!(
            "{} has no mjVERSION_HEADER: not a MuJoCo header; install libmujoco-dev",
            header.display()
        )),
    }

    // --- library ---
    let lib_dir = env::var("MUJOCO_LIB_DIR").ok();
    let search = PathBuf::from(
        lib_dir
            .clone()
            .unwrap_or_else(|| "/usr/lib/x86_64-linux-gnu".into()),
    );
    if !search.join("libmujoco.so").exists() {
        fail(&format!(
            "libmujoco.so not found in {}: install the Debian package libmujoco-dev \
             (apt-get install libmujoco-dev)",
            search.display()
        ));
    }
    if let Some(dir) = &lib_dir {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rustc-link-lib=dylib=mujoco");
    // dlopen for the run-time OSMesa loader of the renderer (glibc 2.34+ has it in libc)
    println!("cargo:rustc-link-lib=dylib=dl");

    // --- the C error trap ---
    cc::Build::new()
        .file("shim.c")
        .include(&include_dir)
        .flag_if_supported("-std=c11")
        .opt_level(2)
        .compile("smal_mujoco_shim");

    // --- bindings ---
    let clang_ok = std::panic::catch_unwind(bindgen::clang_version).is_ok();
    if !clang_ok {
        fail(
            "libclang not found, which bindgen needs: install the Debian package libclang-dev \
              (apt-get install libclang-dev)",
        );
    }
    let bindings = bindgen::Builder::default()
        .header("shim.h")
        .clang_arg(format!("-I{}", include_dir.display()))
        .allowlist_function("mj[a-z]*_.*")
        .allowlist_function("smal_.*")
        .blocklist_function("mj(r|ui)_.*")
        .allowlist_type("mj.*")
        .allowlist_var("mj.*")
        .newtype_enum("mjt.*")
        .layout_tests(true)
        .derive_default(true)
        .size_t_is_usize(true)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()))
        .generate();
    let bindings = match bindings {
        Ok(b) => b,
        Err(e) => fail(&format!(
            "bindgen failed on {}: {e} (is libclang-dev installed?)",
            header.display()
        )),
    };
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    if let Err(e) = bindings.write_to_file(out.join("bindings.rs")) {
        fail(&format!("cannot write bindings: {e}"));
    }
    println!("cargo:include={}", include_dir.display());
}
