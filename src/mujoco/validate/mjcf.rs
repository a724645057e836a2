//! MJCF value checks: numbers finite and in range, limited ranges ordered.

use super::xml::Element;
use super::{MeshRef, Result, Sources};

/// Attributes that hold real numbers wherever 2.2.2's schema has them (units as in MJCF: m,
/// rad or degrees per `<compiler angle>`, kg, s, N). Every number in them must be finite.
const REAL_ATTRS: &[&str] = &[
    // frames and shapes
    "pos",
    "quat",
    "axisangle",
    "xyaxes",
    "zaxis",
    "euler",
    "fromto",
    "size",
    "axis",
    "scale",
    // inertia
    "mass",
    "density",
    "diaginertia",
    "fullinertia",
    // ranges and limits
    "range",
    "ctrlrange",
    "forcerange",
    "actrange",
    "lengthrange",
    "margin",
    "gap",
    // joints and contacts
    "damping",
    "stiffness",
    "armature",
    "frictionloss",
    "springref",
    "springdamper",
    "ref",
    "friction",
    "solref",
    "solimp",
    "solreflimit",
    "solimplimit",
    "solreffriction",
    "solimpfriction",
    "polycoef",
    // actuators
    "gear",
    "gainprm",
    "biasprm",
    "dynprm",
    "kp",
    "kv",
    "timeconst",
    "diameter",
    "area",
    // <option>
    "timestep",
    "gravity",
    "wind",
    "magnetic",
    "viscosity",
    "impratio",
    "o_margin",
    "o_solref",
    "o_solimp",
    // keyframes, sensors, cameras, colours, user data
    "time",
    "qpos",
    "qvel",
    "act",
    "ctrl",
    "mpos",
    "mquat",
    "noise",
    "cutoff",
    "fovy",
    "ipd",
    "rgba",
    "user",
];

/// Actuator element names (each has `ctrlrange`, `forcerange` and maybe `actrange`).
const ACTUATORS: &[&str] = &[
    "general",
    "motor",
    "position",
    "velocity",
    "intvelocity",
    "damper",
    "cylinder",
    "muscle",
    "adhesion",
];

/// The numbers of an attribute value; `None` when a token is not a number (MuJoCo reports it).
fn numbers(value: &str) -> Option<Vec<f64>> {
    value
        .split_whitespace()
        .map(|t| t.parse::<f64>().ok())
        .collect()
}

/// What the `<default>` sections set, for checks that would need class resolution: where a
/// default could change the answer, the check is skipped (MuJoCo still checks it).
#[derive(Default)]
struct Defaults {
    /// `(family, attribute)` pairs some default sets; family is the tag, or "actuator"
    set: Vec<(String, String)>,
    /// some default sets `<joint type="ball">`
    ball_joint: bool,
}

impl Defaults {
    fn collect(root: &Element) -> Self {
        let mut d = Defaults::default();
        root.walk(None, &mut |e, _| {
            if e.name != "default" {
                return;
            }
            for c in e.children.iter().filter(|c| c.name != "default") {
                for (k, v) in &c.attrs {
                    d.set.push((family(&c.name).to_string(), k.clone()));
                    if c.name == "joint" && k == "type" && v == "ball" {
                        d.ball_joint = true;
                    }
                }
            }
        });
        d
    }

    fn sets(&self, tag: &str, attr: &str) -> bool {
        let fam = family(tag);
        self.set.iter().any(|(f, a)| f == fam && a == attr)
    }
}

/// The defaults family of a tag: actuator shortcuts share one actuator default.
fn family(tag: &str) -> &str {
    if ACTUATORS.contains(&tag) {
        "actuator"
    } else {
        tag
    }
}

/// Checks every element below (and including) `root`: numbers finite, sizes, masses and
/// inertias ≥ 0, timestep > 0, limited ranges ordered. The first defect is the error.
pub(super) fn check(root: &Element, sources: &Sources) -> Result<()> {
    let defaults = Defaults::collect(root);
    check_elem(root, false, &defaults, sources)
}

fn check_elem(e: &Element, in_default: bool, defaults: &Defaults, sources: &Sources) -> Result<()> {
    let bad = |attr: &str, problem: String| Err(sources.invalid(e, Some(attr), problem));
    if let Some(file) = e.attr("file") {
        if let Some(problem) = super::file_name_problem(file) {
            return bad("file", problem);
        }
    }
    for (k, v) in &e.attrs {
        if !REAL_ATTRS.contains(&k.as_str()) {
            continue;
        }
        let Some(vals) = numbers(v) else { continue };
        if vals.iter().any(|x| !x.is_finite()) {
            return bad(k, format!("\"{v}\" is not finite"));
        }
        let non_negative = match k.as_str() {
            "size" => matches!(e.name.as_str(), "geom" | "site" | "hfield"),
            "mass" | "density" => matches!(e.name.as_str(), "geom" | "inertial"),
            "diaginertia" => e.name == "inertial",
            _ => false,
        };
        if non_negative && vals.iter().any(|&x| x < 0.0) {
            return bad(k, format!("\"{v}\" is negative; {k} must be >= 0"));
        }
        if e.name == "option" && k == "timestep" && vals.iter().any(|&x| x <= 0.0) {
            return bad(k, format!("\"{v}\" must be > 0 s"));
        }
    }
    if !in_default {
        let ranges: &[(&str, &str)] = match e.name.as_str() {
            "joint" => {
                let ball = match e.attr("type") {
                    Some(t) => t == "ball",
                    None => defaults.ball_joint,
                };
                if ball {
                    &[]
                } else {
                    &[("range", "limited")]
                }
            }
            "spatial" | "fixed" => &[("range", "limited")],
            t if ACTUATORS.contains(&t) => &[
                ("ctrlrange", "ctrllimited"),
                ("forcerange", "forcelimited"),
                ("actrange", "actlimited"),
            ],
            _ => &[],
        };
        for &(range, limited) in ranges {
            check_range(e, range, limited, defaults, sources)?;
        }
    }
    let in_default = in_default || e.name == "default";
    for c in &e.children {
        check_elem(c, in_default, defaults, sources)?;
    }
    Ok(())
}

/// A limited range must have lower < upper (2.2.2 refuses equal bounds too, and lets NaN
/// through). Limited is `limited="true"`, or `"auto"`/absent with a range other than `0 0`, as
/// 2.2.2 decides it; absent and set by some default: not checked here.
fn check_range(
    e: &Element,
    range: &str,
    limited: &str,
    defaults: &Defaults,
    sources: &Sources,
) -> Result<()> {
    let Some(value) = e.attr(range) else {
        return Ok(());
    };
    let Some(vals) = numbers(value) else {
        return Ok(());
    };
    let [lo, hi] = vals[..] else { return Ok(()) };
    let is_limited = match e.attr(limited) {
        Some("true") => true,
        Some("false") => false,
        None if defaults.sets(&e.name, limited) => return Ok(()),
        _ => !(lo == 0.0 && hi == 0.0),
    };
    if is_limited && lo >= hi {
        return Err(sources.invalid(
            e,
            Some(range),
            format!(
                "\"{value}\" is not ordered: the lower bound must be below the upper bound \
                 of a limited range"
            ),
        ));
    }
    Ok(())
}

/// The mesh files the model's `<asset>` sections name, with `<compiler meshdir>` and
/// `strippath` applied as 2.2.2 applies them (the last `<compiler>` setting wins).
pub(super) fn mesh_files(root: &Element) -> Vec<MeshRef<'_>> {
    let mut meshdir = String::new();
    let mut strip = false;
    for c in root.children.iter().filter(|c| c.name == "compiler") {
        if let Some(d) = c.attr("meshdir") {
            meshdir = d.to_string();
        }
        if let Some(s) = c.attr("strippath") {
            strip = s == "true";
        }
    }
    if !meshdir.is_empty() && !meshdir.ends_with(['/', '\\']) {
        meshdir.push('/');
    }
    let mut out = Vec::new();
    for asset in root.children.iter().filter(|c| c.name == "asset") {
        for m in asset.children.iter().filter(|c| c.name == "mesh") {
            if let Some(file) = m.attr("file") {
                out.push(MeshRef::new(m, file, strip, &meshdir));
            }
        }
    }
    out
}
