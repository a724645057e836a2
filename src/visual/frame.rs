//! What a [`super::Tap`] keeps of an episode: the static [`Scene`] and one [`Frame`] per reset
//! and step.

use crate::envs::{Disc, EnvSpec, MujocoView, Step, View};
use crate::mujoco::{GeomType, Model, ObjType};

/// The shape of a scene geom, in its own frame (MuJoCo conventions: cylinders and capsules
/// along z). Lengths in m (plane envs: env units).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// half sizes, shape (3,)
    Box {
        /// half sizes along x, y, z
        half: [f64; 3],
    },
    /// a sphere or an ellipsoid
    Ellipsoid {
        /// radii along x, y, z
        radii: [f64; 3],
    },
    /// a capsule: a cylinder of half length `half_length` with hemispherical caps
    Capsule {
        /// radius
        radius: f64,
        /// half length of the cylinder part
        half_length: f64,
    },
    /// a cylinder
    Cylinder {
        /// radius
        radius: f64,
        /// half length
        half_length: f64,
    },
    /// a plane, drawn as a thin slab of these half sizes (MuJoCo's infinite planes get 20 m)
    Plane {
        /// half sizes along x and y
        half: [f64; 2],
    },
    /// triangles (a heightfield or a mesh), vertices in the geom frame, shape (3·n_triangles,)
    Triangles {
        /// the vertices, three per triangle
        points: Vec<[f64; 3]>,
    },
}

/// One geom of a MuJoCo scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Geom {
    /// geom id in the model
    pub id: usize,
    /// the geom's name, or `geom_<id>`
    pub name: String,
    /// the body it is attached to
    pub body: usize,
    /// its shape
    pub shape: Shape,
    /// position in the body frame, m, shape (3,)
    pub pos: [f64; 3],
    /// orientation in the body frame, quaternion (w, x, y, z)
    pub quat: [f64; 4],
    /// colour, rgba in [0, 1]
    pub rgba: [f32; 4],
}

/// What stays fixed through an episode.
#[derive(Clone, Debug, PartialEq)]
pub enum Scene {
    /// a MuJoCo model
    Mujoco {
        /// the frame name of each body, shape (nbody,): `world` for body 0, else the body's
        /// name or `body_<id>`
        bodies: Vec<String>,
        /// the visible geoms (groups 0–2, alpha > 0, as MuJoCo's viewer shows by default)
        geoms: Vec<Geom>,
        /// the body a camera follows
        root: usize,
    },
    /// a square arena `[0, size]²`
    Plane {
        /// side, env units
        size: f64,
    },
}

/// The state after a reset or a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// the env's result ([`Step::t`] 0 after reset)
    pub step: Step,
    /// the actions that led here, one row per agent in [`Step::acted`], shape
    /// (acted.len(), act_dim) row-major, as given to the env (before its clipping); empty after
    /// reset
    pub actions: Vec<f64>,
    /// simulation time since the reset, s
    pub time: f64,
    /// MuJoCo: every body's pose in the world frame, shape (nbody, 7): position (m) then
    /// quaternion (w, x, y, z); empty for plane envs
    pub bodies: Vec<[f64; 7]>,
    /// MuJoCo: generalised positions, shape (nq,) (to render the frame again); empty otherwise
    pub qpos: Vec<f64>,
    /// where each alive agent's graph edges attach (MuJoCo: the mean centre of mass of its
    /// bodies), world frame, m (plane: the disc's centre, z = 0), shape (alive.len(), 3)
    pub anchors: Vec<[f64; 3]>,
    /// plane envs: every disc; empty for MuJoCo envs
    pub discs: Vec<Disc>,
}

impl Frame {
    /// Where agent `id`'s graph edges attach ([`Frame::anchors`]); `None` when it is not alive.
    pub fn anchor(&self, id: crate::envs::AgentId) -> Option<[f64; 3]> {
        self.step
            .alive
            .iter()
            .position(|&a| a == id)
            .and_then(|k| self.anchors.get(k))
            .copied()
    }
}

/// One recorded episode.
#[derive(Debug)]
pub struct EpisodeTape {
    /// what the env is
    pub spec: EnvSpec,
    /// the seed of the env's reset
    pub seed: u64,
    /// what stays fixed
    pub scene: Scene,
    /// the frames: reset first, then one per step
    pub frames: Vec<Frame>,
    /// a private copy of the episode's model, kept for rendering (MuJoCo envs, when asked)
    pub model: Option<Model>,
}

/// Half size given to MuJoCo's infinite planes (size 0), m.
const INFINITE_PLANE_HALF: f64 = 20.0;

/// The scene of a view.
pub fn scene_of(view: &View<'_>) -> Scene {
    match view {
        View::Plane(p) => Scene::Plane { size: p.size },
        View::Mujoco(v) => {
            let m = v.data.model();
            let bodies = (0..m.nbody())
                .map(|b| match m.name(ObjType::Body, b) {
                    _ if b == 0 => "world".to_string(),
                    Ok(Some(n)) if !n.is_empty() => n.to_string(),
                    _ => format!("body_{b}"),
                })
                .collect();
            let geoms = (0..m.ngeom()).filter_map(|g| geom_of(m, g)).collect();
            Scene::Mujoco {
                bodies,
                geoms,
                root: v.root,
            }
        }
    }
}

/// Geom `g` as a scene geom, or `None` when a viewer would not show it.
fn geom_of(m: &Model, g: usize) -> Option<Geom> {
    let rgba = m.geom_color(g)?;
    if m.geom_group()[g] > 2 || rgba[3] <= 0.0 {
        return None;
    }
    let s = &m.geom_size()[3 * g..3 * g + 3];
    let shape = match m.geom_type(g)? {
        GeomType::Box => Shape::Box {
            half: [s[0], s[1], s[2]],
        },
        GeomType::Sphere => Shape::Ellipsoid {
            radii: [s[0], s[0], s[0]],
        },
        GeomType::Ellipsoid => Shape::Ellipsoid {
            radii: [s[0], s[1], s[2]],
        },
        GeomType::Capsule => Shape::Capsule {
            radius: s[0],
            half_length: s[1],
        },
        GeomType::Cylinder => Shape::Cylinder {
            radius: s[0],
            half_length: s[1],
        },
        GeomType::Plane => {
            let h = |x: f64| if x > 0.0 { x } else { INFINITE_PLANE_HALF };
            Shape::Plane {
                half: [h(s[0]), h(s[1])],
            }
        }
        GeomType::Hfield => heightfield(m, m.geom_dataid()[g])?,
        GeomType::Mesh => mesh(m, m.geom_dataid()[g])?,
        GeomType::Other(_) => return None,
    };
    let p = &m.geom_pos()[3 * g..3 * g + 3];
    let q = &m.geom_quat()[4 * g..4 * g + 4];
    let name = match m.name(ObjType::Geom, g) {
        Ok(Some(n)) if !n.is_empty() => n.to_string(),
        _ => format!("geom_{g}"),
    };
    Some(Geom {
        id: g,
        name,
        body: m.geom_bodyid()[g] as usize,
        shape,
        pos: [p[0], p[1], p[2]],
        quat: [q[0], q[1], q[2], q[3]],
        rgba,
    })
}

/// A heightfield as two triangles per grid cell, in the geom frame.
fn heightfield(m: &Model, h: i32) -> Option<Shape> {
    let h = usize::try_from(h).ok()?;
    let (nrow, ncol) = m.hfield_shape(h)?;
    let [xh, yh, ztop, _] = m.hfield_size(h)?;
    let data = m.hfield_data(h)?;
    if nrow < 2 || ncol < 2 {
        return None;
    }
    let vertex = |r: usize, c: usize| {
        [
            -xh + 2.0 * xh * c as f64 / (ncol - 1) as f64,
            -yh + 2.0 * yh * r as f64 / (nrow - 1) as f64,
            data[r * ncol + c] as f64 * ztop,
        ]
    };
    let mut points = Vec::with_capacity(6 * (nrow - 1) * (ncol - 1));
    for r in 0..nrow - 1 {
        for c in 0..ncol - 1 {
            let (a, b, cc, d) = (
                vertex(r, c),
                vertex(r, c + 1),
                vertex(r + 1, c + 1),
                vertex(r + 1, c),
            );
            points.extend([a, b, cc, a, cc, d]);
        }
    }
    Some(Shape::Triangles { points })
}

/// A mesh's faces as triangles, in the geom frame (MuJoCo stores mesh vertices there).
fn mesh(m: &Model, k: i32) -> Option<Shape> {
    let (verts, faces) = m.mesh(usize::try_from(k).ok()?)?;
    let nv = verts.len() / 3;
    let mut points = Vec::with_capacity(faces.len());
    for &f in faces {
        let f = usize::try_from(f).ok().filter(|&f| f < nv)?;
        points.push([
            verts[3 * f] as f64,
            verts[3 * f + 1] as f64,
            verts[3 * f + 2] as f64,
        ]);
    }
    Some(Shape::Triangles { points })
}

/// The frame of a view after a reset (`actions` empty) or a step; `dt` is the env step, s.
pub fn frame_of(view: &View<'_>, step: &Step, actions: &[f64], dt: f64) -> Frame {
    match view {
        View::Mujoco(v) => mujoco_frame(v, step, actions),
        View::Plane(p) => {
            let anchors = step
                .alive
                .iter()
                .filter_map(|&id| {
                    p.discs
                        .iter()
                        .find(|d| d.kind == "pursuer" && d.index == id as usize)
                        .map(|d| [d.centre[0], d.centre[1], 0.0])
                })
                .collect();
            Frame {
                step: step.clone(),
                actions: actions.to_vec(),
                time: step.t as f64 * dt,
                bodies: Vec::new(),
                qpos: Vec::new(),
                anchors,
                discs: p.discs.clone(),
            }
        }
    }
}

fn mujoco_frame(v: &MujocoView<'_>, step: &Step, actions: &[f64]) -> Frame {
    let d = v.data;
    let (xpos, xquat) = (d.xpos(), d.xquat());
    let nbody = d.model().nbody();
    let bodies = (0..nbody)
        .map(|b| {
            [
                xpos[3 * b],
                xpos[3 * b + 1],
                xpos[3 * b + 2],
                xquat[4 * b],
                xquat[4 * b + 1],
                xquat[4 * b + 2],
                xquat[4 * b + 3],
            ]
        })
        .collect();
    // an agent's edges attach at the mean of its bodies' centres of mass (a leg's middle,
    // where its first body's origin may sit inside the torso)
    let xipos = d.xipos();
    let anchors = v
        .agent_bodies
        .iter()
        .map(|bodies| {
            let inside: Vec<usize> = bodies.iter().copied().filter(|&b| b < nbody).collect();
            let n = inside.len().max(1) as f64;
            let mut c = [0.0; 3];
            for &b in &inside {
                for (k, ck) in c.iter_mut().enumerate() {
                    *ck += xipos[3 * b + k] / n;
                }
            }
            c
        })
        .collect();
    Frame {
        step: step.clone(),
        actions: actions.to_vec(),
        time: d.time(),
        bodies,
        qpos: d.qpos().to_vec(),
        anchors,
        discs: Vec::new(),
    }
}
