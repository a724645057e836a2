//! Wraps `mjModel`: loading from MJCF or URDF (a file or a [`Vfs`]), names, sizes and the
//! read-only arrays the environments need.

use super::validate::{self, Files};
use super::{init, last_error, slice, sys, MjError, Result, Vfs};
use std::collections::HashSet;
use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::Mutex;

/// Size of the error buffer handed to `mj_loadXML`.
const ERROR_BUF: usize = 1000;

/// MuJoCo object kinds with names (`mjtObj`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjType {
    /// `mjOBJ_BODY`
    Body,
    /// `mjOBJ_JOINT`
    Joint,
    /// `mjOBJ_GEOM`
    Geom,
    /// `mjOBJ_SITE`
    Site,
    /// `mjOBJ_ACTUATOR`
    Actuator,
    /// `mjOBJ_SENSOR`
    Sensor,
    /// `mjOBJ_KEY`
    Key,
    /// `mjOBJ_TENDON`
    Tendon,
}

impl ObjType {
    fn raw(self) -> i32 {
        use sys::mjtObj_ as o;
        (match self {
            ObjType::Body => o::mjOBJ_BODY,
            ObjType::Joint => o::mjOBJ_JOINT,
            ObjType::Geom => o::mjOBJ_GEOM,
            ObjType::Site => o::mjOBJ_SITE,
            ObjType::Actuator => o::mjOBJ_ACTUATOR,
            ObjType::Sensor => o::mjOBJ_SENSOR,
            ObjType::Key => o::mjOBJ_KEY,
            ObjType::Tendon => o::mjOBJ_TENDON,
        })
        .0 as i32
    }

    /// Lower-case name, for messages.
    pub fn label(self) -> &'static str {
        match self {
            ObjType::Body => "body",
            ObjType::Joint => "joint",
            ObjType::Geom => "geom",
            ObjType::Site => "site",
            ObjType::Actuator => "actuator",
            ObjType::Sensor => "sensor",
            ObjType::Key => "keyframe",
            ObjType::Tendon => "tendon",
        }
    }
}

/// Joint kinds (`mjtJoint`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointType {
    /// free joint: 7 qpos (position, quaternion), 6 dofs
    Free,
    /// ball joint: 4 qpos (quaternion), 3 dofs
    Ball,
    /// prismatic joint: 1 qpos (m), 1 dof
    Slide,
    /// revolute joint: 1 qpos (rad), 1 dof
    Hinge,
}

impl JointType {
    fn from_raw(v: i32) -> Self {
        match v {
            0 => JointType::Free,
            1 => JointType::Ball,
            2 => JointType::Slide,
            _ => JointType::Hinge,
        }
    }

    /// Number of qpos entries.
    pub fn nq(self) -> usize {
        match self {
            JointType::Free => 7,
            JointType::Ball => 4,
            _ => 1,
        }
    }

    /// Number of degrees of freedom (qvel entries).
    pub fn nv(self) -> usize {
        match self {
            JointType::Free => 6,
            JointType::Ball => 3,
            _ => 1,
        }
    }

    /// Lower-case name, as in MJCF.
    pub fn label(self) -> &'static str {
        match self {
            JointType::Free => "free",
            JointType::Ball => "ball",
            JointType::Slide => "slide",
            JointType::Hinge => "hinge",
        }
    }
}

/// Numerical integrators (`mjtIntegrator`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// semi-implicit Euler
    Euler,
    /// 4th-order Runge-Kutta
    Rk4,
    /// implicit in velocity
    Implicit,
}

impl Integrator {
    /// Name as in MJCF.
    pub fn label(self) -> &'static str {
        match self {
            Integrator::Euler => "Euler",
            Integrator::Rk4 => "RK4",
            Integrator::Implicit => "implicit",
        }
    }
}

/// One joint of a URDF file, as `urdf-rs` reads it (metadata MuJoCo drops).
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfJoint {
    /// joint name
    pub name: String,
    /// parent link name
    pub parent: String,
    /// child link name
    pub child: String,
    /// `revolute`, `continuous`, `prismatic`, `fixed`, `floating` or `planar`
    pub kind: String,
    /// position limits (rad or m), `[lower, upper]`
    pub limit: [f64; 2],
    /// effort limit (N·m or N)
    pub effort: f64,
    /// velocity limit (rad/s or m/s)
    pub velocity: f64,
}

/// The link tree and joint limits of a URDF file, read with `urdf-rs`.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfInfo {
    /// robot name
    pub robot: String,
    /// link names, in file order
    pub links: Vec<String>,
    /// joints, in file order
    pub joints: Vec<UrdfJoint>,
}

impl UrdfInfo {
    /// Reads the URDF file at `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let robot = urdf_rs::read_file(path).map_err(|e| MjError::Load {
            path: path.to_path_buf(),
            message: format!("URDF: {e}"),
        })?;
        Ok(Self::from_robot(robot))
    }

    /// Parses URDF text (for a file held in memory).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| MjError::Load {
            path: path.to_path_buf(),
            message: format!("URDF: {e}"),
        })?;
        Ok(Self::from_robot(robot))
    }

    fn from_robot(robot: urdf_rs::Robot) -> Self {
        let joints = robot
            .joints
            .iter()
            .map(|j| UrdfJoint {
                name: j.name.clone(),
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
                kind: format!("{:?}", j.joint_type).to_lowercase(),
                limit: [j.limit.lower, j.limit.upper],
                effort: j.limit.effort,
                velocity: j.limit.velocity,
            })
            .collect();
        UrdfInfo {
            robot: robot.name,
            links: robot.links.iter().map(|l| l.name.clone()).collect(),
            joints,
        }
    }

    /// The parent link of each link (`None` for the root), in `links` order.
    pub fn parents(&self) -> Vec<Option<String>> {
        self.links
            .iter()
            .map(|l| {
                self.joints
                    .iter()
                    .find(|j| &j.child == l)
                    .map(|j| j.parent.clone())
            })
            .collect()
    }
}

/// For a schema error of 2.2.2 about an element or attribute that a later MuJoCo added: which
/// one, and the first release that has it. `None` for any other error (a typo stays MuJoCo's
/// message alone).
fn too_new(message: &str) -> Option<String> {
    let later = "and smal runs MuJoCo 2.2.2; the file was written for a later MuJoCo: remove or \
                 replace it";
    if let Some(kw) = message
        .split("invalid keyword: '")
        .nth(1)
        .and_then(|r| r.split('\'').next())
    {
        let (_, map, version) = super::newer::NEWER_KEYWORDS
            .iter()
            .find(|(k, _, _)| *k == kw)?;
        return Some(format!(
            "the value `{kw}` ({map}) is too new: it came with MuJoCo {version}, {later}"
        ));
    }
    let element = message
        .split("Element '")
        .nth(1)
        .and_then(|r| r.split('\'').next())?;
    let attribute = message
        .split("unrecognized attribute: '")
        .nth(1)
        .and_then(|r| r.split('\'').next());
    if attribute.is_none() && !message.contains("unrecognized element") {
        return None;
    }
    let (_, _, version) = super::newer::NEWER
        .iter()
        .find(|(e, a, _)| *e == element && *a == attribute)?;
    let what = match attribute {
        Some(a) => format!("attribute `{a}` of <{element}>"),
        None => format!("element <{element}>"),
    };
    Some(format!(
        "the {what} is too new: it came with MuJoCo {version}, {later}"
    ))
}

/// The distinct lines of a warning log, in order, each with its count when it repeats
/// (`XML contains a 'NaN'. Please check it carefully. (3 times)`).
fn summarize_warnings(log: &str) -> Vec<String> {
    let mut seen: Vec<(&str, usize)> = Vec::new();
    for line in log.lines().map(str::trim).filter(|l| !l.is_empty()) {
        match seen.iter_mut().find(|(l, _)| *l == line) {
            Some((_, n)) => *n += 1,
            None => seen.push((line, 1)),
        }
    }
    seen.into_iter()
        .map(|(l, n)| {
            if n > 1 {
                format!("{l} ({n} times)")
            } else {
                l.to_string()
            }
        })
        .collect()
}

/// Prints each of a loaded model's warnings to stderr, once per model path and warning in this
/// process (every env loads the model again; one line each is enough).
fn print_warnings_once(display: &Path, warnings: &[String]) {
    static PRINTED: Mutex<Option<HashSet<(PathBuf, String)>>> = Mutex::new(None);
    if warnings.is_empty() {
        return;
    }
    let mut printed = PRINTED.lock().unwrap_or_else(|e| e.into_inner());
    let printed = printed.get_or_insert_with(HashSet::new);
    for w in warnings {
        if printed.insert((display.to_path_buf(), w.clone())) {
            eprintln!("smal: warning: {}: MuJoCo: {w}", display.display());
        }
    }
}

/// A compiled MuJoCo model (wraps `mjModel`). Read-only, `Send + Sync`: share one between envs.
pub struct Model {
    ptr: NonNull<sys::mjModel>,
    path: PathBuf,
    warnings: Vec<String>,
    urdf: Option<UrdfInfo>,
}

// SAFETY: every MuJoCo function treats mjModel as const (2.2.2 guide, "Multi-threading"); the
// wrapper gives out only shared references to its arrays, so sharing across threads is sound.
unsafe impl Send for Model {}
// SAFETY: as above; no method mutates the model through &self.
unsafe impl Sync for Model {}

fn is_urdf(path: &Path) -> bool {
    path.extension()
        .map(|e| e.eq_ignore_ascii_case("urdf"))
        .unwrap_or(false)
}

impl Model {
    /// Loads and compiles an MJCF or URDF file (`mj_loadXML`).
    ///
    /// The file, its includes and its meshes are checked first ([`MjError::Invalid`] names the
    /// file, element, attribute and value of a defect). Failure is then decided by the NULL
    /// return only; MuJoCo's warnings (the XML parser's and the compiler's) are kept in
    /// [`Model::warnings`] and printed once to stderr, or attached to the error when it fails.
    /// A URDF file is also read with `urdf-rs` (its link tree and joint limits are in
    /// [`Model::urdf`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        init()?;
        let path = path.as_ref();
        if path.is_dir() {
            return Err(MjError::Load {
                path: path.to_path_buf(),
                message: "is a directory, not a model file".into(),
            });
        }
        let cpath = CString::new(path.to_string_lossy().as_bytes()).map_err(|_| MjError::Load {
            path: path.to_path_buf(),
            message: "path contains a NUL byte".into(),
        })?;
        validate::check_model(&path.to_string_lossy(), path, Files::disk())?;
        // MuJoCo before urdf-rs, so its own message names what is wrong (missing file, mesh,
        // schema)
        let mut model = Self::load_raw(&cpath, std::ptr::null(), path)?;
        if is_urdf(path) {
            model.urdf = Some(UrdfInfo::read(path)?);
        }
        Ok(model)
    }

    /// Loads the file `name` from a virtual file system; `display` names it in messages.
    ///
    /// Checked first as [`Model::load`] checks, with files looked up in `vfs` before the disk
    /// (as MuJoCo looks them up).
    pub fn load_vfs(vfs: &Vfs, name: &str, display: impl AsRef<Path>) -> Result<Self> {
        init()?;
        let display = display.as_ref();
        let cname = CString::new(name).map_err(|_| MjError::Load {
            path: display.to_path_buf(),
            message: "name contains a NUL byte".into(),
        })?;
        validate::check_model(name, display, Files::vfs(vfs))?;
        Self::load_raw(&cname, vfs.as_ptr(), display)
    }

    /// Compiles MJCF (or URDF) text held in memory, through a one-file VFS.
    pub fn from_xml_str(name: &str, xml: &str) -> Result<Self> {
        let mut vfs = Vfs::new()?;
        vfs.add(name, xml.as_bytes())?;
        let mut model = Self::load_vfs(&vfs, name, name)?;
        if is_urdf(Path::new(name)) {
            model.urdf = Some(UrdfInfo::parse(Path::new(name), xml)?);
        }
        Ok(model)
    }

    fn load_raw(name: &CStr, vfs: *const sys::mjVFS, display: &Path) -> Result<Self> {
        let mut buf = [0 as c_char; ERROR_BUF];
        // SAFETY: name is NUL-terminated; vfs is null or a valid VFS; buf holds ERROR_BUF bytes.
        // mj_loadXML traps its own errors (it installs a handler around compilation), so it runs
        // without the error trap; smal_load_xml only collects its warnings.
        let raw =
            unsafe { sys::smal_load_xml(name.as_ptr(), vfs, buf.as_mut_ptr(), ERROR_BUF as i32) };
        // SAFETY: mj_loadXML NUL-terminates the buffer (it was zeroed, too).
        let message = unsafe { CStr::from_ptr(buf.as_ptr()) }
            .to_string_lossy()
            .trim()
            .to_string();
        // SAFETY: this thread's NUL-terminated load log, valid until its next smal_load_xml.
        let log = unsafe { CStr::from_ptr(sys::smal_load_warnings()) }
            .to_string_lossy()
            .into_owned();
        let mut warnings = summarize_warnings(&log);
        match NonNull::new(raw) {
            None => {
                let mut message = if message.is_empty() {
                    "MuJoCo could not compile the model".to_string()
                } else {
                    message
                };
                if let Some(why) = too_new(&message) {
                    message.push_str(&format!(" ({why})"));
                }
                if !warnings.is_empty() {
                    message.push_str(&format!(
                        " (MuJoCo warned while loading: {})",
                        warnings.join("; ")
                    ));
                }
                Err(MjError::Load {
                    path: display.to_path_buf(),
                    message,
                })
            }
            Some(ptr) => {
                if !message.is_empty() {
                    warnings.push(message);
                }
                print_warnings_once(display, &warnings);
                Ok(Model {
                    ptr,
                    path: display.to_path_buf(),
                    warnings,
                    urdf: None,
                })
            }
        }
    }

    /// A private copy of this model (guarded `mj_copyModel`).
    pub fn try_clone(&self) -> Result<Self> {
        let mut out: *mut sys::mjModel = std::ptr::null_mut();
        // SAFETY: the model is valid; a null dest makes MuJoCo allocate; errors are trapped.
        let rc = unsafe { sys::smal_copy_model(std::ptr::null_mut(), self.raw(), &mut out) };
        if rc != 0 {
            return Err(MjError::Engine {
                call: "mj_copyModel",
                message: last_error(),
            });
        }
        let ptr = NonNull::new(out).ok_or_else(|| MjError::Engine {
            call: "mj_copyModel",
            message: "allocation failed".into(),
        })?;
        Ok(Model {
            ptr,
            path: self.path.clone(),
            warnings: self.warnings.clone(),
            urdf: self.urdf.clone(),
        })
    }

    pub(crate) fn raw(&self) -> *const sys::mjModel {
        self.ptr.as_ptr()
    }

    fn m(&self) -> &sys::mjModel {
        // SAFETY: ptr is a valid model for the lifetime of self and never mutated.
        unsafe { self.ptr.as_ref() }
    }

    /// The file (or VFS name) the model was loaded from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The compiler's warnings from loading (empty when there were none).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Attaches URDF metadata (used when the URDF text was loaded from memory).
    pub fn set_urdf(&mut self, info: UrdfInfo) {
        self.urdf = Some(info);
    }

    /// The URDF link tree and joint limits, when the model was a URDF file.
    pub fn urdf(&self) -> Option<&UrdfInfo> {
        self.urdf.as_ref()
    }

    /// Number of generalised coordinates (`nq`).
    pub fn nq(&self) -> usize {
        self.m().nq as usize
    }
    /// Number of degrees of freedom (`nv`).
    pub fn nv(&self) -> usize {
        self.m().nv as usize
    }
    /// Number of actuators (`nu`).
    pub fn nu(&self) -> usize {
        self.m().nu as usize
    }
    /// Number of activation states (`na`).
    pub fn na(&self) -> usize {
        self.m().na as usize
    }
    /// Number of bodies, the world (body 0) included (`nbody`).
    pub fn nbody(&self) -> usize {
        self.m().nbody as usize
    }
    /// Number of joints (`njnt`).
    pub fn njnt(&self) -> usize {
        self.m().njnt as usize
    }
    /// Number of geoms (`ngeom`).
    pub fn ngeom(&self) -> usize {
        self.m().ngeom as usize
    }
    /// Number of sites (`nsite`).
    pub fn nsite(&self) -> usize {
        self.m().nsite as usize
    }
    /// Number of sensor data values (`nsensordata`).
    pub fn nsensordata(&self) -> usize {
        self.m().nsensordata as usize
    }
    /// Number of keyframes (`nkey`).
    pub fn nkey(&self) -> usize {
        self.m().nkey as usize
    }
    /// Number of mocap bodies (`nmocap`).
    pub fn nmocap(&self) -> usize {
        self.m().nmocap as usize
    }
    /// Stack size of each `mjData` in mjtNums (`nstack`, from `<size nstack=…>`).
    pub fn nstack(&self) -> usize {
        self.m().nstack as usize
    }
    /// Maximum number of contacts (`nconmax`).
    pub fn nconmax(&self) -> usize {
        self.m().nconmax as usize
    }
    /// Maximum number of scalar constraints (`njmax`).
    pub fn njmax(&self) -> usize {
        self.m().njmax as usize
    }
    /// Size in bytes of one `mjData`'s buffer, stack excluded (`nbuffer`).
    pub fn nbuffer(&self) -> usize {
        self.m().nbuffer as usize
    }

    /// Simulation timestep in s (`opt.timestep`).
    pub fn timestep(&self) -> f64 {
        self.m().opt.timestep
    }

    /// Numerical integrator (`opt.integrator`).
    pub fn integrator(&self) -> Integrator {
        match self.m().opt.integrator {
            1 => Integrator::Rk4,
            2 => Integrator::Implicit,
            _ => Integrator::Euler,
        }
    }

    /// Gravity, m/s², shape (3,).
    pub fn gravity(&self) -> [f64; 3] {
        self.m().opt.gravity
    }

    /// The model's name (`<mujoco model=…>`).
    pub fn model_name(&self) -> String {
        // SAFETY: names has nnames bytes; the model name is the first NUL-terminated entry.
        let names = unsafe { slice(self.m().names as *const u8, self.m().nnames as usize) };
        let end = names.iter().position(|&b| b == 0).unwrap_or(names.len());
        String::from_utf8_lossy(&names[..end]).into_owned()
    }

    fn count(&self, kind: ObjType) -> usize {
        match kind {
            ObjType::Body => self.nbody(),
            ObjType::Joint => self.njnt(),
            ObjType::Geom => self.ngeom(),
            ObjType::Site => self.nsite(),
            ObjType::Actuator => self.nu(),
            ObjType::Sensor => self.m().nsensor as usize,
            ObjType::Key => self.nkey(),
            ObjType::Tendon => self.ntendon(),
        }
    }

    /// The id of the object `name` of kind `kind` (`mj_name2id`).
    pub fn id(&self, kind: ObjType, name: &str) -> Result<usize> {
        let unknown = || MjError::UnknownName {
            kind: kind.label(),
            name: name.to_string(),
        };
        let cname = CString::new(name).map_err(|_| unknown())?;
        // SAFETY: the model is valid and cname NUL-terminated; a pure query, no error path.
        let id = unsafe { sys::mj_name2id(self.raw(), kind.raw(), cname.as_ptr()) };
        usize::try_from(id).map_err(|_| unknown())
    }

    /// The name of object `id` of kind `kind`, `None` if it is unnamed (`mj_id2name`).
    pub fn name(&self, kind: ObjType, id: usize) -> Result<Option<&str>> {
        let count = self.count(kind);
        if id >= count {
            return Err(MjError::BadId {
                kind: kind.label(),
                id,
                count,
            });
        }
        // SAFETY: id is in range; the returned pointer (or NULL) lives in the model's names.
        let p = unsafe { sys::mj_id2name(self.raw(), kind.raw(), id as i32) };
        if p.is_null() {
            return Ok(None);
        }
        // SAFETY: non-null names are NUL-terminated and live as long as the model.
        let s = unsafe { CStr::from_ptr(p) }.to_str().ok();
        Ok(s.filter(|s| !s.is_empty()))
    }

    /// The name of object `id`, or `"<kind> <id>"` when it is unnamed.
    pub fn label(&self, kind: ObjType, id: usize) -> String {
        match self.name(kind, id) {
            Ok(Some(n)) => n.to_string(),
            _ => format!("{} {id}", kind.label()),
        }
    }

    /// Parent body of each body (world's parent is itself, 0), shape (nbody,).
    pub fn body_parentid(&self) -> &[i32] {
        // SAFETY: body_parentid holds nbody ints for the model's lifetime.
        unsafe { slice(self.m().body_parentid, self.nbody()) }
    }
    /// Mass of each body, kg, shape (nbody,).
    pub fn body_mass(&self) -> &[f64] {
        // SAFETY: body_mass holds nbody values.
        unsafe { slice(self.m().body_mass, self.nbody()) }
    }
    /// Number of joints of each body, shape (nbody,).
    pub fn body_jntnum(&self) -> &[i32] {
        // SAFETY: body_jntnum holds nbody ints.
        unsafe { slice(self.m().body_jntnum, self.nbody()) }
    }
    /// Kind of each joint, shape (njnt,).
    pub fn jnt_type(&self, j: usize) -> JointType {
        // SAFETY: jnt_type holds njnt ints.
        let t = unsafe { slice(self.m().jnt_type, self.njnt()) };
        JointType::from_raw(t[j])
    }
    /// Body of each joint, shape (njnt,).
    pub fn jnt_bodyid(&self) -> &[i32] {
        // SAFETY: jnt_bodyid holds njnt ints.
        unsafe { slice(self.m().jnt_bodyid, self.njnt()) }
    }
    /// First qpos address of each joint, shape (njnt,).
    pub fn jnt_qposadr(&self) -> &[i32] {
        // SAFETY: jnt_qposadr holds njnt ints.
        unsafe { slice(self.m().jnt_qposadr, self.njnt()) }
    }
    /// First dof (qvel) address of each joint, shape (njnt,).
    pub fn jnt_dofadr(&self) -> &[i32] {
        // SAFETY: jnt_dofadr holds njnt ints.
        unsafe { slice(self.m().jnt_dofadr, self.njnt()) }
    }
    /// Whether each joint is limited, shape (njnt,).
    pub fn jnt_limited(&self) -> &[u8] {
        // SAFETY: jnt_limited holds njnt bytes.
        unsafe { slice(self.m().jnt_limited, self.njnt()) }
    }
    /// Joint limits (rad or m), shape (njnt, 2) flattened.
    pub fn jnt_range(&self) -> &[f64] {
        // SAFETY: jnt_range holds njnt x 2 values.
        unsafe { slice(self.m().jnt_range, 2 * self.njnt()) }
    }
    /// Transmission kind of each actuator (0 = joint), shape (nu,).
    pub fn actuator_trntype(&self) -> &[i32] {
        // SAFETY: actuator_trntype holds nu ints.
        unsafe { slice(self.m().actuator_trntype, self.nu()) }
    }
    /// Transmission target ids of each actuator (joint id first), shape (nu, 2) flattened.
    pub fn actuator_trnid(&self) -> &[i32] {
        // SAFETY: actuator_trnid holds nu x 2 ints.
        unsafe { slice(self.m().actuator_trnid, 2 * self.nu()) }
    }
    /// Gear of each actuator, shape (nu, 6) flattened.
    pub fn actuator_gear(&self) -> &[f64] {
        // SAFETY: actuator_gear holds nu x 6 values.
        unsafe { slice(self.m().actuator_gear, 6 * self.nu()) }
    }
    /// Whether each actuator's control is clamped, shape (nu,).
    pub fn actuator_ctrllimited(&self) -> &[u8] {
        // SAFETY: actuator_ctrllimited holds nu bytes.
        unsafe { slice(self.m().actuator_ctrllimited, self.nu()) }
    }
    /// Control range of each actuator, shape (nu, 2) flattened.
    pub fn actuator_ctrlrange(&self) -> &[f64] {
        // SAFETY: actuator_ctrlrange holds nu x 2 values.
        unsafe { slice(self.m().actuator_ctrlrange, 2 * self.nu()) }
    }
    /// Body of each geom, shape (ngeom,).
    pub fn geom_bodyid(&self) -> &[i32] {
        // SAFETY: geom_bodyid holds ngeom ints.
        unsafe { slice(self.m().geom_bodyid, self.ngeom()) }
    }
    /// Reference configuration, shape (nq,).
    pub fn qpos0(&self) -> &[f64] {
        // SAFETY: qpos0 holds nq values.
        unsafe { slice(self.m().qpos0, self.nq()) }
    }
    /// Keyframe positions, shape (nkey, nq) flattened.
    pub fn key_qpos(&self) -> &[f64] {
        // SAFETY: key_qpos holds nkey x nq values.
        unsafe { slice(self.m().key_qpos, self.nkey() * self.nq()) }
    }
    /// Keyframe velocities, shape (nkey, nv) flattened.
    pub fn key_qvel(&self) -> &[f64] {
        // SAFETY: key_qvel holds nkey x nv values.
        unsafe { slice(self.m().key_qvel, self.nkey() * self.nv()) }
    }
    /// Keyframe activations, shape (nkey, na) flattened.
    pub fn key_act(&self) -> &[f64] {
        // SAFETY: key_act holds nkey x na values.
        unsafe { slice(self.m().key_act, self.nkey() * self.na()) }
    }

    /// Number of entries of the joint-space inertia matrix in sparse form (`nM`).
    pub fn nm(&self) -> usize {
        self.m().nM as usize
    }
    /// Address of each dof's diagonal entry in `qM`, shape (nv,) (`dof_Madr`).
    pub fn dof_madr(&self) -> &[i32] {
        // SAFETY: dof_Madr holds nv ints for the model's lifetime.
        unsafe { slice(self.m().dof_Madr, self.nv()) }
    }
    /// Diagonal inertia of each body in its inertial frame, kg·m², shape (nbody, 3) flattened.
    pub fn body_inertia(&self) -> &[f64] {
        // SAFETY: body_inertia holds nbody x 3 values.
        unsafe { slice(self.m().body_inertia, 3 * self.nbody()) }
    }
    /// Centre of mass of each body in its body frame, m, shape (nbody, 3) flattened.
    pub fn body_ipos(&self) -> &[f64] {
        // SAFETY: body_ipos holds nbody x 3 values.
        unsafe { slice(self.m().body_ipos, 3 * self.nbody()) }
    }
    /// Visual group of each geom (0..6, used by `mj_ray`'s filter), shape (ngeom,).
    pub fn geom_group(&self) -> &[i32] {
        // SAFETY: geom_group holds ngeom ints.
        unsafe { slice(self.m().geom_group, self.ngeom()) }
    }
    /// Colour of each geom, rgba in [0, 1], shape (ngeom, 4) flattened.
    pub fn geom_rgba(&self) -> &[f32] {
        // SAFETY: geom_rgba holds ngeom x 4 floats.
        unsafe { slice(self.m().geom_rgba, 4 * self.ngeom()) }
    }
    /// Number of heightfields (`nhfield`).
    pub fn nhfield(&self) -> usize {
        self.m().nhfield as usize
    }
    /// Rows (along y) and columns (along x) of heightfield `h`; `None` when `h >= nhfield`.
    pub fn hfield_shape(&self, h: usize) -> Option<(usize, usize)> {
        if h >= self.nhfield() {
            return None;
        }
        // SAFETY: hfield_nrow and hfield_ncol hold nhfield ints; h is in range.
        let (r, c) = unsafe {
            (
                slice(self.m().hfield_nrow, self.nhfield())[h],
                slice(self.m().hfield_ncol, self.nhfield())[h],
            )
        };
        Some((r as usize, c as usize))
    }
    /// Size of heightfield `h`: (x half, y half, z top, z bottom), m; `None` when out of range.
    pub fn hfield_size(&self, h: usize) -> Option<[f64; 4]> {
        if h >= self.nhfield() {
            return None;
        }
        // SAFETY: hfield_size holds nhfield x 4 values; h is in range.
        let s = unsafe { slice(self.m().hfield_size, 4 * self.nhfield()) };
        Some([s[4 * h], s[4 * h + 1], s[4 * h + 2], s[4 * h + 3]])
    }
    /// Elevations of heightfield `h` in [0, 1] (times z top), shape (nrow, ncol) row-major;
    /// `None` when out of range.
    pub fn hfield_data(&self, h: usize) -> Option<&[f32]> {
        let (r, c) = self.hfield_shape(h)?;
        // SAFETY: hfield_adr holds nhfield ints; hfield_data holds nhfielddata floats, of which
        // heightfield h owns nrow x ncol from its address (sizes as in mjmodel.h).
        unsafe {
            let adr = slice(self.m().hfield_adr, self.nhfield())[h] as usize;
            let all = slice(self.m().hfield_data, self.m().nhfielddata as usize);
            all.get(adr..adr + r * c)
        }
    }
    /// Mutable elevations of heightfield `h`, shape (nrow, ncol) row-major; `None` when out of
    /// range. Needs `&mut self`: write on a private copy ([`Model::try_clone`]) that no
    /// [`Data`](super::Data) is stepping on another thread; the values are read at the next
    /// collision or ray.
    pub fn hfield_data_mut(&mut self, h: usize) -> Option<&mut [f32]> {
        let (r, c) = self.hfield_shape(h)?;
        // SAFETY: as in hfield_data; &mut self gives exclusive access to the model's arrays.
        unsafe {
            let m = self.ptr.as_mut();
            let adr = slice(m.hfield_adr, m.nhfield as usize)[h] as usize;
            let all = super::slice_mut(m.hfield_data, m.nhfielddata as usize);
            all.get_mut(adr..adr + r * c)
        }
    }

    /// Kind of each geom (`mjtGeom`: 0 plane, 2 sphere, 3 capsule, 4 ellipsoid, 5 cylinder,
    /// 6 box, 7 mesh), shape (ngeom,); one geom's as a [`GeomType`](super::GeomType):
    /// [`Model::geom_type`].
    pub fn geom_types(&self) -> &[i32] {
        // SAFETY: geom_type holds ngeom ints.
        unsafe { slice(self.m().geom_type, self.ngeom()) }
    }
    /// Contact type bits of each geom, shape (ngeom,).
    pub fn geom_contype(&self) -> &[i32] {
        // SAFETY: geom_contype holds ngeom ints.
        unsafe { slice(self.m().geom_contype, self.ngeom()) }
    }
    /// Contact affinity bits of each geom, shape (ngeom,).
    pub fn geom_conaffinity(&self) -> &[i32] {
        // SAFETY: geom_conaffinity holds ngeom ints.
        unsafe { slice(self.m().geom_conaffinity, self.ngeom()) }
    }
    /// Vertices of mesh `k` in its geom's frame, m, shape (nvert, 3) flattened; `None` when
    /// `k >= nmesh`.
    pub fn mesh_vertices(&self, k: usize) -> Option<&[f32]> {
        if k >= self.nmesh() {
            return None;
        }
        // SAFETY: mesh_vertadr and mesh_vertnum hold nmesh ints; mesh_vert holds nmeshvert x 3
        // floats, of which mesh k owns vertnum x 3 from its address (sizes as in mjmodel.h).
        unsafe {
            let adr = slice(self.m().mesh_vertadr, self.nmesh())[k] as usize;
            let num = slice(self.m().mesh_vertnum, self.nmesh())[k] as usize;
            let all = slice(self.m().mesh_vert, 3 * self.m().nmeshvert as usize);
            all.get(3 * adr..3 * (adr + num))
        }
    }
    /// Joint axes in the body frame, shape (njnt, 3) flattened.
    pub fn jnt_axis(&self) -> &[f64] {
        // SAFETY: jnt_axis holds njnt x 3 values.
        unsafe { slice(self.m().jnt_axis, 3 * self.njnt()) }
    }
    /// Body orientations relative to the parent body (w, x, y, z), shape (nbody, 4) flattened.
    pub fn body_quat(&self) -> &[f64] {
        // SAFETY: body_quat holds nbody x 4 values.
        unsafe { slice(self.m().body_quat, 4 * self.nbody()) }
    }
    /// Number of tendons (`ntendon`).
    pub fn ntendon(&self) -> usize {
        self.m().ntendon as usize
    }
    /// The path of tendon `t`: (wrap kind, object id) per element, kind as `mjtWrap` (1 joint,
    /// 2 pulley, 3 site, 4 sphere geom, 5 cylinder geom); empty when `t >= ntendon`.
    pub fn tendon_wraps(&self, t: usize) -> Vec<(i32, i32)> {
        if t >= self.ntendon() {
            return Vec::new();
        }
        let nwrap = self.m().nwrap as usize;
        // SAFETY: tendon_adr and tendon_num hold ntendon ints; wrap_type and wrap_objid hold
        // nwrap ints (sizes as in mjmodel.h).
        unsafe {
            let adr = slice(self.m().tendon_adr, self.ntendon())[t] as usize;
            let num = slice(self.m().tendon_num, self.ntendon())[t] as usize;
            let kind = slice(self.m().wrap_type, nwrap);
            let obj = slice(self.m().wrap_objid, nwrap);
            (adr..(adr + num).min(nwrap))
                .map(|w| (kind[w], obj[w]))
                .collect()
        }
    }
    /// Body of each site, shape (nsite,).
    pub fn site_bodyid(&self) -> &[i32] {
        // SAFETY: site_bodyid holds nsite ints.
        unsafe { slice(self.m().site_bodyid, self.nsite()) }
    }

    /// Whether `other` is this very model (same `mjModel`).
    pub fn same_as(&self, other: &Model) -> bool {
        self.ptr == other.ptr
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: ptr was returned by mj_loadXML/mj_copyModel and is freed exactly once; every
        // Data borrows or owns a handle to this Model, so none outlives it.
        unsafe { sys::mj_deleteModel(self.ptr.as_ptr()) };
    }
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("path", &self.path)
            .field("nq", &self.nq())
            .field("nv", &self.nv())
            .field("nu", &self.nu())
            .field("nbody", &self.nbody())
            .finish()
    }
}
