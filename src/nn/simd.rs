//! Element-wise loops at the CPU's full vector width, in safe code.
//!
//! The crate is compiled for the x86-64 baseline (SSE2: 4 f32 lanes, no FMA), so a plain loop
//! over a slice vectorises only 4 wide. [`vectorized`] runs a closure inside a function compiled
//! for the best instruction set detected at run time (AVX2/FMA on x86-64, through pulp's
//! dispatch), where the same loop vectorises 8 wide. The closure's arithmetic is unchanged:
//! Rust neither fuses multiplies and adds nor reorders float operations, so results are the
//! same bits on every instruction set.

/// Runs `f` compiled for the best instruction set of this CPU (see the module doc).
///
/// Pass a `move` closure: captured scalars are then copied in; a closure that borrows them
/// reloads each one from memory on every iteration and the loop does not vectorise.
#[inline(always)]
pub fn vectorized<R>(f: impl FnOnce() -> R) -> R {
    pulp::Arch::new().dispatch(f)
}
