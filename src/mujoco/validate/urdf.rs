//! URDF checks: names unique, joint types known, numbers finite and in range, limits ordered
//! ([`check`]); the links form one tree ([`UrdfInfo::check_tree`]); and the mesh files its
//! geometry names ([`mesh_files`]).

use super::xml::Element;
use super::{MeshRef, Sources};
use crate::mujoco::{MjError, Result, UrdfInfo};
use std::path::Path;

/// The joint types of the URDF specification.
const JOINT_TYPES: &[&str] = &[
    "revolute",
    "continuous",
    "prismatic",
    "fixed",
    "floating",
    "planar",
];

/// The numeric attributes of URDF elements, by element: `(element, attribute, count, must be
/// >= 0)`. Units as in URDF: m, rad, kg, kg m^2, N or N m, m/s or rad/s.
const NUMBERS: &[(&str, &str, usize, bool)] = &[
    ("origin", "xyz", 3, false),
    ("origin", "rpy", 3, false),
    ("axis", "xyz", 3, false),
    ("mass", "value", 1, true),
    ("inertia", "ixx", 1, false),
    ("inertia", "ixy", 1, false),
    ("inertia", "ixz", 1, false),
    ("inertia", "iyy", 1, false),
    ("inertia", "iyz", 1, false),
    ("inertia", "izz", 1, false),
    ("box", "size", 3, true),
    ("cylinder", "radius", 1, true),
    ("cylinder", "length", 1, true),
    ("sphere", "radius", 1, true),
    ("mesh", "scale", 3, false),
    ("limit", "lower", 1, false),
    ("limit", "upper", 1, false),
    ("limit", "effort", 1, true),
    ("limit", "velocity", 1, true),
    ("dynamics", "damping", 1, true),
    ("dynamics", "friction", 1, true),
];

/// Checks a URDF's elements before MuJoCo's URDF reader sees them: link and joint names unique,
/// every joint's `type` one of URDF's (2.2.2 crashes on an unknown one), every number finite
/// and of the right count, masses, sizes, efforts and velocities >= 0, and `<limit>`'s lower
/// bound not above its upper. The first defect is the error.
pub(super) fn check(root: &Element, sources: &Sources) -> Result<()> {
    for tag in ["link", "joint"] {
        let mut seen: Vec<&Element> = Vec::new();
        for e in root.children.iter().filter(|c| c.name == tag) {
            let Some(name) = e.attr("name") else {
                return Err(sources.invalid(e, None, format!("a <{tag}> needs a name")));
            };
            if let Some(first) = seen.iter().find(|f| f.attr("name") == Some(name)) {
                return Err(sources.invalid(
                    e,
                    Some("name"),
                    format!(
                        "\"{name}\" is already the name of the <{tag}> at line {}; each {tag} \
                         needs its own name",
                        first.line
                    ),
                ));
            }
            seen.push(e);
        }
    }
    for joint in root.children.iter().filter(|c| c.name == "joint") {
        match joint.attr("type") {
            Some(t) if JOINT_TYPES.contains(&t) => {}
            Some(t) => {
                return Err(sources.invalid(
                    joint,
                    Some("type"),
                    format!(
                        "\"{t}\" is not a URDF joint type: one of {}",
                        JOINT_TYPES.join(", ")
                    ),
                ))
            }
            None => {
                return Err(sources.invalid(
                    joint,
                    None,
                    format!("has no type: one of {}", JOINT_TYPES.join(", ")),
                ))
            }
        }
    }
    let mut found = Ok(());
    // the `<mujoco>` extension holds MJCF, which the MJCF checks see
    for c in root.children.iter().filter(|c| c.name != "mujoco") {
        c.walk(Some(root), &mut |e, _| {
            if found.is_ok() {
                found = check_numbers(e, sources);
            }
        });
    }
    found
}

/// The numeric attributes of `e` ([`NUMBERS`]), a `<limit>`'s order, a `<mesh>`'s file name.
fn check_numbers(e: &Element, sources: &Sources) -> Result<()> {
    if e.name == "mesh" {
        if let Some(problem) = e.attr("filename").and_then(super::file_name_problem) {
            return Err(sources.invalid(e, Some("filename"), problem));
        }
    }
    for &(tag, attr, count, non_negative) in NUMBERS {
        if e.name != tag {
            continue;
        }
        let Some(value) = e.attr(attr) else { continue };
        let bad = |problem: String| Err(sources.invalid(e, Some(attr), problem));
        let vals: Option<Vec<f64>> = value
            .split_whitespace()
            .map(|t| t.parse::<f64>().ok())
            .collect();
        let Some(vals) = vals else {
            return bad(format!("\"{value}\" is not a number"));
        };
        if vals.len() != count {
            return bad(format!(
                "\"{value}\" has {} number(s); {attr} takes {count}",
                vals.len()
            ));
        }
        if vals.iter().any(|x| !x.is_finite()) {
            return bad(format!("\"{value}\" is not finite"));
        }
        if non_negative && vals.iter().any(|&x| x < 0.0) {
            return bad(format!("\"{value}\" is negative; {attr} must be >= 0"));
        }
    }
    if e.name == "limit" {
        let num = |a: &str| e.attr(a).and_then(|v| v.trim().parse::<f64>().ok());
        if let (Some(lo), Some(hi)) = (num("lower"), num("upper")) {
            if lo > hi {
                return Err(sources.invalid(
                    e,
                    Some("lower"),
                    format!("{lo} is above upper {hi}: the limits are not ordered"),
                ));
            }
        }
    }
    Ok(())
}

impl UrdfInfo {
    /// Checks that the links form one tree: at least one link, every joint between two defined
    /// links, each link the child of at most one joint, no cycle, exactly one root (a link that
    /// is no joint's child). MuJoCo 2.2.2 compiles several of these (two roots, a cycle) without
    /// a word, and then the robot is not the one the file meant.
    ///
    /// `path` names the file in the error ([`MjError::Invalid`]).
    pub fn check_tree(&self, path: &Path) -> Result<()> {
        let robot = format!("<robot name=\"{}\">", self.robot);
        let invalid = |location: String, problem: String| MjError::Invalid {
            path: path.to_path_buf(),
            location,
            problem,
        };
        if self.links.is_empty() {
            return Err(invalid(
                robot,
                "defines no <link>: a URDF robot needs at least one link".into(),
            ));
        }
        let index = |name: &str| self.links.iter().position(|l| l == name);
        let mut parent: Vec<Option<(usize, &str)>> = vec![None; self.links.len()];
        for j in &self.joints {
            let at = format!("<joint name=\"{}\">", j.name);
            let mut ends = [0usize; 2];
            for (slot, (role, link)) in [("parent", &j.parent), ("child", &j.child)]
                .into_iter()
                .enumerate()
            {
                ends[slot] = index(link).ok_or_else(|| {
                    invalid(
                        at.clone(),
                        format!(
                            "{role} link \"{link}\" is not defined (links: {})",
                            self.links.join(", ")
                        ),
                    )
                })?;
            }
            let [p, c] = ends;
            if p == c {
                return Err(invalid(
                    at,
                    format!("joins link \"{}\" to itself: a joint cycle", j.parent),
                ));
            }
            if let Some((_, first)) = parent[c] {
                return Err(invalid(
                    format!("<link name=\"{}\">", j.child),
                    format!(
                        "is the child of two joints, \"{first}\" and \"{}\": in a URDF tree \
                         each link has one parent joint",
                        j.name
                    ),
                ));
            }
            parent[c] = Some((p, j.name.as_str()));
        }
        // each link has at most one parent now: walking up from any link ends at a root or
        // comes back to a link already seen on this walk (a cycle)
        for start in 0..self.links.len() {
            let mut path_links = vec![start];
            let mut at = start;
            while let Some((p, _)) = parent[at] {
                if let Some(k) = path_links.iter().position(|&l| l == p) {
                    // parent to child: p, the link p is the parent of, ..., back to p
                    let ring = &path_links[k..];
                    let mut cycle = vec![self.links[p].as_str()];
                    cycle.extend(ring.iter().rev().map(|&l| self.links[l].as_str()));
                    let joints: Vec<&str> = ring
                        .iter()
                        .rev()
                        .filter_map(|&l| parent[l].map(|(_, j)| j))
                        .collect();
                    return Err(invalid(
                        robot,
                        format!(
                            "joints {} form a cycle: {}; a URDF is a tree",
                            joints.join(", "),
                            cycle.join(" -> ")
                        ),
                    ));
                }
                path_links.push(p);
                at = p;
            }
        }
        let roots: Vec<&str> = (0..self.links.len())
            .filter(|&l| parent[l].is_none())
            .map(|l| self.links[l].as_str())
            .collect();
        if roots.len() > 1 {
            return Err(invalid(
                robot,
                format!(
                    "has {} root links (links that are no joint's child): {}; a URDF is one \
                     tree with one root",
                    roots.len(),
                    roots.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

/// The mesh files a URDF's geometry names, as 2.2.2 resolves them: `<mujoco><compiler>`'s
/// `meshdir`, paths stripped unless `strippath="false"`, visual meshes only with
/// `discardvisual="false"` (2.2.2 drops visual geometry of URDF files by default).
pub(super) fn mesh_files(root: &Element) -> Vec<MeshRef<'_>> {
    let compiler = root
        .children
        .iter()
        .find(|c| c.name == "mujoco")
        .and_then(|m| m.children.iter().find(|c| c.name == "compiler"));
    let setting = |key: &str| compiler.and_then(|c| c.attr(key));
    let strip = setting("strippath") != Some("false");
    let visual = setting("discardvisual") == Some("false");
    let mut meshdir = setting("meshdir").unwrap_or("").to_string();
    if !meshdir.is_empty() && !meshdir.ends_with(['/', '\\']) {
        meshdir.push('/');
    }
    let mut out = Vec::new();
    for link in root.children.iter().filter(|c| c.name == "link") {
        for g in &link.children {
            if !(g.name == "collision" || (visual && g.name == "visual")) {
                continue;
            }
            for geometry in g.children.iter().filter(|c| c.name == "geometry") {
                for m in geometry.children.iter().filter(|c| c.name == "mesh") {
                    if let Some(file) = m.attr("filename") {
                        out.push(MeshRef::new(m, file, strip, &meshdir));
                    }
                }
            }
        }
    }
    out
}
