//! The safe layer over Debian's MuJoCo 2.2.2.
//!
//! This is the only module with `unsafe` code. It wraps the raw `mujoco-sys` crate (re-exported as
//! [`sys`]) in owned, typed handles:
//! - [`Model`] wraps `mjModel` (loaded from MJCF or URDF, a file or bytes in a [`Vfs`]); it is
//!   `Send + Sync` and read-only, so one model is shared by every env.
//! - [`Data`] wraps `mjData`, tied to its model through `Deref<Target = Model>`; `Send`, not `Sync`.
//!
//! Every engine call that may raise `mju_error` runs through the C error trap in
//! `mujoco-sys/shim.c` (setjmp/longjmp, no Rust frame in between): an engine error comes back as
//! [`MjError::Engine`] and the data is reset, never an exit or a hang on stdin. Names, ids,
//! lengths and finiteness are checked in Rust before C sees them; so are model files (`validate`:
//! MJCF values, URDF trees, OBJ and STL meshes), refused with [`MjError::Invalid`]. MuJoCo's
//! warnings while loading are kept ([`Model::warnings`]), printed once to stderr, and attached
//! to the error when loading fails.
//!
//! [`Renderer`] draws a [`Data`] with MuJoCo's own renderer on an offscreen OSMesa context
//! (software, headless); the geometry accessors of `visual.rs` ([`GeomType`], geom sizes and
//! poses, meshes) serve recordings.
//!
//! What it does not do: environments, rewards, agents (see [`crate::agents`]).

#![allow(unsafe_code)]

mod data;
mod error;
mod model;
mod newer;
mod render;
mod validate;
mod vfs;
mod visual;

pub use data::{Contact, Data, Snapshot, WarningCounts};
pub use error::{MjError, Result};
pub use model::{Integrator, JointType, Model, ObjType, UrdfInfo, UrdfJoint};
pub use render::{Camera, CameraMode, Renderer, Segment};
pub use vfs::Vfs;
pub use visual::{GeomType, Statistic};

/// The raw bindings (`mujoco-sys`).
pub use mujoco_sys as sys;

use std::ffi::CStr;
use std::sync::OnceLock;

/// The MuJoCo version smal binds (`mjVERSION_HEADER`).
pub const VERSION: i32 = 222;

/// One-time setup: the process-wide last-resort handlers and the run-time version check.
///
/// Installs `mju_user_error` (abort with a message; unreachable while a guard is set) and
/// `mju_user_warning` (count, never print, never write `MUJOCO_LOG.TXT`), then checks that the
/// loaded library is 2.2.2. Called by every constructor; cheap after the first call.
pub fn init() -> Result<()> {
    static INIT: OnceLock<i32> = OnceLock::new();
    let found = *INIT.get_or_init(|| {
        // SAFETY: writes two function-pointer globals of libmujoco once, before any model exists;
        // mj_version reads a constant.
        unsafe {
            sys::smal_install_global_handlers();
            sys::mj_version()
        }
    });
    if found != VERSION || sys::mjVERSION_HEADER as i32 != VERSION {
        return Err(MjError::Version { found });
    }
    Ok(())
}

/// Checks the model file at `path` (MJCF or URDF), every file it includes and every mesh it
/// references, as [`Model::load`] does before MuJoCo reads it; never calls MuJoCo. `Ok` also
/// when the file cannot be read or is not XML (MuJoCo reports that itself on load).
pub fn check_model_file(path: &std::path::Path) -> Result<()> {
    validate::check_model(&path.to_string_lossy(), path, validate::Files::disk())
}

pub use validate::check_urdf_text;

/// The version of the loaded library, as `mj_version()` reports it (222 for 2.2.2).
pub fn library_version() -> i32 {
    // SAFETY: mj_version has no preconditions.
    unsafe { sys::mj_version() }
}

/// The version string of the loaded library (`"2.2.2"`).
pub fn library_version_string() -> String {
    // SAFETY: mj_versionString returns a static NUL-terminated string.
    unsafe { CStr::from_ptr(sys::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
}

/// The message of the last error trapped on this thread.
fn last_error() -> String {
    // SAFETY: returns a pointer to this thread's NUL-terminated buffer, valid until the next call.
    unsafe { CStr::from_ptr(sys::smal_last_error()) }
        .to_string_lossy()
        .trim()
        .to_string()
}

/// A slice over a MuJoCo array, empty when the pointer is null or the length 0.
///
/// # Safety
/// `ptr` must point to at least `len` initialised values that live as long as `'a`.
unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if ptr.is_null() || len == 0 {
        &[]
    } else {
        // SAFETY: the caller guarantees `len` values at `ptr` living for 'a.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }
}

/// A mutable slice over a MuJoCo array, empty when the pointer is null or the length 0.
///
/// # Safety
/// `ptr` must point to at least `len` values, exclusively borrowed for `'a`.
unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if ptr.is_null() || len == 0 {
        &mut []
    } else {
        // SAFETY: the caller guarantees exclusive access to `len` values at `ptr` for 'a.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }
}

/// The Halton low-discrepancy sequence, entry `index` in base `base`, in [0, 1) (`mju_Halton`).
///
/// `mujoco-testspeed` drives every actuator with it; the physics benchmark does the same.
pub fn halton(index: usize, base: usize) -> f64 {
    // SAFETY: a pure arithmetic function with no preconditions.
    unsafe { sys::mju_Halton(index as i32, base as i32) }
}
