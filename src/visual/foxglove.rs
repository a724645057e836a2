//! Foxglove's message types as JSON (`json` message encoding, `jsonschema` schema encoding):
//! the values smal writes and the JSON Schemas it declares for them. The schema names are the
//! ones Foxglove's 3D panel recognises (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`);
//! each schema describes the fields smal fills, with Foxglove's field names and types.

use serde_json::{json, Map, Value};

/// A time or duration from nanoseconds: `{sec, nsec}`.
pub fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A `foxglove.Vector3` / `Point3`.
pub fn vec3(v: [f64; 3]) -> Value {
    json!({ "x": v[0], "y": v[1], "z": v[2] })
}

/// A `foxglove.Quaternion` from MuJoCo's (w, x, y, z).
pub fn quat(q: [f64; 4]) -> Value {
    json!({ "x": q[1], "y": q[2], "z": q[3], "w": q[0] })
}

/// A `foxglove.Pose`: position (m) and orientation (MuJoCo's w, x, y, z).
pub fn pose(p: [f64; 3], q: [f64; 4]) -> Value {
    json!({ "position": vec3(p), "orientation": quat(q) })
}

/// A `foxglove.Color`, rgba in [0, 1].
pub fn color(c: [f32; 4]) -> Value {
    json!({ "r": c[0], "g": c[1], "b": c[2], "a": c[3] })
}

/// The primitive lists of one `foxglove.SceneEntity`.
#[derive(Default)]
pub struct Primitives {
    /// `CubePrimitive`s
    pub cubes: Vec<Value>,
    /// `SpherePrimitive`s
    pub spheres: Vec<Value>,
    /// `CylinderPrimitive`s
    pub cylinders: Vec<Value>,
    /// `LinePrimitive`s
    pub lines: Vec<Value>,
    /// `TriangleListPrimitive`s
    pub triangles: Vec<Value>,
    /// `TextPrimitive`s
    pub texts: Vec<Value>,
}

/// A `foxglove.SceneEntity` at `ns` in `frame_id`, kept until replaced (lifetime 0).
pub fn entity(ns: u64, frame_id: &str, id: &str, frame_locked: bool, p: Primitives) -> Value {
    json!({
        "timestamp": time(ns),
        "frame_id": frame_id,
        "id": id,
        "lifetime": time(0),
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [],
        "cubes": p.cubes,
        "spheres": p.spheres,
        "cylinders": p.cylinders,
        "lines": p.lines,
        "triangles": p.triangles,
        "texts": p.texts,
        "models": [],
    })
}

/// A box or sphere-like primitive (`CubePrimitive`, `SpherePrimitive`): pose, full size.
pub fn sized(pose: Value, size: [f64; 3], rgba: [f32; 4]) -> Value {
    json!({ "pose": pose, "size": vec3(size), "color": color(rgba) })
}

/// A `CylinderPrimitive` (flat faces normal to z): pose, full size, straight sides.
pub fn cylinder(pose: Value, size: [f64; 3], rgba: [f32; 4]) -> Value {
    json!({
        "pose": pose, "size": vec3(size), "bottom_scale": 1.0, "top_scale": 1.0,
        "color": color(rgba),
    })
}

/// A `LinePrimitive` of separate segments (`LINE_LIST`, type 2) or a closed loop (type 1);
/// `thickness` in world units unless `scale_invariant` (pixels).
pub fn lines(kind: u8, points: &[[f64; 3]], thickness: f64, rgba: [f32; 4]) -> Value {
    json!({
        "type": kind,
        "pose": pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|&p| vec3(p)).collect::<Vec<_>>(),
        "color": color(rgba),
        "colors": [],
        "indices": [],
    })
}

/// A `TriangleListPrimitive` in the entity frame at `pose`.
pub fn triangles(pose: Value, points: &[[f64; 3]], rgba: [f32; 4]) -> Value {
    json!({
        "pose": pose,
        "points": points.iter().map(|&p| vec3(p)).collect::<Vec<_>>(),
        "color": color(rgba),
        "colors": [],
        "indices": [],
    })
}

/// A `TextPrimitive` that always faces the camera, `size` pixels high.
pub fn text(position: [f64; 3], text: &str, size: f64, rgba: [f32; 4]) -> Value {
    json!({
        "pose": pose(position, [1.0, 0.0, 0.0, 0.0]),
        "billboard": true,
        "font_size": size,
        "scale_invariant": true,
        "color": color(rgba),
        "text": text,
    })
}

/// A `foxglove.FrameTransform` from `parent` to `child` at `ns`.
pub fn transform(ns: u64, parent: &str, child: &str, p: [f64; 3], q: [f64; 4]) -> Value {
    json!({
        "timestamp": time(ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vec3(p),
        "rotation": quat(q),
    })
}

// --- schemas ---

fn object(title: &str, props: Vec<(&str, Value)>) -> Value {
    let mut properties = Map::new();
    for (k, v) in props {
        properties.insert(k.to_string(), v);
    }
    json!({ "title": title, "type": "object", "properties": properties })
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn time_schema() -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        },
    })
}

fn vec3_schema(title: &str) -> Value {
    object(
        title,
        vec![("x", number()), ("y", number()), ("z", number())],
    )
}

fn quat_schema() -> Value {
    object(
        "foxglove.Quaternion",
        vec![
            ("x", number()),
            ("y", number()),
            ("z", number()),
            ("w", number()),
        ],
    )
}

fn pose_schema() -> Value {
    object(
        "foxglove.Pose",
        vec![
            ("position", vec3_schema("foxglove.Vector3")),
            ("orientation", quat_schema()),
        ],
    )
}

fn color_schema() -> Value {
    object(
        "foxglove.Color",
        vec![
            ("r", number()),
            ("g", number()),
            ("b", number()),
            ("a", number()),
        ],
    )
}

fn sized_schema(title: &str) -> Value {
    object(
        title,
        vec![
            ("pose", pose_schema()),
            ("size", vec3_schema("foxglove.Vector3")),
            ("color", color_schema()),
        ],
    )
}

fn points_schema() -> Value {
    array(vec3_schema("foxglove.Point3"))
}

fn indices_schema() -> Value {
    array(json!({ "type": "integer", "minimum": 0 }))
}

/// The JSON Schema of `foxglove.SceneUpdate` (entities with cubes, spheres, cylinders, lines,
/// triangles and texts; deletions).
pub fn scene_update_schema() -> Value {
    let line = object(
        "foxglove.LinePrimitive",
        vec![
            (
                "type",
                json!({ "title": "foxglove.LineType", "oneOf": [
                    { "title": "LINE_STRIP", "const": 0 },
                    { "title": "LINE_LOOP", "const": 1 },
                    { "title": "LINE_LIST", "const": 2 },
                ]}),
            ),
            ("pose", pose_schema()),
            ("thickness", number()),
            ("scale_invariant", json!({ "type": "boolean" })),
            ("points", points_schema()),
            ("color", color_schema()),
            ("colors", array(color_schema())),
            ("indices", indices_schema()),
        ],
    );
    let tris = object(
        "foxglove.TriangleListPrimitive",
        vec![
            ("pose", pose_schema()),
            ("points", points_schema()),
            ("color", color_schema()),
            ("colors", array(color_schema())),
            ("indices", indices_schema()),
        ],
    );
    let text = object(
        "foxglove.TextPrimitive",
        vec![
            ("pose", pose_schema()),
            ("billboard", json!({ "type": "boolean" })),
            ("font_size", number()),
            ("scale_invariant", json!({ "type": "boolean" })),
            ("color", color_schema()),
            ("text", json!({ "type": "string" })),
        ],
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        vec![
            ("pose", pose_schema()),
            ("size", vec3_schema("foxglove.Vector3")),
            ("bottom_scale", number()),
            ("top_scale", number()),
            ("color", color_schema()),
        ],
    );
    let kv = object(
        "foxglove.KeyValuePair",
        vec![
            ("key", json!({ "type": "string" })),
            ("value", json!({ "type": "string" })),
        ],
    );
    let entity = object(
        "foxglove.SceneEntity",
        vec![
            ("timestamp", time_schema()),
            ("frame_id", json!({ "type": "string" })),
            ("id", json!({ "type": "string" })),
            ("lifetime", time_schema()),
            ("frame_locked", json!({ "type": "boolean" })),
            ("metadata", array(kv)),
            ("arrows", array(json!({ "type": "object" }))),
            ("cubes", array(sized_schema("foxglove.CubePrimitive"))),
            ("spheres", array(sized_schema("foxglove.SpherePrimitive"))),
            ("cylinders", array(cylinder)),
            ("lines", array(line)),
            ("triangles", array(tris)),
            ("texts", array(text)),
            ("models", array(json!({ "type": "object" }))),
        ],
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        vec![
            ("timestamp", time_schema()),
            (
                "type",
                json!({ "title": "foxglove.SceneEntityDeletionType", "oneOf": [
                    { "title": "MATCHING_ID", "const": 0 },
                    { "title": "ALL", "const": 1 },
                ]}),
            ),
            ("id", json!({ "type": "string" })),
        ],
    );
    object(
        "foxglove.SceneUpdate",
        vec![("deletions", array(deletion)), ("entities", array(entity))],
    )
}

/// The JSON Schema of `foxglove.FrameTransforms`.
pub fn frame_transforms_schema() -> Value {
    let tf = object(
        "foxglove.FrameTransform",
        vec![
            ("timestamp", time_schema()),
            ("parent_frame_id", json!({ "type": "string" })),
            ("child_frame_id", json!({ "type": "string" })),
            ("translation", vec3_schema("foxglove.Vector3")),
            ("rotation", quat_schema()),
        ],
    );
    object("foxglove.FrameTransforms", vec![("transforms", array(tf))])
}

/// A JSON Schema object titled `title` with these properties.
pub fn schema(title: &str, props: Vec<(String, Value)>) -> Value {
    let mut properties = Map::new();
    for (k, v) in props {
        properties.insert(k, v);
    }
    json!({ "title": title, "type": "object", "properties": properties })
}

/// `{"type": "number"}`.
pub fn number_schema() -> Value {
    number()
}

/// An array of numbers.
pub fn numbers_schema() -> Value {
    array(number())
}

/// An array of `items`.
pub fn array_schema(items: Value) -> Value {
    array(items)
}
