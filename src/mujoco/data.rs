//! Wraps `mjData`: the simulation state of one env, tied to its [`Model`].

use super::{init, last_error, slice, slice_mut, sys, MjError, Model, Result};
use std::ops::Deref;
use std::ptr::NonNull;

/// MuJoCo's warning counters (`mjData.warning[mjtWarning].number`), cumulative since reset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WarningCounts {
    /// (near) singular inertia matrix
    pub inertia: i32,
    /// contact buffer full (`nconmax` too small)
    pub contact_full: i32,
    /// constraint buffer full (`njmax` too small)
    pub constraint_full: i32,
    /// visual geom buffer full
    pub vgeom_full: i32,
    /// NaN, Inf or huge value in qpos (MuJoCo resets the data itself)
    pub bad_qpos: i32,
    /// NaN, Inf or huge value in qvel
    pub bad_qvel: i32,
    /// NaN, Inf or huge value in qacc
    pub bad_qacc: i32,
    /// NaN, Inf or huge value in ctrl
    pub bad_ctrl: i32,
}

impl WarningCounts {
    /// Whether the state blew up (bad qpos, qvel or qacc) in `self` compared with `before`.
    pub fn blew_up_since(&self, before: &WarningCounts) -> bool {
        self.bad_qpos > before.bad_qpos
            || self.bad_qvel > before.bad_qvel
            || self.bad_qacc > before.bad_qacc
    }

    /// Whether a buffer overflowed (contacts or constraints) in `self` compared with `before`.
    pub fn overflowed_since(&self, before: &WarningCounts) -> bool {
        self.contact_full > before.contact_full || self.constraint_full > before.constraint_full
    }
}

/// One active contact (`mjContact`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// first geom id
    pub geom1: usize,
    /// second geom id
    pub geom2: usize,
    /// signed distance, m (negative: penetration)
    pub dist: f64,
    /// contact point, world frame, m, shape (3,)
    pub pos: [f64; 3],
    /// contact frame, normal first, shape (3, 3) row-major
    pub frame: [f64; 9],
}

/// An exact copy of a [`Data`] (guarded `mj_copyData`), to restore later.
pub struct Snapshot<M: Deref<Target = Model>> {
    ptr: NonNull<sys::mjData>,
    model: M,
}

// SAFETY: the snapshot exclusively owns its mjData; the model handle is Send when M is.
unsafe impl<M: Deref<Target = Model> + Send> Send for Snapshot<M> {}

impl<M: Deref<Target = Model>> Drop for Snapshot<M> {
    fn drop(&mut self) {
        // SAFETY: ptr came from mj_copyData and is freed once.
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) };
    }
}

/// The simulation state of one env (wraps `mjData`), tied to its model `M`
/// (`&Model`, `Arc<Model>` or any other `Deref<Target = Model>`). `Send`, never `Sync`.
pub struct Data<M: Deref<Target = Model>> {
    ptr: NonNull<sys::mjData>,
    model: M,
}

// SAFETY: the mjData is exclusively owned and only touched through &mut self or &self reads;
// the model is read-only and shared safely when M is Send. Not Sync: &Data gives raw reads of
// arrays that a step on another thread could not change anyway, but MuJoCo never promises
// concurrent reads of one mjData, so we do not claim it.
unsafe impl<M: Deref<Target = Model> + Send> Send for Data<M> {}

fn engine(call: &'static str) -> MjError {
    MjError::Engine {
        call,
        message: last_error(),
    }
}

impl<M: Deref<Target = Model>> Data<M> {
    /// A fresh data for `model` (guarded `mj_makeData`), at the reference configuration.
    pub fn new(model: M) -> Result<Self> {
        init()?;
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: the model is valid for as long as `model` lives; errors are trapped.
        let rc = unsafe { sys::smal_make_data(model.raw(), &mut out) };
        if rc != 0 {
            return Err(engine("mj_makeData"));
        }
        let ptr = NonNull::new(out).ok_or_else(|| MjError::Engine {
            call: "mj_makeData",
            message: "allocation failed".into(),
        })?;
        Ok(Data { ptr, model })
    }

    /// The model this data belongs to.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The raw pointer, for the renderer (`render.rs`), which needs `mjData*`.
    pub(super) fn raw_mut(&mut self) -> *mut sys::mjData {
        self.ptr.as_ptr()
    }

    fn d(&self) -> &sys::mjData {
        // SAFETY: ptr is valid and owned by self.
        unsafe { self.ptr.as_ref() }
    }

    fn d_mut(&mut self) -> &mut sys::mjData {
        // SAFETY: ptr is valid and exclusively owned by self.
        unsafe { self.ptr.as_mut() }
    }

    fn after_error(&mut self, call: &'static str) -> MjError {
        let err = engine(call);
        // after a longjmp the data is undefined: reset it (pstack too) so it stays usable
        // SAFETY: model and data are valid; the reset itself is guarded.
        let rc = unsafe { sys::smal_reset_data(self.model.raw(), self.ptr.as_ptr()) };
        debug_assert_eq!(rc, 0, "mj_resetData failed after an engine error");
        err
    }

    /// Advances the simulation by `n` timesteps (`mj_step` × n, in C, under the error trap).
    ///
    /// On an engine error the data is reset and [`MjError::Engine`] returned.
    pub fn step(&mut self, n: usize) -> Result<()> {
        let n = i32::try_from(n).unwrap_or(i32::MAX);
        // SAFETY: model and data are valid and belong together; errors are trapped.
        let rc = unsafe { sys::smal_step(self.model.raw(), self.ptr.as_ptr(), n) };
        if rc != 0 {
            return Err(self.after_error("mj_step"));
        }
        Ok(())
    }

    /// Writes `ctrl` (length nu, finite) and advances `n` timesteps.
    pub fn step_with_ctrl(&mut self, ctrl: &[f64], n: usize) -> Result<()> {
        self.set_ctrl(ctrl)?;
        self.step(n)
    }

    /// Computes positions, velocities, forces and accelerations without integrating
    /// (`mj_forward`).
    pub fn forward(&mut self) -> Result<()> {
        // SAFETY: model and data are valid and belong together; errors are trapped.
        let rc = unsafe { sys::smal_forward(self.model.raw(), self.ptr.as_ptr()) };
        if rc != 0 {
            return Err(self.after_error("mj_forward"));
        }
        Ok(())
    }

    /// Resets to the reference configuration: qpos0, zero velocity, time 0, warm start cleared
    /// (`mj_resetData`).
    pub fn reset(&mut self) -> Result<()> {
        // SAFETY: model and data are valid and belong together; errors are trapped.
        let rc = unsafe { sys::smal_reset_data(self.model.raw(), self.ptr.as_ptr()) };
        if rc != 0 {
            return Err(engine("mj_resetData"));
        }
        Ok(())
    }

    /// Resets to keyframe `key` (`mj_resetDataKeyframe`).
    pub fn reset_keyframe(&mut self, key: usize) -> Result<()> {
        let count = self.model.nkey();
        if key >= count {
            return Err(MjError::BadId {
                kind: "keyframe",
                id: key,
                count,
            });
        }
        // SAFETY: key is in range; model and data belong together; errors are trapped.
        let rc = unsafe {
            sys::smal_reset_data_keyframe(self.model.raw(), self.ptr.as_ptr(), key as i32)
        };
        if rc != 0 {
            return Err(self.after_error("mj_resetDataKeyframe"));
        }
        Ok(())
    }

    /// Computes `cacc`, `cfrc_int` and `cfrc_ext` (`mj_rnePostConstraint`); call it after the
    /// last step whenever external contact forces are observed or costed.
    pub fn rne_post_constraint(&mut self) -> Result<()> {
        // SAFETY: model and data are valid and belong together; errors are trapped.
        let rc = unsafe { sys::smal_rne_post_constraint(self.model.raw(), self.ptr.as_ptr()) };
        if rc != 0 {
            return Err(self.after_error("mj_rnePostConstraint"));
        }
        Ok(())
    }

    /// An exact copy of the current state (guarded `mj_copyData` into a new buffer).
    pub fn snapshot(&self) -> Result<Snapshot<M>>
    where
        M: Clone,
    {
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: a null dest makes MuJoCo allocate; model and src are valid; errors trapped.
        let rc = unsafe {
            sys::smal_copy_data(
                std::ptr::null_mut(),
                self.model.raw(),
                self.ptr.as_ptr(),
                &mut out,
            )
        };
        if rc != 0 {
            return Err(engine("mj_copyData"));
        }
        let ptr = NonNull::new(out).ok_or_else(|| MjError::Engine {
            call: "mj_copyData",
            message: "allocation failed".into(),
        })?;
        Ok(Snapshot {
            ptr,
            model: self.model.clone(),
        })
    }

    /// Restores a snapshot taken from a data of the same model, in place, without allocating.
    pub fn restore(&mut self, snap: &Snapshot<M>) -> Result<()> {
        self.copy_raw(snap.ptr.as_ptr(), &snap.model)
    }

    /// Copies the whole state of `src` (same model) into `self`, in place (`mj_copyData`).
    pub fn copy_from<N: Deref<Target = Model>>(&mut self, src: &Data<N>) -> Result<()> {
        self.copy_raw(src.ptr.as_ptr(), &src.model)
    }

    fn copy_raw(&mut self, src: *const sys::mjData, src_model: &Model) -> Result<()> {
        if !self.model.same_as(src_model) {
            return Err(MjError::Engine {
                call: "mj_copyData",
                message: "source data belongs to another model".into(),
            });
        }
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: both datas belong to this model; dest is valid and exclusively borrowed, so
        // MuJoCo copies in place without allocating; errors are trapped.
        let rc = unsafe { sys::smal_copy_data(self.ptr.as_ptr(), self.model.raw(), src, &mut out) };
        if rc != 0 {
            return Err(self.after_error("mj_copyData"));
        }
        Ok(())
    }

    /// A new data with the same state and the same model handle.
    pub fn try_clone(&self) -> Result<Self>
    where
        M: Clone,
    {
        let mut d = Data::new(self.model.clone())?;
        d.copy_from(self)?;
        Ok(d)
    }

    /// Casts a ray from `pnt` along `vec` (world frame, m) against visible geoms, skipping body
    /// `exclude_body` (`mj_ray`). Static (world) geoms count when `include_static`.
    /// Returns the distance in units of `|vec|` and the geom hit, or `None`.
    pub fn ray(
        &self,
        pnt: [f64; 3],
        vec: [f64; 3],
        exclude_body: Option<usize>,
        include_static: bool,
    ) -> Option<(f64, usize)> {
        let mut geom: i32 = -1;
        let mut dist: f64 = -1.0;
        let exclude = exclude_body.map(|b| b as i32).unwrap_or(-1);
        // SAFETY: pnt and vec hold 3 values each; a null geomgroup skips group filtering; the
        // data is a valid data of this model; errors are trapped (none are expected).
        let rc = unsafe {
            sys::smal_ray(
                self.model.raw(),
                self.ptr.as_ptr(),
                pnt.as_ptr(),
                vec.as_ptr(),
                std::ptr::null(),
                include_static as u8,
                exclude,
                &mut geom,
                &mut dist,
            )
        };
        if rc != 0 || geom < 0 || dist < 0.0 {
            None
        } else {
            Some((dist, geom as usize))
        }
    }

    /// Casts a ray like [`Data::ray`], seeing only geoms whose group `g` has `geomgroup[g] != 0`
    /// (`mj_ray` with a geomgroup filter, shape (mjNGROUP = 6,)).
    /// Returns the distance in units of `|vec|` and the geom hit, or `None`.
    pub fn ray_group(
        &self,
        pnt: [f64; 3],
        vec: [f64; 3],
        geomgroup: &[u8; sys::mjNGROUP as usize],
        exclude_body: Option<usize>,
        include_static: bool,
    ) -> Option<(f64, usize)> {
        let mut geom: i32 = -1;
        let mut dist: f64 = -1.0;
        let exclude = exclude_body.map(|b| b as i32).unwrap_or(-1);
        // SAFETY: pnt and vec hold 3 values each, geomgroup mjNGROUP bytes; the data is a valid
        // data of this model; errors are trapped (none are expected).
        let rc = unsafe {
            sys::smal_ray(
                self.model.raw(),
                self.ptr.as_ptr(),
                pnt.as_ptr(),
                vec.as_ptr(),
                geomgroup.as_ptr(),
                include_static as u8,
                exclude,
                &mut geom,
                &mut dist,
            )
        };
        if rc != 0 || geom < 0 || dist < 0.0 {
            None
        } else {
            Some((dist, geom as usize))
        }
    }

    /// The geom pair (geom1, geom2) of each active contact, without allocating.
    pub fn contact_geoms(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        // SAFETY: contact holds at least ncon entries (ncon <= nconmax) while self is borrowed.
        let c = unsafe { slice(self.d().contact, self.ncon()) };
        c.iter().map(|c| (c.geom1 as usize, c.geom2 as usize))
    }

    /// Joint-space inertia matrix in MuJoCo's sparse form, shape (nM,); the diagonal entry of
    /// dof `j` is at `dof_madr()[j]` (`qM`, computed by `mj_forward` / `mj_step`).
    pub fn qm(&self) -> &[f64] {
        // SAFETY: qM holds nM values while self lives.
        unsafe { slice(self.d().qM, self.model.nm()) }
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.d().time
    }

    /// Sets the simulation time, s.
    pub fn set_time(&mut self, t: f64) {
        self.d_mut().time = t;
    }

    /// Writes the controls after checking length (nu) and finiteness.
    pub fn set_ctrl(&mut self, ctrl: &[f64]) -> Result<()> {
        let nu = self.model.nu();
        if ctrl.len() != nu {
            return Err(MjError::Length {
                what: "ctrl",
                expected: nu,
                got: ctrl.len(),
            });
        }
        if let Some((index, &value)) = ctrl.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(MjError::NonFinite {
                what: "ctrl",
                index,
                value,
            });
        }
        self.ctrl_mut().copy_from_slice(ctrl);
        Ok(())
    }

    /// MuJoCo's warning counters since the last reset.
    pub fn warnings(&self) -> WarningCounts {
        let w = &self.d().warning;
        WarningCounts {
            inertia: w[0].number,
            contact_full: w[1].number,
            constraint_full: w[2].number,
            vgeom_full: w[3].number,
            bad_qpos: w[4].number,
            bad_qvel: w[5].number,
            bad_qacc: w[6].number,
            bad_ctrl: w[7].number,
        }
    }

    /// Largest stack use so far, in mjtNums (`maxuse_stack`).
    pub fn maxuse_stack(&self) -> usize {
        self.d().maxuse_stack as usize
    }
    /// Largest number of contacts so far (`maxuse_con`).
    pub fn maxuse_con(&self) -> usize {
        self.d().maxuse_con as usize
    }
    /// Largest number of scalar constraints so far (`maxuse_efc`).
    pub fn maxuse_efc(&self) -> usize {
        self.d().maxuse_efc as usize
    }
    /// Number of active contacts (`ncon`).
    pub fn ncon(&self) -> usize {
        self.d().ncon as usize
    }
    /// Number of active scalar constraints (`nefc`).
    pub fn nefc(&self) -> usize {
        self.d().nefc as usize
    }

    /// The active contacts.
    pub fn contacts(&self) -> Vec<Contact> {
        // SAFETY: contact holds at least ncon entries (ncon <= nconmax).
        let c = unsafe { slice(self.d().contact, self.ncon()) };
        c.iter()
            .map(|c| Contact {
                geom1: c.geom1 as usize,
                geom2: c.geom2 as usize,
                dist: c.dist,
                pos: c.pos,
                frame: c.frame,
            })
            .collect()
    }

    /// Force and torque of contact `i` in its contact frame, normal first, shape (6,)
    /// (`mj_contactForce`).
    pub fn contact_force(&self, i: usize) -> Result<[f64; 6]> {
        let count = self.ncon();
        if i >= count {
            return Err(MjError::BadId {
                kind: "contact",
                id: i,
                count,
            });
        }
        let mut f = [0.0; 6];
        // SAFETY: i < ncon; f holds 6 values; a pure computation over valid arrays.
        unsafe {
            sys::mj_contactForce(
                self.model.raw(),
                self.ptr.as_ptr(),
                i as i32,
                f.as_mut_ptr(),
            )
        };
        Ok(f)
    }
}

/// Read-only and mutable slice accessors, with lengths taken from the model.
macro_rules! arrays {
    ($( $(#[$doc:meta])* $name:ident, $name_mut:ident, $field:ident, |$m:ident| $len:expr; )*) => {
        impl<M: Deref<Target = Model>> Data<M> {
            $(
                $(#[$doc])*
                pub fn $name(&self) -> &[f64] {
                    let $m = &*self.model;
                    let len = $len;
                    // SAFETY: the array holds `len` values (sizes as in mjxmacro.h) while self lives.
                    unsafe { slice(self.d().$field, len) }
                }
                $(#[$doc])*
                pub fn $name_mut(&mut self) -> &mut [f64] {
                    let $m = &*self.model;
                    let len = $len;
                    let p = self.d_mut().$field;
                    // SAFETY: as above, and &mut self gives exclusive access.
                    unsafe { slice_mut(p, len) }
                }
            )*
        }
    };
}

arrays! {
    /// Generalised positions (m, rad; free joints: position then quaternion), shape (nq,).
    qpos, qpos_mut, qpos, |m| m.nq();
    /// Generalised velocities (m/s, rad/s), shape (nv,).
    qvel, qvel_mut, qvel, |m| m.nv();
    /// Generalised accelerations, shape (nv,).
    qacc, qacc_mut, qacc, |m| m.nv();
    /// Warm start of the constraint solver (part of the state for bitwise replay), shape (nv,).
    qacc_warmstart, qacc_warmstart_mut, qacc_warmstart, |m| m.nv();
    /// Actuator controls, shape (nu,).
    ctrl, ctrl_mut, ctrl, |m| m.nu();
    /// Actuator activations, shape (na,).
    act, act_mut, act, |m| m.na();
    /// Applied generalised forces, shape (nv,).
    qfrc_applied, qfrc_applied_mut, qfrc_applied, |m| m.nv();
    /// Applied Cartesian force and torque per body, world frame, shape (nbody, 6).
    xfrc_applied, xfrc_applied_mut, xfrc_applied, |m| 6 * m.nbody();
    /// Body positions, world frame, m, shape (nbody, 3).
    xpos, xpos_mut, xpos, |m| 3 * m.nbody();
    /// Body orientations as quaternions (w, x, y, z), shape (nbody, 4).
    xquat, xquat_mut, xquat, |m| 4 * m.nbody();
    /// Body centre-of-mass positions, world frame, m, shape (nbody, 3).
    xipos, xipos_mut, xipos, |m| 3 * m.nbody();
    /// Centre of mass of each body's subtree, world frame, m, shape (nbody, 3).
    subtree_com, subtree_com_mut, subtree_com, |m| 3 * m.nbody();
    /// Geom positions, world frame, m, shape (ngeom, 3).
    geom_xpos, geom_xpos_mut, geom_xpos, |m| 3 * m.ngeom();
    /// Geom orientations as rotation matrices, world frame, shape (ngeom, 3, 3) row-major.
    geom_xmat, geom_xmat_mut, geom_xmat, |m| 9 * m.ngeom();
    /// Site positions, world frame, m, shape (nsite, 3).
    site_xpos, site_xpos_mut, site_xpos, |m| 3 * m.nsite();
    /// External (contact) force on each body, com-based [torque, force], shape (nbody, 6);
    /// filled only by [`Data::rne_post_constraint`].
    cfrc_ext, cfrc_ext_mut, cfrc_ext, |m| 6 * m.nbody();
    /// Sensor readings, shape (nsensordata,).
    sensordata, sensordata_mut, sensordata, |m| m.nsensordata();
    /// Actuator forces, shape (nu,).
    actuator_force, actuator_force_mut, actuator_force, |m| m.nu();
}

impl<M: Deref<Target = Model>> Drop for Data<M> {
    fn drop(&mut self) {
        // SAFETY: ptr came from mj_makeData and is freed once; the model is still alive (held
        // by self.model).
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) };
    }
}
