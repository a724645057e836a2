//! OBJ and STL checks: only what it takes to know MuJoCo 2.2.2 reads the file safely and as
//! meant. This is not a mesh loader: nothing is kept but counts.
//!
//! 2.2.2 reads OBJ with tinyobjloader and then indexes the vertex, normal and texture arrays
//! with the face indices unchecked, so an index past the end reads other memory (a different
//! error, or none, from run to run). It reads binary STL only.

/// What kind of mesh file, by its extension (as 2.2.2 decides it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    /// Wavefront OBJ
    Obj,
    /// STL (2.2.2: binary only)
    Stl,
}

/// A defect in a mesh file.
#[derive(Debug)]
pub(super) struct Defect {
    /// where: `face 3 (line 12)`, `header`, `triangle 7`
    pub location: String,
    /// what is wrong, with the bad value
    pub problem: String,
}

fn defect(location: impl Into<String>, problem: impl Into<String>) -> Defect {
    Defect {
        location: location.into(),
        problem: problem.into(),
    }
}

/// Checks a mesh file's bytes.
pub(super) fn check(kind: Kind, bytes: &[u8]) -> Result<(), Defect> {
    match kind {
        Kind::Obj => check_obj(&String::from_utf8_lossy(bytes)),
        Kind::Stl => check_stl(bytes),
    }
}

/// The three kinds of OBJ vertex data a face indexes.
#[derive(Default)]
struct ObjCounts {
    /// `v` lines
    v: usize,
    /// `vt` lines
    vt: usize,
    /// `vn` lines
    vn: usize,
}

/// OBJ: vertex coordinates finite, at least 3 per vertex and normal; every face has at least 3 corners, each with a vertex index
/// in range (1..=v, or -1..=-(v so far)); normal and texture indices in range, and present on
/// every corner when the file has any (2.2.2 indexes those arrays whenever they are not empty).
fn check_obj(text: &str) -> Result<(), Defect> {
    let mut total = ObjCounts::default();
    for line in text.lines() {
        match line.split_whitespace().next() {
            Some("v") => total.v += 1,
            Some("vt") => total.vt += 1,
            Some("vn") => total.vn += 1,
            _ => {}
        }
    }
    let mut seen = ObjCounts::default();
    let mut faces = 0usize;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let mut tokens = line.split_whitespace();
        match tokens.next() {
            Some(tag @ ("v" | "vt" | "vn")) => {
                let (n, what) = match tag {
                    "v" => (&mut seen.v, "vertex"),
                    "vt" => (&mut seen.vt, "texture coordinate"),
                    _ => (&mut seen.vn, "normal"),
                };
                *n += 1;
                let index = *n;
                let tokens: Vec<&str> = tokens.collect();
                // `v x y z [w]` (or with r g b), `vn x y z`, `vt u [v [w]]`
                let least = if tag == "vt" { 1 } else { 3 };
                if tokens.len() < least {
                    return Err(defect(
                        format!("{what} {index} (line {lineno})"),
                        format!(
                            "has {} coordinate(s), needs at least {least} (\"{}\")",
                            tokens.len(),
                            line.trim()
                        ),
                    ));
                }
                for t in tokens {
                    let ok = t.parse::<f64>().map(f64::is_finite).unwrap_or(false);
                    if !ok {
                        return Err(defect(
                            format!("{what} {index} (line {lineno})"),
                            format!("\"{t}\" is not a finite number"),
                        ));
                    }
                }
            }
            Some("f") => {
                faces += 1;
                let at = || format!("face {faces} (line {lineno})");
                let corners: Vec<&str> = tokens.collect();
                if corners.len() < 3 {
                    return Err(defect(
                        at(),
                        format!(
                            "has {} corner(s); a face needs at least 3 (\"{}\")",
                            corners.len(),
                            line.trim()
                        ),
                    ));
                }
                for corner in corners {
                    let mut parts = corner.split('/');
                    let v = parts.next().unwrap_or("");
                    let vt = parts.next().unwrap_or("");
                    let vn = parts.next().unwrap_or("");
                    let index = |s: &str, kind: &str, total: usize, so_far: usize| {
                        check_index(s, total, so_far).map_err(|p| {
                            let within = if s == corner {
                                String::new()
                            } else {
                                format!(" (in \"{corner}\")")
                            };
                            defect(at(), format!("{kind} index \"{s}\"{within} {p}"))
                        })
                    };
                    index(v, "vertex", total.v, seen.v)?;
                    for (s, kind, tag, count, so_far) in [
                        (vt, "texture", "vt", total.vt, seen.vt),
                        (vn, "normal", "vn", total.vn, seen.vn),
                    ] {
                        if s.is_empty() {
                            if count > 0 {
                                return Err(defect(
                                    at(),
                                    format!(
                                        "corner \"{corner}\" gives no {kind} index, but the file \
                                         has {count} `{tag}` line(s): MuJoCo 2.2.2 would read \
                                         outside its {kind} array"
                                    ),
                                ));
                            }
                        } else {
                            index(s, kind, count, so_far)?;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// One OBJ index: a positive one counts from 1 over the whole file (`total`), a negative one
/// back from the entries before the face (`so_far`); 0 is invalid.
fn check_index(s: &str, total: usize, so_far: usize) -> Result<(), String> {
    let Ok(i) = s.parse::<i64>() else {
        return Err("is not an integer".into());
    };
    let ok = match i {
        0 => false,
        i if i > 0 => i as u64 <= total as u64,
        i => i.unsigned_abs() <= so_far as u64,
    };
    if ok {
        Ok(())
    } else if i > 0 {
        Err(format!("is out of range: the file defines {total}"))
    } else if i == 0 {
        Err("is invalid: OBJ indices start at 1".into())
    } else {
        Err(format!(
            "is out of range: {so_far} are defined before this face"
        ))
    }
}

/// The most triangles 2.2.2 accepts in one STL file.
const STL_MAX_TRIANGLES: u64 = 200_000;

/// STL: a binary file (80-byte header, u32 count, 50 bytes per triangle) whose size matches
/// its count, within 2.2.2's limit, with finite vertices; an ASCII file is checked for
/// structure and then refused, since 2.2.2 reads binary STL only.
fn check_stl(bytes: &[u8]) -> Result<(), Defect> {
    let len = bytes.len() as u64;
    let count = bytes
        .get(80..84)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64);
    if let Some(n) = count.filter(|&n| 84 + 50 * n == len) {
        if n == 0 || n > STL_MAX_TRIANGLES {
            return Err(defect(
                "header",
                format!("holds {n} triangles; MuJoCo 2.2.2 takes 1 to {STL_MAX_TRIANGLES}"),
            ));
        }
        for t in 0..n as usize {
            let base = 84 + 50 * t + 12; // skip the normal
            for k in 0..9 {
                let o = base + 4 * k;
                let x = f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
                if !x.is_finite() || x.abs() > 2f32.powi(30) {
                    return Err(defect(
                        format!("triangle {}", t + 1),
                        format!(
                            "vertex {} coordinate {} is {x}: not finite or beyond 2^30",
                            k / 3 + 1,
                            k % 3 + 1
                        ),
                    ));
                }
            }
        }
        return Ok(());
    }
    let text = String::from_utf8_lossy(bytes);
    if text.trim_start().starts_with("solid") {
        let facets = check_ascii_stl(&text)?;
        return Err(defect(
            "file",
            format!(
                "is an ASCII STL file ({facets} facets); MuJoCo 2.2.2 reads binary STL only: \
                 convert it to binary STL"
            ),
        ));
    }
    match count {
        None => Err(defect(
            "header",
            format!("the file is {len} bytes, shorter than the 84-byte header of a binary STL"),
        )),
        Some(n) => Err(defect(
            "header",
            format!(
                "says {n} triangles, which take 84 + 50 x {n} = {} bytes, but the file has \
                 {len} bytes",
                84 + 50 * n
            ),
        )),
    }
}

/// ASCII STL structure: `solid`, then facets of `facet normal x y z`, `outer loop`, three
/// `vertex x y z`, `endloop`, `endfacet`, then `endsolid`. Returns the number of facets.
fn check_ascii_stl(text: &str) -> Result<usize, Defect> {
    /// what the next line must be
    #[derive(Clone, Copy, PartialEq)]
    enum Want {
        Solid,
        FacetOrEnd,
        OuterLoop,
        Vertex(usize),
        EndLoop,
        EndFacet,
        Done,
    }
    let mut want = Want::Solid;
    let mut facets = 0usize;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let Some(&first) = tokens.first() else {
            continue;
        };
        let at = || format!("line {lineno}");
        let numbers = |from: usize, what: &str| -> Result<(), Defect> {
            let nums = &tokens[from.min(tokens.len())..];
            let ok = nums.len() == 3
                && nums
                    .iter()
                    .all(|t| t.parse::<f64>().map(f64::is_finite).unwrap_or(false));
            if ok {
                Ok(())
            } else {
                Err(defect(
                    at(),
                    format!(
                        "{what} needs three finite numbers, found \"{}\"",
                        line.trim()
                    ),
                ))
            }
        };
        let expected =
            |what: &str| defect(at(), format!("expected {what}, found \"{}\"", line.trim()));
        want = match (want, first) {
            (Want::Solid, "solid") => Want::FacetOrEnd,
            (Want::Solid, _) => return Err(expected("`solid`")),
            (Want::FacetOrEnd, "facet") => {
                if tokens.get(1) != Some(&"normal") {
                    return Err(expected("`facet normal x y z`"));
                }
                numbers(2, "facet normal")?;
                facets += 1;
                Want::OuterLoop
            }
            (Want::FacetOrEnd, "endsolid") => Want::Done,
            (Want::FacetOrEnd, _) => return Err(expected("`facet normal` or `endsolid`")),
            (Want::OuterLoop, "outer") if tokens.get(1) == Some(&"loop") => Want::Vertex(0),
            (Want::OuterLoop, _) => return Err(expected("`outer loop`")),
            (Want::Vertex(k), "vertex") => {
                numbers(1, "vertex")?;
                if k == 2 {
                    Want::EndLoop
                } else {
                    Want::Vertex(k + 1)
                }
            }
            (Want::Vertex(k), _) => {
                return Err(expected(&format!(
                    "`vertex x y z` (facet {facets} has {k} of its 3 vertices)"
                )))
            }
            (Want::EndLoop, "endloop") => Want::EndFacet,
            (Want::EndLoop, _) => return Err(expected("`endloop` after 3 vertices")),
            (Want::EndFacet, "endfacet") => Want::FacetOrEnd,
            (Want::EndFacet, _) => return Err(expected("`endfacet`")),
            (Want::Done, _) => return Err(expected("nothing after `endsolid`")),
        };
    }
    if want != Want::Done {
        return Err(defect(
            "end of file",
            "the file ends before `endsolid`".to_string(),
        ));
    }
    Ok(facets)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn obj_indices() {
        let ok = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf -3 -2 -1\n";
        assert!(check_obj(ok).is_ok());
        let e = check_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap_err();
        assert_eq!(e.location, "face 1 (line 4)");
        assert!(
            e.problem.contains("\"9\"") && e.problem.contains("defines 3"),
            "{}",
            e.problem
        );
        assert!(check_obj("v 0 0 0\nf -1 -2 -3\nv 1 0 0\nv 0 1 0\n").is_err());
        assert!(check_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").is_err());
        assert!(check_obj("v 0 0 0\nv 1 0 0\nf 1 2\n").is_err());
        assert!(check_obj("v 0 0 inf\n").is_err());
        // normals present: every corner needs one, in range
        let n = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n";
        assert!(check_obj(&format!("{n}f 1//1 2//1 3//1\n")).is_ok());
        assert!(check_obj(&format!("{n}f 1//1 2//2 3//1\n")).is_err());
        assert!(check_obj(&format!("{n}f 1 2 3\n")).is_err());
    }

    #[test]
    fn stl_binary_and_ascii() {
        let tri = [0., 0., 0., 1., 0., 0., 0., 1., 0.];
        assert!(check_stl(&binary_stl(&[tri])).is_ok());
        let mut short = binary_stl(&[tri, tri]);
        short.truncate(short.len() - 10);
        let e = check_stl(&short).unwrap_err();
        assert!(e.problem.contains("says 2 triangles"), "{}", e.problem);
        assert!(check_stl(&[0u8; 40]).is_err());
        let mut nan = tri;
        nan[4] = f32::NAN;
        assert!(check_stl(&binary_stl(&[nan])).is_err());
        let ascii = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n\
                     vertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let e = check_stl(ascii.as_bytes()).unwrap_err();
        assert!(
            e.problem.contains("ASCII STL file (1 facets)"),
            "{}",
            e.problem
        );
        let broken = ascii.replace("vertex 0 1 0\n", "");
        let e = check_stl(broken.as_bytes()).unwrap_err();
        assert_eq!(e.location, "line 6");
    }
}
