//! URDF checks: the links form one tree, and the mesh files its geometry names.

use super::xml::Element;
use super::MeshRef;
use crate::mujoco::{MjError, Result, UrdfInfo};
use std::path::Path;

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
