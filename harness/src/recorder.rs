//! MCAP recordings of a run (`recording.mcap`), readable by Foxglove and the `mcap` Python
//! package.
//!
//! Messages are JSON-encoded with JSON Schemas. Point sets, waypoints, obstacles and paths use
//! Foxglove's well-known schemas (`foxglove.PointCloud`, `foxglove.SceneUpdate`), so they open
//! in Foxglove's 3-D panel; joint trajectories and contact wrenches use small schemas of ours,
//! `ctbench.JointState` (names, positions, velocities, efforts) and `ctbench.Wrenches` (names,
//! values), which Foxglove plots. The
//! resolved configuration is attached (`resolved.yaml`) and the git revision, run id and seed
//! are written as metadata (`ctbench`).
//!
//! The robot, for Foxglove's 3-D panel: the URDF is attached (`robot.urdf`, and published once
//! on `/robot_description` as `{"data": <URDF text>}`, what the URDF layer's "topic" source
//! reads), and `foxglove.FrameTransforms` carry, at every knot of a trajectory, one transform per
//! URDF joint (parent link to child link, fixed joints included) and one from `world` to the
//! root link (the floating base), so that every link has a pose at every knot.
//!
//! Time stamps are the run's simulated time (seconds), or a sample index for unordered sets.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use base64::Engine;
use serde_json::{json, Value};

const POINT_CLOUD_SCHEMA: &str = r#"{"title":"foxglove.PointCloud","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"point_stride":{"type":"integer"},"fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer"},"type":{"type":"integer"}}}},"data":{"type":"string","contentEncoding":"base64"}}}"#;

const SCENE_UPDATE_SCHEMA: &str = r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object"},"frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"type":"object"},"frame_locked":{"type":"boolean"},"metadata":{"type":"array"},"arrows":{"type":"array"},"cubes":{"type":"array"},"spheres":{"type":"array"},"cylinders":{"type":"array"},"lines":{"type":"array"},"triangles":{"type":"array"},"texts":{"type":"array"},"models":{"type":"array"}}}}}}"#;

const JOINT_STATE_SCHEMA: &str = r#"{"title":"ctbench.JointState","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"name":{"type":"array","items":{"type":"string"}},"position":{"type":"array","items":{"type":"number"}},"velocity":{"type":"array","items":{"type":"number"}},"effort":{"type":"array","items":{"type":"number"}}}}"#;

const WRENCHES_SCHEMA: &str = r#"{"title":"ctbench.Wrenches","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"name":{"type":"array","items":{"type":"string"}},"value":{"type":"array","items":{"type":"number"}}}}"#;

const FRAME_TRANSFORMS_SCHEMA: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;
const ROBOT_DESCRIPTION_SCHEMA: &str =
    r#"{"title":"std_msgs/String","type":"object","properties":{"data":{"type":"string"}}}"#;

/// Foxglove's `NumericType.FLOAT64`.
const FLOAT64: u32 = 8;

/// An axis-aligned box in the output space.
#[derive(Clone, Debug)]
pub struct SceneBox {
    pub id: String,
    pub center: [f64; 3],
    pub size: [f64; 3],
    pub rgba: [f64; 4],
}

/// One rigid transform of a `foxglove.FrameTransforms` message: the child frame's pose in the
/// parent's, rotation as a unit quaternion `[x, y, z, w]`.
#[derive(Clone, Debug)]
pub struct Transform {
    pub parent: String,
    pub child: String,
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

/// Writes one run's MCAP file.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, (u16, u32)>,
}

fn stamp(t: f64) -> Value {
    let sec = t.floor();
    json!({"sec": sec as i64, "nsec": ((t - sec) * 1e9).round() as i64})
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

impl Recorder {
    pub fn create(path: &Path) -> Result<Recorder> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let options = mcap::WriteOptions::new().profile("").library("ctbench");
        let writer = options
            .create(BufWriter::new(file))
            .context("starting the MCAP file")?;
        Ok(Recorder {
            writer,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
        })
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: &'static str,
        schema_json: &'static str,
    ) -> Result<(u16, u32)> {
        if let Some(&c) = self.channels.get(topic) {
            return Ok(c);
        }
        let schema_id = match self.schemas.get(schema) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer
                    .add_schema(schema, "jsonschema", schema_json.as_bytes())?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), (id, 0));
        Ok((id, 0))
    }

    fn write(
        &mut self,
        topic: &str,
        schema: &'static str,
        schema_json: &'static str,
        t: f64,
        message: &Value,
    ) -> Result<()> {
        let (channel_id, sequence) = self.channel(topic, schema, schema_json)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        self.writer
            .write_to_known_channel(&header, &serde_json::to_vec(message)?)?;
        self.channels
            .insert(topic.to_string(), (channel_id, sequence + 1));
        Ok(())
    }

    /// A set of points (SRS outputs, reachable sets, sampled frame positions).
    pub fn point_cloud(&mut self, topic: &str, t: f64, points: &[[f64; 3]]) -> Result<()> {
        let mut data = Vec::with_capacity(points.len() * 24);
        for p in points {
            for x in p {
                data.extend_from_slice(&x.to_le_bytes());
            }
        }
        let message = json!({
            "timestamp": stamp(t),
            "frame_id": "world",
            "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "point_stride": 24,
            "fields": [
                {"name": "x", "offset": 0, "type": FLOAT64},
                {"name": "y", "offset": 8, "type": FLOAT64},
                {"name": "z", "offset": 16, "type": FLOAT64}
            ],
            "data": base64::engine::general_purpose::STANDARD.encode(&data),
        });
        self.write(
            topic,
            "foxglove.PointCloud",
            POINT_CLOUD_SCHEMA,
            t,
            &message,
        )
    }

    /// Boxes (obstacles, grid cells, waypoints) and an optional polyline (a path).
    pub fn scene(
        &mut self,
        topic: &str,
        t: f64,
        boxes: &[SceneBox],
        path: &[[f64; 3]],
    ) -> Result<()> {
        let color = |c: &[f64; 4]| json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]});
        let identity = json!({"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0});
        let mut entities: Vec<Value> = boxes
            .iter()
            .map(|b| {
                json!({
                    "timestamp": stamp(t), "frame_id": "world", "id": b.id, "frame_locked": false,
                    "cubes": [{
                        "pose": {"position": {"x": b.center[0], "y": b.center[1], "z": b.center[2]}, "orientation": identity},
                        "size": {"x": b.size[0], "y": b.size[1], "z": b.size[2]},
                        "color": color(&b.rgba),
                    }],
                })
            })
            .collect();
        if !path.is_empty() {
            let points: Vec<Value> = path
                .iter()
                .map(|p| json!({"x": p[0], "y": p[1], "z": p[2]}))
                .collect();
            entities.push(json!({
                "timestamp": stamp(t), "frame_id": "world", "id": "path", "frame_locked": false,
                "lines": [{
                    "type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": identity},
                    "thickness": 2.0, "scale_invariant": true, "points": points,
                    "color": color(&[0.1, 0.4, 0.9, 1.0]),
                }],
            }));
        }
        let message = json!({"deletions": [], "entities": entities});
        self.write(
            topic,
            "foxglove.SceneUpdate",
            SCENE_UPDATE_SCHEMA,
            t,
            &message,
        )
    }

    /// One sample of a joint trajectory.
    pub fn joint_state(
        &mut self,
        topic: &str,
        t: f64,
        names: &[String],
        position: &[f64],
        velocity: &[f64],
        effort: &[f64],
    ) -> Result<()> {
        let message = json!({"timestamp": stamp(t), "name": names, "position": position, "velocity": velocity, "effort": effort});
        self.write(topic, "ctbench.JointState", JOINT_STATE_SCHEMA, t, &message)
    }

    /// One sample of the contact wrenches (world axes, stacked per contact, named per
    /// component).
    pub fn wrenches(&mut self, topic: &str, t: f64, names: &[String], value: &[f64]) -> Result<()> {
        let message = json!({"timestamp": stamp(t), "name": names, "value": value});
        self.write(topic, "ctbench.Wrenches", WRENCHES_SCHEMA, t, &message)
    }

    /// The transforms of one instant (`foxglove.FrameTransforms`).
    pub fn frame_transforms(
        &mut self,
        topic: &str,
        t: f64,
        transforms: &[Transform],
    ) -> Result<()> {
        let v = |p: &[f64]| json!({"x": p[0], "y": p[1], "z": p[2]});
        let items: Vec<Value> = transforms
            .iter()
            .map(|x| {
                json!({
                    "timestamp": stamp(t), "parent_frame_id": x.parent, "child_frame_id": x.child,
                    "translation": v(&x.translation),
                    "rotation": {"x": x.rotation[0], "y": x.rotation[1], "z": x.rotation[2], "w": x.rotation[3]},
                })
            })
            .collect();
        let message = json!({ "transforms": items });
        self.write(
            topic,
            "foxglove.FrameTransforms",
            FRAME_TRANSFORMS_SCHEMA,
            t,
            &message,
        )
    }

    /// Attaches a text file.
    fn attach(&mut self, name: &str, media_type: &str, text: &str) -> Result<()> {
        self.writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: name.into(),
            media_type: media_type.into(),
            data: std::borrow::Cow::Borrowed(text.as_bytes()),
        })?;
        Ok(())
    }

    /// The robot's URDF: attached as `robot.urdf` and published on `/robot_description`.
    pub fn robot_description(&mut self, urdf: &str) -> Result<()> {
        self.attach("robot.urdf", "application/xml", urdf)?;
        self.write(
            "/robot_description",
            "std_msgs/String",
            ROBOT_DESCRIPTION_SCHEMA,
            0.0,
            &json!({ "data": urdf }),
        )
    }

    /// Attaches the resolved configuration and writes the run's metadata, then closes the file.
    pub fn finish(mut self, resolved_yaml: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        self.attach("resolved.yaml", "application/yaml", resolved_yaml)?;
        self.writer.write_metadata(&mcap::records::Metadata {
            name: "ctbench".into(),
            metadata,
        })?;
        self.writer.finish()?;
        Ok(())
    }
}
