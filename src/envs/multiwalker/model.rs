//! The MJCF generator: `n_walkers` planar walkers, the package and the heightfield terrain
//! (`environments.md` 2.2), as Rust string building; loaded through the VFS.
//!
//! What it does not do: terrain heights (the heightfield is declared without data and written
//! after loading, see [`write_terrain`]).

use super::config::MultiWalkerConfig;
use super::constants::*;
use crate::envs::{EnvError, Result};
use crate::mujoco::{Model, ObjType};
use std::fmt::Write;

/// Mass properties of a planar part extruded ±[`HALF_Y`] in y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProps {
    /// mass, kg
    pub mass: f64,
    /// centre of mass (x, z) in the body frame, m
    pub com: (f64, f64),
    /// inertia at the centre of mass about the body axes (x, y, z), kg·m²; y is Box2D's I
    pub inertia: [f64; 3],
}

/// Mass properties of the hull: Box2D's polygon mass (density 5 per m²) and its planar
/// inertia about y, with the out-of-plane moments of a slab 2·[`HALF_Y`] thick.
pub fn hull_mass_props() -> MassProps {
    let p = HULL_POLY;
    let (mut a2, mut cx, mut cz, mut ixx, mut izz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..p.len() {
        let (x0, z0) = p[k];
        let (x1, z1) = p[(k + 1) % p.len()];
        let cross = x0 * z1 - x1 * z0;
        a2 += cross;
        cx += (x0 + x1) * cross;
        cz += (z0 + z1) * cross;
        // ∫x² dA and ∫z² dA about the origin, times 12
        ixx += cross * (x0 * x0 + x0 * x1 + x1 * x1);
        izz += cross * (z0 * z0 + z0 * z1 + z1 * z1);
    }
    let area = a2 / 2.0;
    let (cx, cz) = (cx / (3.0 * a2), cz / (3.0 * a2));
    // second moments about the centroid, per unit density (the signs of area and sums agree)
    let sx = ixx / 12.0 - area * cx * cx;
    let sz = izz / 12.0 - area * cz * cz;
    let area = area.abs();
    let (sx, sz) = (sx.abs(), sz.abs());
    let mass = HULL_DENSITY * area;
    let thick = mass * (2.0 * HALF_Y).powi(2) / 12.0;
    MassProps {
        mass,
        com: (cx, cz),
        inertia: [
            HULL_DENSITY * sz + thick,
            HULL_DENSITY * (sx + sz),
            HULL_DENSITY * sx + thick,
        ],
    }
}

/// Mass of a leg box of width `w` (Box2D density 1 per m²), kg.
pub fn leg_mass(w: f64) -> f64 {
    LEG_DENSITY * w * LEG_H
}

/// Package length L = 8n/1.75, m.
pub fn package_length(n: usize) -> f64 {
    PACKAGE_LEN_PER_WALKER * n as f64
}

/// Package mass (Box2D density 1 per m²), kg.
pub fn package_mass(n: usize) -> f64 {
    PACKAGE_DENSITY * package_length(n) * PACKAGE_H
}

/// Heightfield half size along x, m: (terrain_length − 1) · 7/30.
pub fn terrain_half_x(terrain_length: usize) -> f64 {
    (terrain_length - 1) as f64 * TERRAIN_STEP / 2.0
}

/// `<size>` limits of the generated model: stack (mjtNums), contacts and scalar constraints,
/// sized from rollouts with ≥ 2× headroom over the largest use seen.
pub fn size_limits(n: usize) -> (usize, usize, usize) {
    (20_000 + 4_000 * n, 16 + 24 * n, 64 + 96 * n)
}

/// The pair friction √(f1·f2) (Box2D's mixing), as the five MuJoCo pair coefficients.
fn pair_friction(f1: f64, f2: f64) -> String {
    let f = (f1 * f2).sqrt();
    format!("{f:.6} {f:.6} 0.005 0.0001 0.0001")
}

/// The MJCF text of the Multi-Walker scene for `config` (its `n_walkers`, `terrain_length`
/// and `substeps`).
///
/// Every hinge axis is (0, −1, 0) (counter-clockwise positive, as Box2D); every geom has
/// contype = conaffinity = 0, and the contacts are the explicit pairs: legs and hull with the
/// terrain, hull with hull, hull with package, package with terrain
/// (5n + n + n(n − 1)/2 + 1 pairs).
pub fn walker_mjcf(config: &MultiWalkerConfig) -> String {
    let n = config.n_walkers;
    let hull = hull_mass_props();
    let pkg_len = package_length(n);
    let (nstack, nconmax, njmax) = size_limits(n);
    let hx = terrain_half_x(config.terrain_length.max(2));
    let mut s = String::new();
    let w = &mut s;
    // --- header ---
    let _ = writeln!(w, r#"<mujoco model="multiwalker_{n}">"#);
    let _ = writeln!(w, r#"  <compiler angle="radian" inertiafromgeom="auto"/>"#);
    let _ = writeln!(
        w,
        r#"  <option timestep="{:.10}" gravity="0 0 {GRAVITY}" integrator="Euler"/>"#,
        config.timestep()
    );
    let _ = writeln!(
        w,
        r#"  <size nstack="{nstack}" nconmax="{nconmax}" njmax="{njmax}"/>"#
    );
    let _ = writeln!(
        w,
        r#"  <default><geom contype="0" conaffinity="0"/><joint damping="0" armature="0"/></default>"#
    );
    // --- assets: terrain heightfield (no data) and the hull pentagon ---
    let _ = writeln!(w, "  <asset>");
    let _ = writeln!(
        w,
        r#"    <hfield name="{TERRAIN}" nrow="2" ncol="{}" size="{hx:.10} {TERRAIN_HALF_Y} {TERRAIN_Z_TOP:.10} {TERRAIN_Z_BOTTOM}"/>"#,
        config.terrain_length
    );
    let mut verts = String::new();
    for y in [-HALF_Y, HALF_Y] {
        for (x, z) in HULL_POLY {
            let _ = write!(verts, "{x:.10} {y} {z:.10}  ");
        }
    }
    let _ = writeln!(
        w,
        r#"    <mesh name="{HULL}" vertex="{}"/>"#,
        verts.trim_end()
    );
    let _ = writeln!(w, "  </asset>");
    // --- world: terrain, walkers, package ---
    let _ = writeln!(w, "  <worldbody>");
    let _ = writeln!(
        w,
        r#"    <geom name="{TERRAIN}" type="hfield" hfield="{TERRAIN}" pos="{hx:.10} 0 0" group="{GROUP_TERRAIN}" rgba="0.4 0.6 0.3 1"/>"#
    );
    let rgba = r#"rgba="0.6 0.35 0.8 1""#;
    for i in 0..n {
        let _ = writeln!(w, r#"    <body name="{}" pos="0 0 0">"#, indexed(HULL, i));
        let _ = writeln!(
            w,
            r#"      <inertial pos="{:.10} 0 {:.10}" mass="{:.10}" diaginertia="{:.10} {:.10} {:.10}"/>"#,
            hull.com.0, hull.com.1, hull.mass, hull.inertia[0], hull.inertia[1], hull.inertia[2]
        );
        let _ = writeln!(
            w,
            r#"      <joint name="{}" type="slide" axis="1 0 0"/>"#,
            indexed(HULL_X, i)
        );
        let _ = writeln!(
            w,
            r#"      <joint name="{}" type="slide" axis="0 0 1"/>"#,
            indexed(HULL_Z, i)
        );
        let _ = writeln!(
            w,
            r#"      <joint name="{}" type="hinge" axis="0 -1 0"/>"#,
            indexed(ROOT, i)
        );
        let _ = writeln!(
            w,
            r#"      <geom name="{}" type="mesh" mesh="{HULL}" group="{GROUP_WALKERS}" {rgba}/>"#,
            indexed(HULL, i)
        );
        for side in 0..2 {
            let _ = writeln!(
                w,
                r#"      <body name="{}" pos="0 0 {HIP_Z:.10}" axisangle="0 -1 0 {}">"#,
                indexed(THIGH[side], i),
                THIGH_REF[side]
            );
            let _ = writeln!(
                w,
                r#"        <joint name="{}" type="hinge" axis="0 -1 0" limited="true" range="{} {}"/>"#,
                indexed(HIP[side], i),
                HIP_RANGE[0],
                HIP_RANGE[1]
            );
            let _ = writeln!(
                w,
                r#"        <geom name="{}" type="box" size="{:.10} {HALF_Y} {:.10}" pos="0 0 {:.10}" mass="{:.10}" group="{GROUP_WALKERS}" {rgba}/>"#,
                indexed(THIGH[side], i),
                THIGH_W / 2.0,
                LEG_H / 2.0,
                -LEG_H / 2.0,
                leg_mass(THIGH_W)
            );
            let _ = writeln!(
                w,
                r#"        <body name="{}" pos="0 0 {:.10}">"#,
                indexed(SHIN[side], i),
                -LEG_H
            );
            let _ = writeln!(
                w,
                r#"          <joint name="{}" type="hinge" axis="0 -1 0" limited="true" range="{} {}"/>"#,
                indexed(KNEE[side], i),
                KNEE_RANGE[0],
                KNEE_RANGE[1]
            );
            let _ = writeln!(
                w,
                r#"          <geom name="{}" type="box" size="{:.10} {HALF_Y} {:.10}" pos="0 0 {:.10}" mass="{:.10}" group="{GROUP_WALKERS}" {rgba}/>"#,
                indexed(SHIN[side], i),
                SHIN_W / 2.0,
                LEG_H / 2.0,
                -LEG_H / 2.0,
                leg_mass(SHIN_W)
            );
            let _ = writeln!(w, "        </body>");
            let _ = writeln!(w, "      </body>");
        }
        let _ = writeln!(w, "    </body>");
    }
    let _ = writeln!(w, r#"    <body name="{PACKAGE}" pos="0 0 0">"#);
    let _ = writeln!(
        w,
        r#"      <joint name="{PACKAGE_X}" type="slide" axis="1 0 0"/>"#
    );
    let _ = writeln!(
        w,
        r#"      <joint name="{PACKAGE_Z}" type="slide" axis="0 0 1"/>"#
    );
    let _ = writeln!(
        w,
        r#"      <joint name="{PACKAGE_ROT}" type="hinge" axis="0 -1 0"/>"#
    );
    let _ = writeln!(
        w,
        r#"      <geom name="{PACKAGE}" type="box" size="{:.10} {HALF_Y} {:.10}" mass="{:.10}" group="{GROUP_PACKAGE}" rgba="0.55 0.4 0.25 1"/>"#,
        pkg_len / 2.0,
        PACKAGE_H / 2.0,
        package_mass(n)
    );
    let _ = writeln!(w, "    </body>");
    let _ = writeln!(w, "  </worldbody>");
    // --- contacts: the explicit pairs, Box2D's mixed frictions ---
    let _ = writeln!(w, "  <contact>");
    let pair = |w: &mut String, g1: &str, g2: &str, f: String| {
        let _ = writeln!(
            w,
            r#"    <pair geom1="{g1}" geom2="{g2}" condim="3" friction="{f}"/>"#
        );
    };
    for i in 0..n {
        for side in 0..2 {
            for part in [THIGH[side], SHIN[side]] {
                pair(
                    w,
                    TERRAIN,
                    &indexed(part, i),
                    pair_friction(FRICTION_TERRAIN, FRICTION_LEG),
                );
            }
        }
        pair(
            w,
            TERRAIN,
            &indexed(HULL, i),
            pair_friction(FRICTION_TERRAIN, FRICTION_HULL),
        );
    }
    for i in 0..n {
        pair(
            w,
            PACKAGE,
            &indexed(HULL, i),
            pair_friction(FRICTION_PACKAGE, FRICTION_HULL),
        );
    }
    for i in 0..n {
        for j in i + 1..n {
            pair(
                w,
                &indexed(HULL, i),
                &indexed(HULL, j),
                pair_friction(FRICTION_HULL, FRICTION_HULL),
            );
        }
    }
    pair(
        w,
        TERRAIN,
        PACKAGE,
        pair_friction(FRICTION_TERRAIN, FRICTION_PACKAGE),
    );
    let _ = writeln!(w, "  </contact>");
    // --- motors: hip_L, knee_L, hip_R, knee_R per walker ---
    let _ = writeln!(w, "  <actuator>");
    for i in 0..n {
        for j in JOINTS {
            let _ = writeln!(
                w,
                r#"    <motor name="{0}" joint="{0}" gear="1" ctrllimited="true" ctrlrange="-{MOTOR_TORQUE} {MOTOR_TORQUE}"/>"#,
                indexed(j, i)
            );
        }
    }
    let _ = writeln!(w, "  </actuator>");
    let _ = writeln!(w, "</mujoco>");
    s
}

/// Compiles the scene of `config` (after validating it) through the VFS; the terrain is flat
/// at height 0 until [`write_terrain`] fills it.
pub fn build_model(config: &MultiWalkerConfig) -> Result<Model> {
    config.validate()?;
    let name = format!("multiwalker_{}.xml", config.n_walkers);
    Ok(Model::from_xml_str(&name, &walker_mjcf(config))?)
}

/// Writes terrain heights (m, shape (ncol,), one per vertex) into both rows of the
/// heightfield, as `height / z_top`.
pub fn write_terrain(model: &mut Model, heights: &[f64]) -> Result<()> {
    let bad = |message: String| EnvError::Config {
        key: "terrain".into(),
        message,
    };
    let h = model
        .id(ObjType::Geom, TERRAIN)
        .ok()
        .and(Some(0))
        .filter(|_| model.nhfield() == 1)
        .ok_or_else(|| bad("the model has no terrain heightfield".into()))?;
    let (nrow, ncol) = model
        .hfield_shape(h)
        .ok_or_else(|| bad("no heightfield".into()))?;
    if heights.len() != ncol {
        return Err(bad(format!(
            "{} heights for a heightfield of {ncol} columns",
            heights.len()
        )));
    }
    let data = model
        .hfield_data_mut(h)
        .ok_or_else(|| bad("no heightfield data".into()))?;
    for r in 0..nrow {
        for (c, &y) in heights.iter().enumerate() {
            data[r * ncol + c] = (y / TERRAIN_Z_TOP).clamp(0.0, 1.0) as f32;
        }
    }
    Ok(())
}
