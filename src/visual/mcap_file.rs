//! Recorded episodes as MCAP files for Foxglove: chunked, zstd-compressed, with a summary
//! section and message indexes; JSON messages with JSON Schemas (the topics in [`TOPICS`],
//! documented in `docs/recording.md`).

use super::foxglove::{self as fx, Primitives};
use super::frame::{EpisodeTape, Frame, Scene, Shape};
use super::{EpisodeSink, Result, VisualError};
use crate::algos::core::TraceStep;
use crate::envs::EnvSpec;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Every topic smal writes and its schema name; `docs/recording.md` says what each holds.
pub const TOPICS: [(&str, &str); 10] = [
    ("/tf", "foxglove.FrameTransforms"),
    ("/scene", "foxglove.SceneUpdate"),
    ("/graph/scene", "foxglove.SceneUpdate"),
    ("/graph/edges", "smal.GraphEdges"),
    ("/graph/messages", "smal.Messages"),
    ("/actions", "smal.Actions"),
    ("/rewards", "smal.Rewards"),
    ("/observations", "smal.Observations"),
    ("/alive", "smal.Alive"),
    ("/episode", "smal.Episode"),
];

/// A MuJoCo scene is sent again every this many frames, so a seek lands near a copy.
const SCENE_EVERY: usize = 50;
/// Gap between two episodes of one file, ns (each episode's times are its simulation times,
/// offset by the end of the previous one plus this).
const EPISODE_GAP_NS: u64 = 1_000_000_000;
/// Edges lighter than this are not drawn.
const MIN_DRAWN_WEIGHT: f64 = 0.01;

/// What a finished recording holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecordingSummary {
    /// the file
    pub path: PathBuf,
    /// episodes written
    pub episodes: usize,
    /// messages written, all topics
    pub messages: u64,
    /// messages per topic
    pub per_topic: BTreeMap<String, u64>,
    /// log time of the last message, s
    pub end_time: f64,
}

/// One MCAP file that takes episodes one after another ([`EpisodeSink`]).
pub struct McapRecorder {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    metadata: BTreeMap<String, String>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    /// log time at which the next episode starts, ns
    offset_ns: u64,
    last_ns: u64,
    summary: RecordingSummary,
}

fn mcap_err(path: &Path, e: mcap::McapError) -> VisualError {
    VisualError::Mcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Seconds to nanoseconds (negative or non-finite times become 0).
fn ns(seconds: f64) -> u64 {
    if seconds.is_finite() && seconds > 0.0 {
        (seconds * 1e9).round() as u64
    } else {
        0
    }
}

impl McapRecorder {
    /// Creates `path`; `metadata` goes into the file's `smal` metadata record (command,
    /// checkpoint, seed, …), written with the env's spec at the first episode.
    pub fn create(path: &Path, metadata: &BTreeMap<String, String>) -> Result<Self> {
        let file = File::create(path).map_err(|e| VisualError::Io {
            path: path.to_path_buf(),
            message: format!("cannot create: {e}"),
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // no worker threads: the same bytes whatever the machine, and no contention with
            // rayon
            .compression_threads(0)
            .profile("")
            .library(format!("smal {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        Ok(McapRecorder {
            path: path.to_path_buf(),
            writer: Some(writer),
            metadata: metadata.clone(),
            channels: BTreeMap::new(),
            sequence: 0,
            offset_ns: 0,
            last_ns: 0,
            summary: RecordingSummary {
                path: path.to_path_buf(),
                episodes: 0,
                messages: 0,
                per_topic: BTreeMap::new(),
                end_time: 0.0,
            },
        })
    }

    /// Takes the env's spec and writes the `smal` metadata record (first episode).
    fn start(&mut self, spec: &EnvSpec) -> Result<()> {
        let mut meta = self.metadata.clone();
        meta.insert("env".into(), spec.name.clone());
        meta.insert(
            "env_spec".into(),
            serde_json::to_string(spec).unwrap_or_default(),
        );
        let path = self.path.clone();
        let writer = self.writer.as_mut().ok_or_else(|| VisualError::Mcap {
            path: path.clone(),
            message: "the file is already finished".into(),
        })?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "smal".into(),
                metadata: meta,
            })
            .map_err(|e| mcap_err(&path, e))
    }

    /// What has been written so far.
    pub fn summary(&self) -> &RecordingSummary {
        &self.summary
    }

    fn write(
        &mut self,
        spec: &EnvSpec,
        topic: &'static str,
        log_ns: u64,
        message: &Value,
    ) -> Result<()> {
        let path = self.path.clone();
        let writer = self.writer.as_mut().ok_or_else(|| VisualError::Mcap {
            path: path.clone(),
            message: "the file is already finished".into(),
        })?;
        let id = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let (name, schema) = schema_of(topic, spec);
                let bytes = serde_json::to_vec(&schema).unwrap_or_default();
                let sid = writer
                    .add_schema(name, "jsonschema", &bytes)
                    .map_err(|e| mcap_err(&path, e))?;
                let cid = writer
                    .add_channel(sid, topic, "json", &BTreeMap::new())
                    .map_err(|e| mcap_err(&path, e))?;
                self.channels.insert(topic, cid);
                cid
            }
        };
        let data = serde_json::to_vec(message).unwrap_or_default();
        writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: self.sequence,
                    log_time: log_ns,
                    publish_time: log_ns,
                },
                &data,
            )
            .map_err(|e| mcap_err(&path, e))?;
        self.sequence = self.sequence.wrapping_add(1);
        self.last_ns = self.last_ns.max(log_ns);
        self.summary.messages += 1;
        *self.summary.per_topic.entry(topic.to_string()).or_default() += 1;
        Ok(())
    }

    /// Writes episode `k`: every frame at its simulation time (after the previous episodes),
    /// and the graph each step acted with at the time of the frame it acted on.
    pub fn write_episode(
        &mut self,
        k: usize,
        episode: &EpisodeTape,
        graph: &[TraceStep],
    ) -> Result<()> {
        let base = if self.summary.episodes == 0 {
            self.start(&episode.spec)?;
            0
        } else {
            self.offset_ns
        };
        let spec = &episode.spec;
        let mut team_return = 0.0;
        for (i, frame) in episode.frames.iter().enumerate() {
            let t_ns = base + ns(frame.time);
            team_return += frame.step.team_reward;
            match &episode.scene {
                Scene::Mujoco {
                    bodies,
                    geoms: _,
                    root,
                } => {
                    self.write(spec, "/tf", t_ns, &transforms(t_ns, bodies, *root, frame))?;
                    if i % SCENE_EVERY == 0 {
                        self.write(spec, "/scene", t_ns, &mujoco_scene(t_ns, &episode.scene))?;
                    }
                }
                Scene::Plane { size } => {
                    self.write(spec, "/scene", t_ns, &plane_scene(t_ns, *size, frame))?;
                }
            }
            self.write(
                spec,
                "/episode",
                t_ns,
                &episode_message(k, episode, frame, team_return),
            )?;
            self.write(spec, "/observations", t_ns, &observations(spec, frame))?;
            self.write(spec, "/alive", t_ns, &alive(spec, frame))?;
            if i > 0 {
                self.write(spec, "/actions", t_ns, &actions(spec, frame))?;
                self.write(spec, "/rewards", t_ns, &rewards(spec, frame))?;
            }
            if let Some(g) = graph.get(i) {
                self.write(spec, "/graph/edges", t_ns, &edges(frame, g))?;
                if g.message_dim > 0 {
                    self.write(spec, "/graph/messages", t_ns, &messages(frame, g))?;
                }
                let thickness = match episode.scene {
                    Scene::Mujoco { .. } => 0.05,
                    Scene::Plane { .. } => 0.01,
                };
                self.write(
                    spec,
                    "/graph/scene",
                    t_ns,
                    &graph_scene(t_ns, frame, g, thickness),
                )?;
            }
        }
        self.offset_ns = self.last_ns + EPISODE_GAP_NS;
        self.summary.episodes += 1;
        self.summary.end_time = self.last_ns as f64 * 1e-9;
        Ok(())
    }

    /// Writes the summary section and closes the file.
    pub fn finish_file(&mut self) -> Result<RecordingSummary> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(|e| mcap_err(&self.path, e))?;
            let mut inner = w.into_inner();
            std::io::Write::flush(&mut inner).map_err(|e| VisualError::Io {
                path: self.path.clone(),
                message: e.to_string(),
            })?;
        }
        Ok(self.summary.clone())
    }
}

impl EpisodeSink for McapRecorder {
    fn episode(&mut self, k: usize, episode: &EpisodeTape, graph: &[TraceStep]) -> Result<()> {
        self.write_episode(k, episode, graph)
    }
    fn finish(&mut self) -> Result<()> {
        self.finish_file().map(|_| ())
    }
}

/// One MCAP file per episode, `DIR/episode_<k>.mcap`, each starting at time 0.
pub struct McapDir {
    dir: PathBuf,
    metadata: BTreeMap<String, String>,
    /// the files written, in episode order
    pub written: Vec<RecordingSummary>,
}

impl McapDir {
    /// Creates `dir` (and its parents) if needed.
    pub fn create(dir: &Path, metadata: &BTreeMap<String, String>) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| VisualError::Io {
            path: dir.to_path_buf(),
            message: format!("cannot create the directory: {e}"),
        })?;
        Ok(McapDir {
            dir: dir.to_path_buf(),
            metadata: metadata.clone(),
            written: Vec::new(),
        })
    }

    /// The file of episode `k`.
    pub fn path_of(&self, k: usize) -> PathBuf {
        self.dir.join(format!("episode_{k}.mcap"))
    }
}

impl EpisodeSink for McapDir {
    fn episode(&mut self, k: usize, episode: &EpisodeTape, graph: &[TraceStep]) -> Result<()> {
        let mut meta = self.metadata.clone();
        meta.insert("episode".into(), k.to_string());
        meta.insert("episode_seed".into(), episode.seed.to_string());
        let mut rec = McapRecorder::create(&self.path_of(k), &meta)?;
        rec.write_episode(k, episode, graph)?;
        self.written.push(rec.finish_file()?);
        Ok(())
    }
    fn finish(&mut self) -> Result<()> {
        Ok(())
    }
}

// --- messages ---

fn agent_key(id: crate::envs::AgentId) -> String {
    format!("agent_{id}")
}

/// Rotates `v` by the unit quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    // v + 2 u × (u × v + w v), u = (x, y, z)
    let (ux, uy, uz) = (x, y, z);
    let c1 = [
        uy * v[2] - uz * v[1] + w * v[0],
        uz * v[0] - ux * v[2] + w * v[1],
        ux * v[1] - uy * v[0] + w * v[2],
    ];
    [
        v[0] + 2.0 * (uy * c1[2] - uz * c1[1]),
        v[1] + 2.0 * (uz * c1[0] - ux * c1[2]),
        v[2] + 2.0 * (ux * c1[1] - uy * c1[0]),
    ]
}

/// World → every body, and world → `follow` at the root body's position (level, no rotation).
fn transforms(t_ns: u64, bodies: &[String], root: usize, frame: &Frame) -> Value {
    let mut list = Vec::with_capacity(bodies.len() + 1);
    for (b, name) in bodies.iter().enumerate().skip(1) {
        if let Some(p) = frame.bodies.get(b) {
            list.push(fx::transform(
                t_ns,
                "world",
                name,
                [p[0], p[1], p[2]],
                [p[3], p[4], p[5], p[6]],
            ));
        }
    }
    if let Some(p) = frame.bodies.get(root) {
        list.push(fx::transform(
            t_ns,
            "world",
            "follow",
            [p[0], p[1], p[2]],
            [1.0, 0.0, 0.0, 0.0],
        ));
    }
    json!({ "transforms": list })
}

/// One entity per geom, in its body's frame.
fn mujoco_scene(t_ns: u64, scene: &Scene) -> Value {
    let Scene::Mujoco { bodies, geoms, .. } = scene else {
        return json!({ "deletions": [], "entities": [] });
    };
    let entities: Vec<Value> = geoms
        .iter()
        .map(|g| {
            let mut p = Primitives::default();
            let pose = fx::pose(g.pos, g.quat);
            match &g.shape {
                Shape::Box { half } => p.cubes.push(fx::sized(
                    pose,
                    [2.0 * half[0], 2.0 * half[1], 2.0 * half[2]],
                    g.rgba,
                )),
                Shape::Ellipsoid { radii } => p.spheres.push(fx::sized(
                    pose,
                    [2.0 * radii[0], 2.0 * radii[1], 2.0 * radii[2]],
                    g.rgba,
                )),
                Shape::Cylinder {
                    radius,
                    half_length,
                } => p.cylinders.push(fx::cylinder(
                    pose,
                    [2.0 * radius, 2.0 * radius, 2.0 * half_length],
                    g.rgba,
                )),
                Shape::Capsule {
                    radius,
                    half_length,
                } => {
                    let d = 2.0 * radius;
                    p.cylinders
                        .push(fx::cylinder(pose, [d, d, 2.0 * half_length], g.rgba));
                    for s in [-1.0, 1.0] {
                        let off = rotate(g.quat, [0.0, 0.0, s * half_length]);
                        let c = [g.pos[0] + off[0], g.pos[1] + off[1], g.pos[2] + off[2]];
                        p.spheres
                            .push(fx::sized(fx::pose(c, g.quat), [d, d, d], g.rgba));
                    }
                }
                Shape::Plane { half } => p.cubes.push(fx::sized(
                    pose,
                    [2.0 * half[0], 2.0 * half[1], 0.002],
                    g.rgba,
                )),
                Shape::Triangles { points } => {
                    p.triangles.push(fx::triangles(pose, points, g.rgba))
                }
            }
            let frame_id = bodies.get(g.body).map(String::as_str).unwrap_or("world");
            fx::entity(t_ns, frame_id, &format!("geom/{}", g.name), true, p)
        })
        .collect();
    json!({ "deletions": [], "entities": entities })
}

/// Colour of a Waterworld disc kind.
fn disc_color(kind: &str) -> [f32; 4] {
    match kind {
        "pursuer" => [0.2, 0.45, 0.9, 1.0],
        "food" => [0.2, 0.75, 0.3, 1.0],
        "poison" => [0.85, 0.2, 0.2, 1.0],
        _ => [0.45, 0.45, 0.45, 1.0],
    }
}

/// The arena, and one entity per kind of disc (flat cylinders at z = 0).
fn plane_scene(t_ns: u64, size: f64, frame: &Frame) -> Value {
    let mut arena = Primitives::default();
    arena.lines.push(fx::lines(
        1,
        &[
            [0.0, 0.0, 0.0],
            [size, 0.0, 0.0],
            [size, size, 0.0],
            [0.0, size, 0.0],
        ],
        0.004 * size,
        [0.1, 0.1, 0.1, 1.0],
    ));
    arena.cubes.push(fx::sized(
        fx::pose(
            [0.5 * size, 0.5 * size, -0.002 * size],
            [1.0, 0.0, 0.0, 0.0],
        ),
        [size, size, 0.002 * size],
        [0.85, 0.92, 1.0, 1.0],
    ));
    let mut entities = vec![fx::entity(t_ns, "world", "arena", false, arena)];
    for kind in ["pursuer", "food", "poison", "obstacle"] {
        let mut p = Primitives::default();
        for d in frame.discs.iter().filter(|d| d.kind == kind) {
            let h = 0.2 * d.radius;
            p.cylinders.push(fx::cylinder(
                fx::pose([d.centre[0], d.centre[1], 0.5 * h], [1.0, 0.0, 0.0, 0.0]),
                [2.0 * d.radius, 2.0 * d.radius, h],
                disc_color(kind),
            ));
            if kind == "pursuer" {
                p.texts.push(fx::text(
                    [d.centre[0], d.centre[1], 2.0 * d.radius],
                    &d.index.to_string(),
                    14.0,
                    [0.0, 0.0, 0.0, 1.0],
                ));
            }
        }
        entities.push(fx::entity(t_ns, "world", kind, false, p));
    }
    json!({ "deletions": [], "entities": entities })
}

fn episode_message(k: usize, ep: &EpisodeTape, frame: &Frame, team_return: f64) -> Value {
    let s = &frame.step;
    let task: Map<String, Value> = ep
        .spec
        .task_metrics
        .iter()
        .zip(&s.task)
        .map(|(m, v)| (m.name.clone(), json!(v)))
        .collect();
    json!({
        "episode": k,
        // a string: seeds exceed the 2^53 that JSON readers hold exactly
        "seed": ep.seed.to_string(),
        "t": s.t,
        "time": frame.time,
        "team_reward": s.team_reward,
        "team_return": team_return,
        "task": task,
        "terminated": s.terminated.iter().filter(|&&x| x).count(),
        "truncated": u8::from(s.truncated),
        "blowup": u8::from(s.blowup),
        "clipped_actions": s.clipped_actions,
    })
}

fn observations(spec: &EnvSpec, frame: &Frame) -> Value {
    let s = &frame.step;
    let mut m = Map::new();
    m.insert("t".into(), json!(s.t));
    m.insert("agents".into(), json!(s.alive));
    for (k, &id) in s.alive.iter().enumerate() {
        if let Some(row) = s.obs.get(k * spec.obs_dim..(k + 1) * spec.obs_dim) {
            m.insert(agent_key(id), json!(row));
        }
    }
    Value::Object(m)
}

fn alive(spec: &EnvSpec, frame: &Frame) -> Value {
    let s = &frame.step;
    let mut m = Map::new();
    m.insert("t".into(), json!(s.t));
    m.insert("alive".into(), json!(s.alive));
    m.insert("count".into(), json!(s.alive.len()));
    m.insert("joined".into(), json!(s.joined));
    m.insert("left".into(), json!(s.left));
    for id in 0..spec.max_agents as crate::envs::AgentId {
        m.insert(agent_key(id), json!(u8::from(s.alive.contains(&id))));
    }
    Value::Object(m)
}

fn actions(spec: &EnvSpec, frame: &Frame) -> Value {
    let s = &frame.step;
    let mut m = Map::new();
    m.insert("t".into(), json!(s.t));
    m.insert("agents".into(), json!(s.acted));
    for (k, &id) in s.acted.iter().enumerate() {
        if let Some(row) = frame.actions.get(k * spec.act_dim..(k + 1) * spec.act_dim) {
            m.insert(agent_key(id), json!(row));
        }
    }
    Value::Object(m)
}

fn rewards(spec: &EnvSpec, frame: &Frame) -> Value {
    let s = &frame.step;
    let n_terms = spec.reward_terms.len();
    let mut m = Map::new();
    m.insert("t".into(), json!(s.t));
    m.insert("team".into(), json!(s.team_reward));
    let terms: Map<String, Value> = spec
        .reward_terms
        .iter()
        .zip(&s.terms)
        .map(|(n, v)| (n.clone(), json!(v)))
        .collect();
    m.insert("terms".into(), Value::Object(terms));
    for (k, &id) in s.acted.iter().enumerate() {
        let mut a = Map::new();
        a.insert("reward".into(), json!(s.reward.get(k)));
        a.insert(
            "terminated".into(),
            json!(u8::from(s.terminated.get(k).copied().unwrap_or(false))),
        );
        if let Some(row) = s.agent_terms.get(k * n_terms..(k + 1) * n_terms) {
            for (n, v) in spec.reward_terms.iter().zip(row) {
                a.insert(n.clone(), json!(v));
            }
        }
        m.insert(agent_key(id), Value::Object(a));
    }
    Value::Object(m)
}

fn edges(frame: &Frame, g: &TraceStep) -> Value {
    let n = g.agents.len();
    let mut m = Map::new();
    m.insert("t".into(), json!(frame.step.t));
    m.insert("agents".into(), json!(g.agents));
    let rows: Vec<&[f64]> = g.weights.chunks(n.max(1)).collect();
    m.insert("weights".into(), json!(rows));
    let mut total = 0.0;
    for i in 0..n {
        for j in 0..n {
            if i != j {
                let w = g.weights.get(i * n + j).copied().unwrap_or(0.0);
                total += w;
                m.insert(format!("from_{}_to_{}", g.agents[j], g.agents[i]), json!(w));
            }
        }
    }
    m.insert("total".into(), json!(total));
    Value::Object(m)
}

fn messages(frame: &Frame, g: &TraceStep) -> Value {
    let d = g.message_dim;
    let mut m = Map::new();
    m.insert("t".into(), json!(frame.step.t));
    m.insert("agents".into(), json!(g.agents));
    for (k, &id) in g.agents.iter().enumerate() {
        m.insert(
            agent_key(id),
            json!({
                "sent": g.messages.get(k * d..(k + 1) * d),
                "received": g.received.get(k * d..(k + 1) * d),
            }),
        );
    }
    Value::Object(m)
}

/// The graph as lines between the agents' bodies in the world frame: edge j → i is the half
/// of the line j–i at i's end, `thickness · w` thick (m, or env units for plane envs).
fn graph_scene(t_ns: u64, frame: &Frame, g: &TraceStep, thickness: f64) -> Value {
    let n = g.agents.len();
    let anchor = |id: crate::envs::AgentId| frame.anchor(id);
    let mut p = Primitives::default();
    for i in 0..n {
        let Some(a) = anchor(g.agents[i]) else {
            continue;
        };
        for j in 0..n {
            let w = g.weights.get(i * n + j).copied().unwrap_or(0.0);
            if i == j || w.is_nan() || w < MIN_DRAWN_WEIGHT {
                continue;
            }
            let Some(b) = anchor(g.agents[j]) else {
                continue;
            };
            let mid = [
                0.5 * (a[0] + b[0]),
                0.5 * (a[1] + b[1]),
                0.5 * (a[2] + b[2]),
            ];
            p.lines.push(fx::lines(
                2,
                &[mid, a],
                thickness * w.min(1.0),
                [0.95, 0.55, 0.1, (0.35 + 0.65 * w.min(1.0)) as f32],
            ));
        }
        p.texts.push(fx::text(
            a,
            &g.agents[i].to_string(),
            14.0,
            [0.95, 0.55, 0.1, 1.0],
        ));
    }
    json!({
        "deletions": [],
        "entities": [fx::entity(t_ns, "world", "graph", false, p)],
    })
}

// --- schemas ---

/// The schema name and JSON Schema of a topic, for an env with `spec`.
fn schema_of(topic: &str, spec: &EnvSpec) -> (&'static str, Value) {
    let name = TOPICS
        .iter()
        .find(|(t, _)| *t == topic)
        .map(|(_, s)| *s)
        .unwrap_or("smal.Unknown");
    let ids = || (0..spec.max_agents as crate::envs::AgentId).map(agent_key);
    let ints = || fx::array_schema(json!({ "type": "integer", "minimum": 0 }));
    let num = fx::number_schema;
    let base = || vec![("t".to_string(), num()), ("agents".to_string(), ints())];
    let schema = match name {
        "foxglove.FrameTransforms" => fx::frame_transforms_schema(),
        "foxglove.SceneUpdate" => fx::scene_update_schema(),
        "smal.Actions" | "smal.Observations" => {
            let mut props = base();
            props.extend(ids().map(|k| (k, fx::numbers_schema())));
            fx::schema(name, props)
        }
        "smal.Rewards" => {
            let mut per_agent: Vec<(String, Value)> =
                vec![("reward".into(), num()), ("terminated".into(), num())];
            per_agent.extend(spec.reward_terms.iter().map(|t| (t.clone(), num())));
            let agent = fx::schema("smal.AgentReward", per_agent);
            let terms = fx::schema(
                "smal.RewardTerms",
                spec.reward_terms
                    .iter()
                    .map(|t| (t.clone(), num()))
                    .collect(),
            );
            let mut props = vec![
                ("t".to_string(), num()),
                ("team".to_string(), num()),
                ("terms".to_string(), terms),
            ];
            props.extend(ids().map(|k| (k, agent.clone())));
            fx::schema(name, props)
        }
        "smal.Alive" => {
            let mut props = vec![
                ("t".to_string(), num()),
                ("alive".to_string(), ints()),
                ("count".to_string(), num()),
                ("joined".to_string(), ints()),
                ("left".to_string(), ints()),
            ];
            props.extend(ids().map(|k| (k, num())));
            fx::schema(name, props)
        }
        "smal.Episode" => {
            let task = fx::schema(
                "smal.Task",
                spec.task_metrics
                    .iter()
                    .map(|m| (m.name.clone(), num()))
                    .collect(),
            );
            let props = [
                "episode",
                "t",
                "time",
                "team_reward",
                "team_return",
                "terminated",
                "truncated",
                "blowup",
                "clipped_actions",
            ]
            .iter()
            .map(|k| (k.to_string(), num()))
            .chain([
                ("task".to_string(), task),
                ("seed".to_string(), json!({ "type": "string" })),
            ])
            .collect();
            fx::schema(name, props)
        }
        "smal.GraphEdges" => {
            let mut props = base();
            props.push(("weights".into(), fx::array_schema(fx::numbers_schema())));
            props.push(("total".into(), num()));
            for i in 0..spec.max_agents {
                for j in 0..spec.max_agents {
                    if i != j {
                        props.push((format!("from_{j}_to_{i}"), num()));
                    }
                }
            }
            fx::schema(name, props)
        }
        "smal.Messages" => {
            let agent = fx::schema(
                "smal.AgentMessage",
                vec![
                    ("sent".into(), fx::numbers_schema()),
                    ("received".into(), fx::numbers_schema()),
                ],
            );
            let mut props = base();
            props.extend(ids().map(|k| (k, agent.clone())));
            fx::schema(name, props)
        }
        _ => fx::schema(name, Vec::new()),
    };
    (name, schema)
}
