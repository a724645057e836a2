//! URDF robots made trainable: a URDF file (read with `urdf-rs`) becomes an MJCF model with
//! actuators, a ground plane and a start pose that clears the ground, compiled by MuJoCo 2.2.2.
//!
//! MuJoCo 2.2.2 reads URDF itself, but what it makes cannot be trained: no actuators
//! (`effort` is ignored), the base welded to the world and merged into it, mesh paths cut to
//! their file name, and zero-inertia links refused. So smal writes the MJCF itself
//! ([`Urdf::mjcf`]) and compiles that; the rules, each with its constant:
//!
//! - **Bodies**: one body per link, nested along the joints, named after the link; a joint's
//!   origin is its child body's pose. Fixed joints weld the child to its parent (kept as a body,
//!   not merged).
//! - **Joints**: `revolute` → hinge with its limits (unlimited when the file gives none, or
//!   `lower = upper = 0`), `continuous` → unlimited hinge, `prismatic`
//!   → slide, `planar` → two slides and a hinge about the axis (`<name>_x`, `<name>_y`,
//!   `<name>_rot`), `spherical` → ball (not actuated), `floating` → free joint (only from the
//!   root); `<dynamics damping friction>` → damping and frictionloss; `<mimic>` → a joint
//!   equality constraint (the mimic joint is not actuated).
//! - **Actuators**: one motor per actuated joint (hinge, slide), named after the joint, gear =
//!   `<limit effort>` (N·m or N), ctrlrange [−1, 1]; a joint without an effort gets
//!   `default_effort` ([`DEFAULT_EFFORT`] unless the sidecar says otherwise).
//! - **Floating base**: `floating_base` (sidecar) decides; by default the base floats (a free
//!   joint) unless the file fixes its root link to a link named `world` with a `fixed` joint.
//! - **Ground and start height**: a plane at z = 0 (`floor`); the robot is lifted so that its
//!   lowest collision point at the initial pose is [`START_CLEARANCE`] above it. Robot geoms
//!   touch the floor, not each other (contype 1, conaffinity 0, as Gymnasium's ant).
//! - **Inertia**: from `<inertial>` (the full tensor, rotated into the link frame;
//!   `balanceinertia` on). A moving link (one with a joint) whose mass is below [`MIN_MASS`] or
//!   whose diagonal inertia is below [`MIN_INERTIA`] gets those minimums, with a warning:
//!   MuJoCo refuses moving bodies without mass. Welded links may be massless.
//! - **Meshes**: `package://pkg/path` is found through the search path (sidecar
//!   `package_path`, then `ROS_PACKAGE_PATH`), then in a folder named `pkg` at or above the
//!   URDF file's folder, then as `path` below one of those folders; `file://` and plain paths
//!   are relative to the URDF file. Paths are resolved before MuJoCo sees them (2.2.2 drops the
//!   folder part of URDF mesh paths). Collision meshes must be STL, OBJ or MSH (what 2.2.2
//!   reads); visual meshes in other formats are left out with a warning.
//!
//! What it does not do: transmissions, gazebo tags, xacro (convert with `xacro` first); a
//! `<mujoco>` block (settings for MuJoCo's own URDF reader) is not used, with a warning.

use crate::mujoco::{Data, MjError, Model, Vfs};
use std::collections::{HashMap, HashSet};
use std::fmt::Write;
use std::path::{Component, Path, PathBuf};

/// Gear (N·m for hinges, N for slides) of a joint whose `<limit effort>` is absent or 0.
pub const DEFAULT_EFFORT: f64 = 10.0;
/// Height of the lowest collision point above the floor at the initial pose, m.
pub const START_CLEARANCE: f64 = 0.02;
/// Smallest mass of a moving link, kg (lighter links are raised to it, with a warning).
pub const MIN_MASS: f64 = 1e-3;
/// Smallest diagonal inertia of a moving link, kg·m² (smaller entries are raised to it).
pub const MIN_INERTIA: f64 = 1e-6;
/// Simulation timestep of a converted robot, s (MuJoCo's default).
pub const TIMESTEP: f64 = 0.002;

/// Errors of URDF conversion.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// The file cannot be read or is not URDF that `urdf-rs` understands.
    #[error("{path}: cannot read the URDF: {message}")]
    Read {
        /// the URDF file
        path: PathBuf,
        /// what the reader said
        message: String,
    },
    /// A mesh file that none of the places it may be in holds.
    #[error("{path}: link {link:?}: mesh {uri:?} not found; looked for {tried}")]
    MeshNotFound {
        /// the URDF file
        path: PathBuf,
        /// the link whose geometry names it
        link: String,
        /// the file name as written
        uri: String,
        /// the candidate files, comma-separated
        tried: String,
    },
    /// A collision mesh MuJoCo 2.2.2 cannot read.
    #[error("{path}: link {link:?}: collision mesh {file}: {problem}")]
    Mesh {
        /// the URDF file
        path: PathBuf,
        /// the link
        link: String,
        /// the mesh file
        file: PathBuf,
        /// what is wrong
        problem: String,
    },
    /// A joint that cannot become a MuJoCo joint as written.
    #[error("{path}: joint {joint:?}: {problem}")]
    Joint {
        /// the URDF file
        path: PathBuf,
        /// the joint
        joint: String,
        /// what is wrong
        problem: String,
    },
    /// MuJoCo refused the converted model, or a check before it did.
    #[error(transparent)]
    Mujoco(#[from] MjError),
}

/// Result type of URDF conversion.
pub type Result<T> = std::result::Result<T, UrdfError>;

/// What the sidecar says about a URDF robot.
#[derive(Clone, Debug, PartialEq)]
pub struct UrdfOptions {
    /// free-floating base; `None`: float unless the file fixes the root link to `world`
    pub floating_base: Option<bool>,
    /// folders searched for `package://` packages, before `ROS_PACKAGE_PATH`
    pub package_path: Vec<PathBuf>,
    /// gear of joints without an effort limit, N·m or N
    pub default_effort: f64,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions {
            floating_base: None,
            package_path: Vec::new(),
            default_effort: DEFAULT_EFFORT,
        }
    }
}

/// One geom of a link.
#[derive(Clone, Debug)]
struct Geom {
    /// `type="…" size="…"` or `type="mesh" mesh="…"`
    shape: String,
    /// pose in the link frame: pos, quat (w, x, y, z)
    pos: [f64; 3],
    quat: [f64; 4],
    /// collision (else visual)
    collision: bool,
    rgba: Option<[f64; 4]>,
}

/// One MuJoCo joint made from a URDF joint.
#[derive(Clone, Debug)]
struct MjJoint {
    name: String,
    kind: &'static str,
    axis: [f64; 3],
    range: Option<[f64; 2]>,
    damping: f64,
    frictionloss: f64,
    /// gear of its motor; `None`: not actuated
    gear: Option<f64>,
}

/// A link as a body.
#[derive(Clone, Debug)]
struct Body {
    name: String,
    pos: [f64; 3],
    quat: [f64; 4],
    joints: Vec<MjJoint>,
    /// `pos`, mass, full inertia (ixx iyy izz ixy ixz iyz) in the body frame; `None`: massless
    inertial: Option<([f64; 3], f64, [f64; 6])>,
    geoms: Vec<Geom>,
    children: Vec<Body>,
}

/// A mesh asset: its resolved file and scale.
#[derive(Clone, Debug, PartialEq)]
struct MeshAsset {
    name: String,
    file: PathBuf,
    scale: [f64; 3],
}

/// A URDF robot, converted: everything the MJCF needs, before the start height is known.
#[derive(Clone, Debug)]
pub struct Urdf {
    /// the URDF file
    path: PathBuf,
    robot: String,
    /// the bodies under the world (one, unless the `world` link has several children)
    roots: Vec<Body>,
    meshes: Vec<MeshAsset>,
    /// (mimic joint, leader, multiplier, offset)
    mimics: Vec<(String, String, f64, f64)>,
    floating: bool,
    warnings: Vec<String>,
}

/// How mesh files are named in the MJCF text.
#[derive(Clone, Copy, Debug)]
pub enum MeshPaths<'a> {
    /// absolute paths (for loading from memory)
    Absolute,
    /// relative to this folder where possible (for a file a user edits)
    RelativeTo(&'a Path),
}

/// A URDF robot compiled by MuJoCo.
pub struct Built {
    /// the compiled model (its path: the URDF file)
    pub model: Model,
    /// the conversion
    pub urdf: Urdf,
    /// the root's height above its URDF pose, m (so the robot clears the floor)
    pub lift: f64,
}

impl Built {
    /// The MJCF text of the compiled model, mesh files named as `paths` says.
    pub fn mjcf(&self, paths: MeshPaths) -> String {
        self.urdf.mjcf(self.lift, paths)
    }
}

/// Converts and compiles the URDF file `path` holding `text`: once at its own pose to find the
/// lowest collision point, then lifted so it clears the floor by [`START_CLEARANCE`].
pub fn build(path: &Path, text: &str, opts: &UrdfOptions) -> Result<Built> {
    let mut urdf = Urdf::convert(path, text, opts)?;
    let first = urdf.compile(0.0)?;
    let low = match lowest_point(&first, 0)? {
        Some(z) => Some(z),
        None => {
            urdf.warnings.push(
                "no link has <collision> geometry: nothing touches the floor (the start height \
                 comes from the visual geometry)"
                    .into(),
            );
            lowest_point(&first, 1)?
        }
    };
    let lift = low.map_or(0.0, |z| START_CLEARANCE - z);
    drop(first);
    let model = urdf.compile(lift)?;
    Ok(Built { model, urdf, lift })
}

/// The lowest point of the robot's geoms in `group` (0: collision, 1: visual, as
/// [`Urdf::mjcf`] writes them; geoms of the world body aside) at the model's initial pose, m;
/// `None` when it has none.
pub fn lowest_point(model: &Model, group: i32) -> Result<Option<f64>> {
    let mut data = Data::new(model)?;
    data.forward()?;
    let (xpos, xmat) = (data.geom_xpos(), data.geom_xmat());
    let (kind, size, body) = (model.geom_types(), model.geom_size(), model.geom_bodyid());
    let mut low: Option<f64> = None;
    for g in 0..model.ngeom() {
        if body[g] == 0 || model.geom_group()[g] != group {
            continue;
        }
        let z = xpos[3 * g + 2];
        let s = &size[3 * g..3 * g + 3];
        // row 2 of the geom's rotation: the world z of each local axis
        let r = [xmat[9 * g + 6], xmat[9 * g + 7], xmat[9 * g + 8]];
        let bottom = match kind[g] {
            2 => z - s[0],
            3 => z - s[1] * r[2].abs() - s[0],
            4 => z - ((s[0] * r[0]).powi(2) + (s[1] * r[1]).powi(2) + (s[2] * r[2]).powi(2)).sqrt(),
            5 => z - s[1] * r[2].abs() - s[0] * (1.0 - r[2] * r[2]).max(0.0).sqrt(),
            6 => z - s[0] * r[0].abs() - s[1] * r[1].abs() - s[2] * r[2].abs(),
            7 => {
                let verts = usize::try_from(model.geom_dataid()[g])
                    .ok()
                    .and_then(|m| model.mesh_vertices(m))
                    .unwrap_or(&[]);
                verts
                    .chunks_exact(3)
                    .map(|v| z + r[0] * v[0] as f64 + r[1] * v[1] as f64 + r[2] * v[2] as f64)
                    .fold(f64::INFINITY, f64::min)
            }
            _ => continue,
        };
        if bottom.is_finite() {
            low = Some(low.map_or(bottom, |l: f64| l.min(bottom)));
        }
    }
    Ok(low)
}

/// Quaternion (w, x, y, z) of URDF roll-pitch-yaw (fixed axes x, y, z: R = Rz·Ry·Rx).
fn rpy_quat(rpy: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (rpy[0] / 2.0).sin_cos();
    let (sp, cp) = (rpy[1] / 2.0).sin_cos();
    let (sy, cy) = (rpy[2] / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Rotation matrix (row-major) of URDF roll-pitch-yaw.
fn rpy_mat(rpy: [f64; 3]) -> [[f64; 3]; 3] {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

/// The inertia tensor given in a frame rotated by `rpy`, expressed in the link frame:
/// R·I·Rᵀ, as (ixx, iyy, izz, ixy, ixz, iyz), kg·m².
fn rotate_inertia(i: &urdf_rs::Inertia, rpy: [f64; 3]) -> [f64; 6] {
    let m = [
        [i.ixx, i.ixy, i.ixz],
        [i.ixy, i.iyy, i.iyz],
        [i.ixz, i.iyz, i.izz],
    ];
    let r = rpy_mat(rpy);
    let mut out = [[0.0; 3]; 3];
    for (a, row) in out.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate() {
            *v = (0..3)
                .flat_map(|k| (0..3).map(move |l| (k, l)))
                .map(|(k, l)| r[a][k] * m[k][l] * r[b][l])
                .sum();
        }
    }
    [
        out[0][0], out[1][1], out[2][2], out[0][1], out[0][2], out[1][2],
    ]
}

/// Two unit vectors spanning the plane perpendicular to the unit vector `n`.
fn plane_axes(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let t = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let norm = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let u = norm(cross(n, t));
    (u, norm(cross(n, u)))
}

/// The folder of a file (`""` → `.`).
fn folder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The folders `ROS_PACKAGE_PATH` lists.
fn ros_package_path() -> Vec<PathBuf> {
    std::env::var_os("ROS_PACKAGE_PATH")
        .map(|v| std::env::split_paths(&v).collect())
        .unwrap_or_default()
}

/// Where a mesh file named `uri` in the URDF at `urdf` may be, in the order tried.
fn mesh_candidates(uri: &str, urdf: &Path, search: &[PathBuf]) -> Vec<PathBuf> {
    let base = folder(urdf);
    if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, rel) = rest.split_once('/').unwrap_or((rest, ""));
        let mut out = Vec::new();
        for dir in search {
            out.push(dir.join(pkg).join(rel));
            if dir.file_name().is_some_and(|n| n == pkg) {
                out.push(dir.join(rel));
            }
        }
        let abs = std::fs::canonicalize(&base).unwrap_or(base);
        let ancestors: Vec<&Path> = abs.ancestors().collect();
        for a in &ancestors {
            if a.file_name().is_some_and(|n| n == pkg) {
                out.push(a.join(rel));
            }
        }
        for a in &ancestors {
            out.push(a.join(pkg).join(rel));
        }
        for a in &ancestors {
            out.push(a.join(rel));
        }
        out.dedup();
        out
    } else if let Some(abs) = uri.strip_prefix("file://") {
        let p = Path::new(abs);
        vec![if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }]
    } else {
        let p = Path::new(uri);
        vec![if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        }]
    }
}

/// `path` relative to the folder `base` (both made absolute), or `path` itself when they share
/// no prefix.
fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (p, b) = (abs(path), abs(base));
    let pc: Vec<Component> = p.components().collect();
    let bc: Vec<Component> = b.components().collect();
    let common = pc.iter().zip(&bc).take_while(|(x, y)| x == y).count();
    if common <= 1 {
        return p;
    }
    let mut out = PathBuf::new();
    for _ in common..bc.len() {
        out.push("..");
    }
    for c in &pc[common..] {
        out.push(c.as_os_str());
    }
    out
}

/// XML attribute text with `&`, `<`, `>` and `"` escaped.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Numbers separated by spaces, in Rust's shortest round-trip form.
fn nums(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl Urdf {
    /// Converts URDF text; `path` is the file (meshes are found relative to it, errors name it).
    pub fn convert(path: &Path, text: &str, opts: &UrdfOptions) -> Result<Self> {
        // the URDF checks before MuJoCo's (names, joint types, numbers, limits, one tree of
        // links), each defect with its own message at its line of the user's file
        crate::mujoco::check_urdf_text(path, text)?;
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut urdf = Converter::new(path, &robot, opts).run()?;
        if text.contains("<mujoco") {
            urdf.warnings.push(
                "the <mujoco> block is for MuJoCo's own URDF reader and is not used: smal writes \
                 the MJCF itself (edit the output of smal models urdf instead)"
                    .into(),
            );
        }
        Ok(urdf)
    }

    /// Whether the base floats (a free joint on the root body).
    pub fn floating(&self) -> bool {
        self.floating
    }

    /// What the conversion changed or left out, one line each (massless links raised to the
    /// minimum, visual meshes skipped).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The MJCF text with the root bodies lifted by `lift` m.
    pub fn mjcf(&self, lift: f64, paths: MeshPaths) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "<mujoco model=\"{}\">", esc(&self.robot));
        let _ = writeln!(
            s,
            "  <!-- made by smal from {} (smal models urdf); src/urdf/mod.rs lists the rules -->",
            esc(&self.path.display().to_string()).replace("--", "- -")
        );
        let _ = writeln!(
            s,
            "  <compiler angle=\"radian\" inertiafromgeom=\"false\" balanceinertia=\"true\"/>"
        );
        let _ = writeln!(s, "  <option timestep=\"{TIMESTEP}\"/>");
        if !self.meshes.is_empty() {
            let _ = writeln!(s, "  <asset>");
            for m in &self.meshes {
                let file = match paths {
                    MeshPaths::Absolute => m.file.clone(),
                    MeshPaths::RelativeTo(dir) => relative_to(&m.file, dir),
                };
                let scale = if m.scale == [1.0; 3] {
                    String::new()
                } else {
                    format!(" scale=\"{}\"", nums(&m.scale))
                };
                let _ = writeln!(
                    s,
                    "    <mesh name=\"{}\" file=\"{}\"{scale}/>",
                    esc(&m.name),
                    esc(&file.to_string_lossy())
                );
            }
            let _ = writeln!(s, "  </asset>");
        }
        let _ = writeln!(s, "  <worldbody>");
        let _ = writeln!(
            s,
            "    <light name=\"sun\" pos=\"0 0 4\" dir=\"0 0 -1\" directional=\"true\"/>"
        );
        let _ = writeln!(
            s,
            "    <geom name=\"floor\" type=\"plane\" size=\"40 40 0.1\" contype=\"1\" \
             conaffinity=\"1\" condim=\"3\" friction=\"1 0.5 0.5\" rgba=\"0.8 0.8 0.8 1\"/>"
        );
        let mut names = HashSet::new();
        for root in &self.roots {
            let mut lifted = root.clone();
            lifted.pos[2] += lift;
            write_body(&mut s, &lifted, 2, &mut names);
        }
        let _ = writeln!(s, "  </worldbody>");
        if !self.mimics.is_empty() {
            let _ = writeln!(s, "  <equality>");
            for (joint, leader, mult, offset) in &self.mimics {
                let _ = writeln!(
                    s,
                    "    <joint joint1=\"{}\" joint2=\"{}\" polycoef=\"{offset} {mult} 0 0 0\"/>",
                    esc(joint),
                    esc(leader)
                );
            }
            let _ = writeln!(s, "  </equality>");
        }
        let mut motors = Vec::new();
        fn collect<'a>(b: &'a Body, out: &mut Vec<&'a MjJoint>) {
            out.extend(b.joints.iter().filter(|j| j.gear.is_some()));
            for c in &b.children {
                collect(c, out);
            }
        }
        for r in &self.roots {
            collect(r, &mut motors);
        }
        if !motors.is_empty() {
            let _ = writeln!(s, "  <actuator>");
            for j in motors {
                let _ = writeln!(
                    s,
                    "    <motor name=\"{n}\" joint=\"{n}\" gear=\"{}\" ctrllimited=\"true\" \
                     ctrlrange=\"-1 1\"/>",
                    j.gear.unwrap_or(1.0),
                    n = esc(&j.name)
                );
            }
            let _ = writeln!(s, "  </actuator>");
        }
        let _ = writeln!(s, "</mujoco>");
        s
    }

    /// Compiles the MJCF (root lifted by `lift` m) from memory; the model is named after the
    /// URDF file.
    fn compile(&self, lift: f64) -> Result<Model> {
        let xml = self.mjcf(lift, MeshPaths::Absolute);
        let mut vfs = Vfs::new()?;
        let stem = self
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "robot".into());
        let name = format!("{stem}.urdf.xml");
        vfs.add(&name, xml.as_bytes())?;
        Ok(Model::load_vfs(&vfs, &name, &self.path)?)
    }
}

/// Writes a body and its subtree at `depth` (two spaces each).
fn write_body(s: &mut String, b: &Body, depth: usize, names: &mut HashSet<String>) {
    let pad = "  ".repeat(depth);
    let quat = if b.quat == [1.0, 0.0, 0.0, 0.0] {
        String::new()
    } else {
        format!(" quat=\"{}\"", nums(&b.quat))
    };
    let _ = writeln!(
        s,
        "{pad}<body name=\"{}\" pos=\"{}\"{quat}>",
        esc(&b.name),
        nums(&b.pos)
    );
    for j in &b.joints {
        if j.kind == "free" {
            let _ = writeln!(s, "{pad}  <freejoint name=\"{}\"/>", esc(&j.name));
            continue;
        }
        let range = match j.range {
            Some(r) => format!(" limited=\"true\" range=\"{}\"", nums(&r)),
            None => " limited=\"false\"".into(),
        };
        let axis = if j.kind == "ball" {
            String::new()
        } else {
            format!(" axis=\"{}\"", nums(&j.axis))
        };
        let mut extra = String::new();
        if j.damping != 0.0 {
            let _ = write!(extra, " damping=\"{}\"", j.damping);
        }
        if j.frictionloss != 0.0 {
            let _ = write!(extra, " frictionloss=\"{}\"", j.frictionloss);
        }
        let _ = writeln!(
            s,
            "{pad}  <joint name=\"{}\" type=\"{}\"{axis}{range}{extra}/>",
            esc(&j.name),
            j.kind
        );
    }
    if let Some((pos, mass, i)) = b.inertial {
        let _ = writeln!(
            s,
            "{pad}  <inertial pos=\"{}\" mass=\"{mass}\" fullinertia=\"{}\"/>",
            nums(&pos),
            nums(&i)
        );
    }
    for (k, g) in b.geoms.iter().enumerate() {
        let base = format!(
            "{}_{}{k}",
            b.name,
            if g.collision { "collision" } else { "visual" }
        );
        let mut name = base.clone();
        let mut n = 1;
        while !names.insert(name.clone()) {
            name = format!("{base}_{n}");
            n += 1;
        }
        let quat = if g.quat == [1.0, 0.0, 0.0, 0.0] {
            String::new()
        } else {
            format!(" quat=\"{}\"", nums(&g.quat))
        };
        let contact = if g.collision {
            " group=\"0\" contype=\"1\" conaffinity=\"0\" condim=\"3\" friction=\"1 0.5 0.5\""
        } else {
            " group=\"1\" contype=\"0\" conaffinity=\"0\""
        };
        let rgba = g
            .rgba
            .map(|c| format!(" rgba=\"{}\"", nums(&c)))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{pad}  <geom name=\"{}\" {} pos=\"{}\"{quat}{contact}{rgba}/>",
            esc(&name),
            g.shape,
            nums(&g.pos)
        );
    }
    for c in &b.children {
        write_body(s, c, depth + 1, names);
    }
    let _ = writeln!(s, "{pad}</body>");
}

/// The state of one conversion.
struct Converter<'a> {
    path: &'a Path,
    robot: &'a urdf_rs::Robot,
    opts: &'a UrdfOptions,
    /// joints by parent link
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    /// folders searched for packages
    search: Vec<PathBuf>,
    meshes: Vec<MeshAsset>,
    /// mesh names in use
    mesh_names: HashSet<String>,
    mimics: Vec<(String, String, f64, f64)>,
    warnings: Vec<String>,
}

impl<'a> Converter<'a> {
    fn new(path: &'a Path, robot: &'a urdf_rs::Robot, opts: &'a UrdfOptions) -> Self {
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let mut search = opts.package_path.clone();
        search.extend(ros_package_path());
        Converter {
            path,
            robot,
            opts,
            children,
            search,
            meshes: Vec::new(),
            mesh_names: HashSet::new(),
            mimics: Vec::new(),
            warnings: Vec::new(),
        }
    }

    fn joint_err(&self, joint: &str, problem: String) -> UrdfError {
        UrdfError::Joint {
            path: self.path.to_path_buf(),
            joint: joint.to_string(),
            problem,
        }
    }

    fn run(mut self) -> Result<Urdf> {
        let robot = self.robot;
        let child_links: HashSet<&str> =
            robot.joints.iter().map(|j| j.child.link.as_str()).collect();
        // the tree check passed: exactly one root link
        let root = robot
            .links
            .iter()
            .find(|l| !child_links.contains(l.name.as_str()))
            .map(|l| l.name.as_str())
            .unwrap_or_default();
        let mut roots = Vec::new();
        let floating;
        if root == "world" {
            // the world link is MuJoCo's world: its joints attach the robot
            let attach = self.children.get("world").cloned().unwrap_or_default();
            let fixed = attach
                .iter()
                .all(|j| j.joint_type == urdf_rs::JointType::Fixed);
            floating = self.opts.floating_base.unwrap_or(!fixed);
            for j in attach {
                let free = floating
                    && matches!(
                        j.joint_type,
                        urdf_rs::JointType::Fixed | urdf_rs::JointType::Floating
                    );
                roots.push(self.body(j.child.link.as_str(), Some(j), free)?);
            }
        } else {
            floating = self.opts.floating_base.unwrap_or(true);
            roots.push(self.body(root, None, floating)?);
        }
        for (joint, leader, _, _) in &self.mimics {
            if !robot.joints.iter().any(|j| &j.name == leader) {
                return Err(self.joint_err(
                    joint,
                    format!("<mimic joint=\"{leader}\">: no joint has that name"),
                ));
            }
        }
        Ok(Urdf {
            path: self.path.to_path_buf(),
            robot: robot.name.clone(),
            roots,
            meshes: self.meshes,
            mimics: self.mimics,
            floating,
            warnings: self.warnings,
        })
    }

    /// The body of link `name`, attached by `joint` (`None` for the root); `free`: give it a
    /// free joint instead.
    fn body(&mut self, name: &str, joint: Option<&urdf_rs::Joint>, free: bool) -> Result<Body> {
        let robot = self.robot;
        let link = robot
            .links
            .iter()
            .find(|l| l.name == name)
            .expect("the tree check found every joint's links");
        let (pos, quat) = match joint {
            Some(j) => (j.origin.xyz.0, rpy_quat(j.origin.rpy.0)),
            None => ([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
        };
        let mut joints = Vec::new();
        if free {
            let taken = |n: &str| robot.joints.iter().any(|j| j.name == n);
            let mut jname = "floating_base".to_string();
            while taken(&jname) {
                jname.push('_');
            }
            joints.push(MjJoint {
                name: jname,
                kind: "free",
                axis: [0.0; 3],
                range: None,
                damping: 0.0,
                frictionloss: 0.0,
                gear: None,
            });
        } else if let Some(j) = joint {
            joints = self.joints(j)?;
        }
        let moving = !joints.is_empty();
        let inertial = self.inertial(link, moving);
        let mut geoms = Vec::new();
        for c in &link.collision {
            if let Some(g) = self.geom(link, &c.geometry, &c.origin, true, None)? {
                geoms.push(g);
            }
        }
        for v in &link.visual {
            let rgba = v.material.as_ref().and_then(|m| {
                m.color.as_ref().map(|c| c.rgba.0).or_else(|| {
                    robot
                        .materials
                        .iter()
                        .find(|rm| rm.name == m.name)
                        .and_then(|rm| rm.color.as_ref().map(|c| c.rgba.0))
                })
            });
            if let Some(g) = self.geom(link, &v.geometry, &v.origin, false, rgba)? {
                geoms.push(g);
            }
        }
        let mut children = Vec::new();
        let kids = self.children.get(name).cloned().unwrap_or_default();
        for j in kids {
            if j.joint_type == urdf_rs::JointType::Floating {
                return Err(self.joint_err(
                    &j.name,
                    format!(
                        "a floating joint below the root (parent link {:?}): MuJoCo allows free \
                         joints only on bodies attached to the world",
                        j.parent.link
                    ),
                ));
            }
            children.push(self.body(&j.child.link, Some(j), false)?);
        }
        Ok(Body {
            name: name.to_string(),
            pos,
            quat,
            joints,
            inertial,
            geoms,
            children,
        })
    }

    /// The MuJoCo joints of a URDF joint (none for `fixed`).
    fn joints(&mut self, j: &urdf_rs::Joint) -> Result<Vec<MjJoint>> {
        use urdf_rs::JointType as T;
        let a = j.axis.xyz.0;
        let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let needs_axis = !matches!(j.joint_type, T::Fixed | T::Floating | T::Spherical);
        if needs_axis && !(len.is_finite() && len > 1e-9) {
            return Err(self.joint_err(
                &j.name,
                format!("<axis xyz=\"{}\"> has no direction", nums(&a)),
            ));
        }
        let axis = if needs_axis {
            [a[0] / len, a[1] / len, a[2] / len]
        } else {
            [0.0, 0.0, 1.0]
        };
        let (damping, frictionloss) = j
            .dynamics
            .as_ref()
            .map(|d| (d.damping, d.friction))
            .unwrap_or((0.0, 0.0));
        for (what, v) in [("damping", damping), ("friction", frictionloss)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.joint_err(
                    &j.name,
                    format!("<dynamics {what}=\"{v}\">: must be a finite number >= 0"),
                ));
            }
        }
        let effort = j.limit.effort;
        if !(effort.is_finite() && effort >= 0.0) {
            return Err(self.joint_err(
                &j.name,
                format!("<limit effort=\"{effort}\">: must be a finite number >= 0"),
            ));
        }
        let gear = if j.mimic.is_some() {
            None
        } else if effort > 0.0 {
            Some(effort)
        } else {
            Some(self.opts.default_effort)
        };
        if let Some(m) = &j.mimic {
            self.mimics.push((
                j.name.clone(),
                m.joint.clone(),
                m.multiplier.unwrap_or(1.0),
                m.offset.unwrap_or(0.0),
            ));
        }
        let limits = |me: &Self| -> Result<Option<[f64; 2]>> {
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            if lo.is_nan() || hi.is_nan() {
                return Err(me.joint_err(&j.name, "<limit> lower or upper is NaN".into()));
            }
            if !lo.is_finite() || !hi.is_finite() || (lo == 0.0 && hi == 0.0) {
                return Ok(None); // no limit given (URDF 1.2 infinity, or absent)
            }
            if lo >= hi {
                return Err(me.joint_err(
                    &j.name,
                    format!("<limit lower=\"{lo}\" upper=\"{hi}\">: lower must be below upper"),
                ));
            }
            Ok(Some([lo, hi]))
        };
        let one = |kind: &'static str, range: Option<[f64; 2]>| MjJoint {
            name: j.name.clone(),
            kind,
            axis,
            range,
            damping,
            frictionloss,
            gear,
        };
        Ok(match j.joint_type {
            T::Fixed => vec![],
            T::Revolute => vec![one("hinge", limits(self)?)],
            T::Continuous => vec![one("hinge", None)],
            T::Prismatic => vec![one("slide", limits(self)?)],
            T::Spherical => {
                self.warnings.push(format!(
                    "joint {:?} is spherical: a ball joint without an actuator",
                    j.name
                ));
                vec![MjJoint {
                    gear: None,
                    ..one("ball", None)
                }]
            }
            T::Planar => {
                let (u, v) = plane_axes(axis);
                vec![
                    MjJoint {
                        name: format!("{}_x", j.name),
                        axis: u,
                        ..one("slide", None)
                    },
                    MjJoint {
                        name: format!("{}_y", j.name),
                        axis: v,
                        ..one("slide", None)
                    },
                    MjJoint {
                        name: format!("{}_rot", j.name),
                        ..one("hinge", None)
                    },
                ]
            }
            T::Floating => {
                return Err(self.joint_err(
                    &j.name,
                    "a floating joint must attach the root link (or the link below `world`)".into(),
                ))
            }
        })
    }

    /// The inertial of a link in its frame; moving links get at least the minimum mass and
    /// inertia (with a warning).
    fn inertial(
        &mut self,
        link: &urdf_rs::Link,
        moving: bool,
    ) -> Option<([f64; 3], f64, [f64; 6])> {
        let i = &link.inertial;
        let mut mass = i.mass.value;
        let mut full = rotate_inertia(&i.inertia, i.origin.rpy.0);
        let finite = mass.is_finite() && full.iter().all(|v| v.is_finite());
        if !finite {
            mass = 0.0;
            full = [0.0; 6];
        }
        let light = mass < MIN_MASS || full[..3].iter().any(|&d| d < MIN_INERTIA);
        if moving && light {
            self.warnings.push(format!(
                "link {:?} moves but has mass {mass} kg and inertia diagonal {}: raised to at \
                 least {MIN_MASS} kg and {MIN_INERTIA} kg·m² (MuJoCo refuses massless moving bodies)",
                link.name,
                nums(&full[..3])
            ));
            mass = mass.max(MIN_MASS);
            for d in &mut full[..3] {
                *d = d.max(MIN_INERTIA);
            }
        } else if !moving && mass <= 0.0 {
            return None;
        }
        Some((i.origin.xyz.0, mass, full))
    }

    /// One geom, or `None` for a visual mesh MuJoCo cannot read.
    fn geom(
        &mut self,
        link: &urdf_rs::Link,
        geometry: &urdf_rs::Geometry,
        origin: &urdf_rs::Pose,
        collision: bool,
        rgba: Option<[f64; 4]>,
    ) -> Result<Option<Geom>> {
        use urdf_rs::Geometry as G;
        let shape = match geometry {
            G::Box { size } => format!(
                "type=\"box\" size=\"{}\"",
                nums(&[size[0] / 2.0, size[1] / 2.0, size[2] / 2.0])
            ),
            G::Cylinder { radius, length } => {
                format!(
                    "type=\"cylinder\" size=\"{}\"",
                    nums(&[*radius, length / 2.0])
                )
            }
            G::Capsule { radius, length } => {
                format!(
                    "type=\"capsule\" size=\"{}\"",
                    nums(&[*radius, length / 2.0])
                )
            }
            G::Sphere { radius } => format!("type=\"sphere\" size=\"{radius}\""),
            G::Mesh { filename, scale } => {
                let tried = mesh_candidates(filename, self.path, &self.search);
                let Some(file) = tried.iter().find(|p| p.is_file()).cloned() else {
                    return Err(UrdfError::MeshNotFound {
                        path: self.path.to_path_buf(),
                        link: link.name.clone(),
                        uri: filename.clone(),
                        tried: tried
                            .iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                };
                let ext = file
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase())
                    .unwrap_or_default();
                if !["stl", "obj", "msh"].contains(&ext.as_str()) {
                    let problem = format!(
                        "MuJoCo 2.2.2 reads STL, OBJ and MSH meshes, not .{ext}: convert it \
                         (for example to binary STL)"
                    );
                    if collision {
                        return Err(UrdfError::Mesh {
                            path: self.path.to_path_buf(),
                            link: link.name.clone(),
                            file,
                            problem,
                        });
                    }
                    self.warnings.push(format!(
                        "link {:?}: visual mesh {} left out: {problem}",
                        link.name,
                        file.display()
                    ));
                    return Ok(None);
                }
                let file = std::fs::canonicalize(&file).unwrap_or(file);
                let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
                let name = match self
                    .meshes
                    .iter()
                    .find(|m| m.file == file && m.scale == scale)
                {
                    Some(m) => m.name.clone(),
                    None => {
                        let stem = file
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_else(|| "mesh".into());
                        let mut name = stem.clone();
                        let mut n = 1;
                        while !self.mesh_names.insert(name.clone()) {
                            name = format!("{stem}_{n}");
                            n += 1;
                        }
                        self.meshes.push(MeshAsset {
                            name: name.clone(),
                            file,
                            scale,
                        });
                        name
                    }
                };
                format!("type=\"mesh\" mesh=\"{}\"", esc(&name))
            }
        };
        Ok(Some(Geom {
            shape,
            pos: origin.xyz.0,
            quat: rpy_quat(origin.rpy.0),
            collision,
            rgba,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_matches_the_rotation_matrix() {
        let rpy = [0.3, -0.7, 1.1];
        let q = rpy_quat(rpy);
        let m = rpy_mat(rpy);
        // rotation matrix of a unit quaternion
        let [w, x, y, z] = q;
        let from_q = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        for a in 0..3 {
            for b in 0..3 {
                assert!((m[a][b] - from_q[a][b]).abs() < 1e-12, "{a} {b}");
            }
        }
    }

    #[test]
    fn inertia_rotation_keeps_the_trace() {
        let i = urdf_rs::Inertia {
            ixx: 1.0,
            iyy: 2.0,
            izz: 3.0,
            ixy: 0.1,
            ixz: 0.0,
            iyz: 0.2,
        };
        let r = rotate_inertia(&i, [0.5, 0.2, -0.4]);
        assert!((r[0] + r[1] + r[2] - 6.0).abs() < 1e-12);
        let same = rotate_inertia(&i, [0.0; 3]);
        assert_eq!(same, [1.0, 2.0, 3.0, 0.1, 0.0, 0.2]);
    }

    #[test]
    fn package_uris_are_searched_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let urdf = dir.path().join("pkg/urdf/r.urdf");
        let c = mesh_candidates(
            "package://pkg/meshes/a.stl",
            &urdf,
            &[PathBuf::from("/opt/ws")],
        );
        assert_eq!(c[0], PathBuf::from("/opt/ws/pkg/meshes/a.stl"));
        // the folder named after the package, above the URDF file
        let abs = std::fs::canonicalize(dir.path()).unwrap();
        assert!(c.contains(&abs.join("pkg/meshes/a.stl")), "{c:?}");
        let plain = mesh_candidates("meshes/a.stl", Path::new("robots/r.urdf"), &[]);
        assert_eq!(plain, [PathBuf::from("robots/meshes/a.stl")]);
    }

    #[test]
    fn relative_paths_walk_up() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("a/b")).unwrap();
        std::fs::create_dir_all(dir.path().join("m")).unwrap();
        std::fs::write(dir.path().join("m/x.stl"), b"").unwrap();
        let r = relative_to(&dir.path().join("m/x.stl"), &dir.path().join("a/b"));
        assert_eq!(r, PathBuf::from("../../m/x.stl"));
    }
}
