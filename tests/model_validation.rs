//! Broken model input is refused before MuJoCo sees it, with the file, the element, the
//! attribute and the bad value in the message; valid models (the bundled ones, meshes) still
//! load; MuJoCo's own warnings are kept and shown. One small broken file per defect.

mod common;

use common::{write, write_bytes};
use smal::models::{bundled_models, Source};
use smal::mujoco::{MjError, Model, Vfs};
use std::path::{Path, PathBuf};

/// The parts of the [`MjError::Invalid`] that loading `path` gives, and its text.
fn invalid(path: &Path) -> (PathBuf, String, String, String) {
    match Model::load(path) {
        Err(e @ MjError::Invalid { .. }) => {
            let shown = e.to_string();
            let MjError::Invalid {
                path,
                location,
                problem,
            } = e
            else {
                unreachable!()
            };
            (path, location, problem, shown)
        }
        Err(e) => panic!("{}: wrong error: {e}", path.display()),
        Ok(_) => panic!("{} loaded", path.display()),
    }
}

/// An MJCF body that is otherwise fine, with `extra` inside `<mujoco>`.
fn mjcf(body: &str, extra: &str) -> String {
    format!(
        r#"<mujoco model="broken">
  {extra}
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    {body}
  </worldbody>
</mujoco>"#
    )
}

const LEG: &str = r#"<body name="leg" pos="0 0 0.5">
      <joint name="hip" type="hinge" axis="0 1 0"/>
      <geom name="thigh" type="capsule" size="0.05" fromto="0 0 0 0.3 0 0"/>
    </body>"#;

#[test]
fn infinite_geom_position_names_file_element_attribute_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"<body name="torso" pos="0 0 1"><freejoint/>
      <geom name="torso" size="0.1" pos="0 0 inf"/></body>"#;
    let path = write(dir.path(), "broken.xml", &mjcf(body, ""));
    let (p, location, problem, shown) = invalid(&path);
    assert_eq!(p, path);
    assert_eq!(location, r#"<geom name="torso"> pos"#);
    assert!(
        problem.starts_with(r#""0 0 inf" is not finite"#),
        "{problem}"
    );
    assert!(problem.contains("line 6"), "{problem}");
    assert!(
        shown.contains(r#"broken.xml: <geom name="torso"> pos: "0 0 inf" is not finite"#),
        "{shown}"
    );
}

#[test]
fn infinite_body_position_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"<body name="torso" pos="0 0 -inf"><freejoint/><geom size="0.1"/></body>"#;
    let path = write(dir.path(), "body.xml", &mjcf(body, ""));
    let (_, location, problem, _) = invalid(&path);
    assert_eq!(location, r#"<body name="torso"> pos"#);
    assert!(problem.contains(r#""0 0 -inf" is not finite"#), "{problem}");
}

#[test]
fn negative_timestep_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(
        dir.path(),
        "dt.xml",
        &mjcf(LEG, r#"<option timestep="-0.05"/>"#),
    );
    let (p, location, problem, _) = invalid(&path);
    assert_eq!(p, path);
    assert_eq!(location, "<option> timestep");
    assert!(problem.contains(r#""-0.05" must be > 0"#), "{problem}");
    // zero is no timestep either
    let path = write(
        dir.path(),
        "dt0.xml",
        &mjcf(LEG, r#"<option timestep="0"/>"#),
    );
    assert!(invalid(&path).2.contains("must be > 0"));
}

#[test]
fn nan_size_is_named_not_mass_and_inertia() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"<body name="ball" pos="0 0 1"><freejoint/><geom name="ball" size="nan"/></body>"#;
    let path = write(dir.path(), "nan.xml", &mjcf(body, ""));
    let (_, location, problem, shown) = invalid(&path);
    assert_eq!(location, r#"<geom name="ball"> size"#);
    assert!(problem.contains(r#""nan" is not finite"#), "{problem}");
    assert!(!shown.contains("mass and inertia"), "{shown}");
}

#[test]
fn negative_mass_and_size_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let body =
        r#"<body name="b" pos="0 0 1"><freejoint/><geom name="g" size="0.1" mass="-2"/></body>"#;
    let path = write(dir.path(), "mass.xml", &mjcf(body, ""));
    let (_, location, problem, _) = invalid(&path);
    assert_eq!(location, r#"<geom name="g"> mass"#);
    assert!(problem.contains(r#""-2" is negative"#), "{problem}");
    let body =
        r#"<body name="b" pos="0 0 1"><freejoint/><geom size="0.1 -0.2" type="capsule"/></body>"#;
    let path = write(dir.path(), "size.xml", &mjcf(body, ""));
    let (_, location, problem, _) = invalid(&path);
    assert_eq!(location, "<geom> size");
    assert!(problem.contains("is negative"), "{problem}");
}

#[test]
fn reversed_limited_ranges_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let motor =
        r#"<actuator><motor name="m" joint="hip" ctrllimited="true" ctrlrange="1 -1"/></actuator>"#;
    let path = write(dir.path(), "ctrl.xml", &mjcf(LEG, motor));
    let (_, location, problem, _) = invalid(&path);
    assert_eq!(location, r#"<motor name="m"> ctrlrange"#);
    assert!(problem.contains(r#""1 -1" is not ordered"#), "{problem}");
    // limited by the range alone ("auto", as 2.2.2 decides it)
    let motor = r#"<actuator><motor name="m" joint="hip" forcerange="5 -5"/></actuator>"#;
    let path = write(dir.path(), "force.xml", &mjcf(LEG, motor));
    assert_eq!(invalid(&path).1, r#"<motor name="m"> forcerange"#);
    let leg = LEG.replace(
        r#"axis="0 1 0""#,
        r#"axis="0 1 0" limited="true" range="30 -30""#,
    );
    let path = write(dir.path(), "joint.xml", &mjcf(&leg, ""));
    assert_eq!(invalid(&path).1, r#"<joint name="hip"> range"#);
    // unlimited: the range is not used, and the model loads
    let motor = r#"<actuator><motor name="m" joint="hip" ctrllimited="false" ctrlrange="1 -1"/></actuator>"#;
    let path = write(dir.path(), "unlimited.xml", &mjcf(LEG, motor));
    Model::load(&path).unwrap();
}

#[test]
fn a_defect_in_an_included_file_names_that_file() {
    let dir = tempfile::tempdir().unwrap();
    write(
        dir.path(),
        "parts.xml",
        r#"<mujoco>
  <body name="arm" pos="0 0 1"><freejoint/>
    <geom name="arm" size="0.1" pos="0 nan 0"/>
  </body>
</mujoco>"#,
    );
    let main = write(
        dir.path(),
        "main.xml",
        &mjcf(r#"<include file="parts.xml"/>"#, ""),
    );
    let (p, location, problem, _) = invalid(&main);
    assert_eq!(p, dir.path().join("parts.xml"));
    assert_eq!(location, r#"<geom name="arm"> pos"#);
    assert!(
        problem.contains("not finite") && problem.contains("line 3"),
        "{problem}"
    );
    // the same include, fixed, loads
    write(
        dir.path(),
        "parts.xml",
        r#"<mujoco><body name="arm" pos="0 0 1"><freejoint/><geom size="0.1"/></body></mujoco>"#,
    );
    assert_eq!(Model::load(&main).unwrap().nbody(), 2);
}

/// A unit cube as OBJ text: 8 vertices, 12 triangles.
const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\n\
f 4 1 5\nf 4 5 8\n";

/// A model whose body is the mesh `file`, found in `meshes/`.
fn mesh_model(file: &str) -> String {
    mjcf(
        r#"<body name="rock" pos="0 0 1"><freejoint/><geom name="rock" type="mesh" mesh="rock"/></body>"#,
        &format!(
            r#"<compiler meshdir="meshes"/>
  <asset><mesh name="rock" file="{file}"/></asset>"#
        ),
    )
}

/// The bytes of a binary STL file holding `tris` (9 coordinates each).
fn binary_stl(tris: &[[f32; 9]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        b.extend_from_slice(&[0u8; 12]);
        for x in t {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

/// A tetrahedron as binary STL.
fn tetra_stl() -> Vec<u8> {
    let (o, x, y, z) = ([0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]);
    let tri = |a: [f32; 3], b: [f32; 3], c: [f32; 3]| {
        [a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]]
    };
    binary_stl(&[tri(o, y, x), tri(o, x, z), tri(o, z, y), tri(x, y, z)])
}

#[test]
fn obj_face_past_the_vertices_is_refused_every_time() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    let broken = CUBE_OBJ.replace("f 4 5 8\n", "f 4 5 80\n");
    write(&dir.path().join("meshes"), "rock.obj", &broken);
    let path = write(dir.path(), "rock.xml", &mesh_model("rock.obj"));
    let first = invalid(&path);
    let (p, location, problem, shown) = &first;
    assert_eq!(p, &dir.path().join("meshes/rock.obj"));
    assert_eq!(location, "face 12 (line 20)");
    assert!(
        problem.contains(r#"vertex index "80""#) && problem.contains("defines 8"),
        "{problem}"
    );
    assert!(
        shown.contains(r#"<mesh name="rock">"#) && shown.contains("rock.xml"),
        "{shown}"
    );
    // MuJoCo 2.2.2 reads past its vertex array here: a different outcome from run to run.
    // smal refuses it before, the same way each time.
    for _ in 0..25 {
        assert_eq!(invalid(&path), first);
    }
}

#[test]
fn obj_from_the_vfs_is_checked_too() {
    let broken = CUBE_OBJ.replace("f 1 3 2\n", "f 1 3 -20\n");
    let mut vfs = Vfs::new().unwrap();
    vfs.add("rock.xml", mesh_model("rock.obj").as_bytes())
        .unwrap();
    vfs.add("rock.obj", broken.as_bytes()).unwrap();
    match Model::load_vfs(&vfs, "rock.xml", "bundle/rock.xml") {
        Err(MjError::Invalid { path, location, .. }) => {
            assert_eq!(path, Path::new("bundle/meshes/rock.obj"));
            assert_eq!(location, "face 1 (line 9)");
        }
        other => panic!("{other:?}"),
    }
    let mut vfs = Vfs::new().unwrap();
    vfs.add("rock.xml", mesh_model("rock.obj").as_bytes())
        .unwrap();
    vfs.add("rock.obj", CUBE_OBJ.as_bytes()).unwrap();
    let m = Model::load_vfs(&vfs, "rock.xml", "bundle/rock.xml").unwrap();
    assert_eq!(m.ngeom(), 2);
}

#[test]
fn valid_obj_and_stl_meshes_load() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    write(&dir.path().join("meshes"), "rock.obj", CUBE_OBJ);
    write_bytes(&dir.path().join("meshes"), "rock.stl", &tetra_stl());
    for file in ["rock.obj", "rock.stl"] {
        let path = write(dir.path(), "rock.xml", &mesh_model(file));
        let m = Model::load(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!((m.nbody(), m.ngeom()), (2, 2), "{file}");
        assert!(m.body_mass()[1] > 0.0, "{file}");
    }
}

#[test]
fn binary_stl_whose_size_disagrees_with_its_count_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    let mut stl = tetra_stl();
    stl[80..84].copy_from_slice(&5u32.to_le_bytes());
    write_bytes(&dir.path().join("meshes"), "rock.stl", &stl);
    let path = write(dir.path(), "rock.xml", &mesh_model("rock.stl"));
    let (p, location, problem, _) = invalid(&path);
    assert_eq!(p, dir.path().join("meshes/rock.stl"));
    assert_eq!(location, "header");
    assert!(
        problem.contains("says 5 triangles") && problem.contains("has 284 bytes"),
        "{problem}"
    );
}

#[test]
fn ascii_stl_is_checked_and_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    let facet = "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n endloop\nendfacet\n";
    let good = format!("solid rock\n{facet}{facet}endsolid rock\n");
    write(&dir.path().join("meshes"), "rock.stl", &good);
    let path = write(dir.path(), "rock.xml", &mesh_model("rock.stl"));
    let (_, _, problem, _) = invalid(&path);
    assert!(
        problem.contains("ASCII STL file (2 facets)") && problem.contains("binary STL only"),
        "{problem}"
    );
    let broken = good.replacen("  vertex 0 1 0\n", "", 1);
    write(&dir.path().join("meshes"), "rock.stl", &broken);
    let (_, location, problem, _) = invalid(&path);
    assert_eq!(location, "line 6");
    assert!(
        problem.contains("facet 1 has 2 of its 3 vertices"),
        "{problem}"
    );
}

/// A URDF link with an inertia and a box.
fn link(name: &str) -> String {
    format!(
        r#"<link name="{name}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
      <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>"#
    )
}

fn joint(name: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
      <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#
    )
}

fn urdf(parts: &[String]) -> String {
    format!("<robot name=\"r\">\n{}\n</robot>", parts.join("\n"))
}

#[test]
fn urdf_that_is_not_one_tree_is_refused_with_its_own_message() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, Vec<String>, &str, &str); 6] = [
        (
            "two_roots.urdf",
            vec![
                link("base"),
                link("arm"),
                link("stray"),
                joint("j", "base", "arm"),
            ],
            r#"<robot name="r">"#,
            "has 2 root links (links that are no joint's child): base, stray",
        ),
        (
            "no_links.urdf",
            vec![],
            r#"<robot name="r">"#,
            "defines no <link>",
        ),
        (
            "cycle.urdf",
            vec![
                link("base"),
                link("a"),
                link("b"),
                joint("j0", "base", "a"),
                joint("j1", "a", "b"),
                joint("j2", "b", "a"),
            ],
            r#"<link name="a">"#,
            r#"is the child of two joints, "j0" and "j2""#,
        ),
        (
            "ring.urdf",
            vec![
                link("a"),
                link("b"),
                joint("j1", "a", "b"),
                joint("j2", "b", "a"),
            ],
            r#"<robot name="r">"#,
            "joints j1, j2 form a cycle: a -> b -> a",
        ),
        (
            "no_parent.urdf",
            vec![link("base"), link("arm"), joint("j", "ghost", "arm")],
            r#"<joint name="j">"#,
            r#"parent link "ghost" is not defined (links: base, arm)"#,
        ),
        (
            "no_child.urdf",
            vec![link("base"), joint("j", "base", "ghost")],
            r#"<joint name="j">"#,
            r#"child link "ghost" is not defined"#,
        ),
    ];
    for (file, parts, location, problem) in cases {
        let path = write(dir.path(), file, &urdf(&parts));
        let (p, l, pr, shown) = invalid(&path);
        assert_eq!(p, path, "{file}");
        assert_eq!(l, location, "{file}: {shown}");
        assert!(pr.contains(problem), "{file}: {shown}");
        assert!(!shown.contains("actuator"), "{shown}");
    }
    // one tree loads
    let path = write(
        dir.path(),
        "tree.urdf",
        &urdf(&[link("base"), link("arm"), joint("j", "base", "arm")]),
    );
    let m = Model::load(&path).unwrap();
    assert_eq!(m.njnt(), 1);
    assert_eq!(
        m.urdf().unwrap().parents(),
        [None, Some("base".to_string())]
    );
}

#[test]
fn urdf_collision_mesh_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("meshes")).unwrap();
    write(
        &dir.path().join("meshes"),
        "foot.obj",
        &CUBE_OBJ.replace("f 1 3 2", "f 1 3 0"),
    );
    let path = write(
        dir.path(),
        "robot.urdf",
        r#"<robot name="r">
  <mujoco><compiler meshdir="meshes"/></mujoco>
  <link name="base">
    <collision><geometry><mesh filename="package://r/meshes/foot.obj"/></geometry></collision>
  </link>
</robot>"#,
    );
    let (p, location, problem, _) = invalid(&path);
    assert_eq!(p, dir.path().join("meshes/foot.obj"));
    assert_eq!(location, "face 1 (line 9)");
    assert!(problem.contains("OBJ indices start at 1"), "{problem}");
}

/// A model that compiles, with a NaN where smal does not look (custom numeric data):
/// MuJoCo's parser warns about it.
const NAN_DATA: &str = r#"<custom><numeric name="gain" size="2" data="1 nan"/></custom>
  <actuator><motor joint="hip" ctrllimited="true" ctrlrange="-1 1"/></actuator>"#;

#[test]
fn mujoco_warnings_are_kept_when_the_model_loads() {
    let dir = tempfile::tempdir().unwrap();
    let body =
        format!(r#"<body name="torso" pos="0 0 1"><freejoint/><geom size="0.1"/>{LEG}</body>"#);
    let path = write(dir.path(), "warn.xml", &mjcf(&body, NAN_DATA));
    let m = Model::load(&path).unwrap();
    assert!(
        m.warnings()
            .iter()
            .any(|w| w.contains("XML contains a 'NaN'")),
        "{:?}",
        m.warnings()
    );
    // and printed once, on stderr
    let (ok, stdout, stderr) = common::smal(dir.path(), &["inspect", "warn.xml"]);
    assert!(ok, "{stdout}{stderr}");
    assert_eq!(
        stderr.matches("XML contains a 'NaN'").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains("warn.xml"), "{stderr}");
}

#[test]
fn mujoco_warnings_are_attached_when_loading_fails() {
    let dir = tempfile::tempdir().unwrap();
    // a moving body with no mass: MuJoCo's compiler refuses it, after the parser's warning
    let body = r#"<body name="ghost" pos="0 0 1"><freejoint/></body>"#;
    let path = write(
        dir.path(),
        "fail.xml",
        &mjcf(body, NAN_DATA.lines().next().unwrap()),
    );
    match Model::load(&path) {
        Err(MjError::Load { path: p, message }) => {
            assert_eq!(p, path);
            assert!(message.contains("mass and inertia"), "{message}");
            assert!(message.contains("XML contains a 'NaN'"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn bundled_models_pass_validation_with_no_warning() {
    for name in bundled_models() {
        let disk = Model::load(common::root().join("models").join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(disk.warnings().is_empty(), "{name}: {:?}", disk.warnings());
        Source::Bundled(name)
            .load()
            .unwrap_or_else(|e| panic!("{name} bundled: {e}"));
    }
    let ant = Model::load(common::ant_path()).unwrap();
    assert_eq!((ant.nq(), ant.nu()), (15, 8));
}

/// A file name whose part after the folder is empty or 1000 bytes or more: MuJoCo 2.2.2's VFS
/// raises an engine error for it inside `mj_loadXML`, outside smal's trap, which ended the
/// process (`Empty filename in VFS`, `Filename too long in VFS`). Each is refused first.
#[test]
fn file_names_the_vfs_cannot_hold_are_refused_before_mujoco() {
    let long = format!("{}.xml", "a".repeat(1200));
    for (extra, attr) in [
        (r#"<include file="parts/"/>"#.to_string(), "<include> file"),
        (format!(r#"<include file="{long}"/>"#), "<include> file"),
        (
            r#"<asset><mesh name="rock" file="meshes/"/></asset>"#.to_string(),
            r#"<mesh name="rock"> file"#,
        ),
    ] {
        let xml = mjcf(LEG, &extra);
        let e = Model::from_xml_str("vfs_model.xml", &xml)
            .map(|_| ())
            .unwrap_err();
        let text = e.to_string();
        assert!(
            matches!(e, MjError::Invalid { .. }) && text.contains(attr),
            "{extra:.60}: {text}"
        );
    }
    let mut vfs = Vfs::new().unwrap();
    let e = vfs.add("dir/", b"x").unwrap_err().to_string();
    assert!(e.contains("names a folder"), "{e}");
}
