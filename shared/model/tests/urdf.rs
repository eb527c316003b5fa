//! The Foxglove review assets in `foxglove/` describe the arm of the Rust model.
//!
//! `foxglove/puma560.urdf` must have exactly the frames of `/tf` (`TF_FRAMES`), joint origins equal
//! to `kinematics::urdf_joint_origin`, the model's joint limits and masses, and the same forward
//! kinematics as `fkine`; `foxglove/puma_layout.json` must be a layout with the 3D URDF view, the
//! plots of our topics and the log.

use puma_model::kinematics::{fkine, urdf_chain, urdf_joint_origin, Frame, TF_FRAMES};
use puma_model::{Mat3, Puma560, Vec3, Vec6};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn asset(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../foxglove")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parse_vec3(s: &str) -> Vec3 {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|x| x.parse().unwrap_or_else(|e| panic!("{x:?}: {e}")))
        .collect();
    assert_eq!(v.len(), 3, "three numbers expected in {s:?}");
    Vec3::new(v[0], v[1], v[2])
}

fn rx(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

fn ry(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn rz(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The `<origin>` child of `node` (URDF: absent means identity; rpy is fixed-axis roll, pitch,
/// yaw, `R = Rz(yaw) Ry(pitch) Rx(roll)`).
fn origin(node: roxmltree::Node) -> Frame {
    let Some(o) = node.children().find(|n| n.has_tag_name("origin")) else {
        return Frame::identity();
    };
    let xyz = parse_vec3(o.attribute("xyz").unwrap_or("0 0 0"));
    let rpy = parse_vec3(o.attribute("rpy").unwrap_or("0 0 0"));
    Frame {
        rotation: rz(rpy.z) * ry(rpy.y) * rx(rpy.x),
        translation: xyz,
    }
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|n| n.has_tag_name(tag))
}

fn attr_f64(node: roxmltree::Node, name: &str) -> f64 {
    let s = node
        .attribute(name)
        .unwrap_or_else(|| panic!("<{}> without {name}", node.tag_name().name()));
    s.parse().unwrap_or_else(|e| panic!("{name}={s:?}: {e}"))
}

#[derive(Debug)]
struct Limit {
    lower: f64,
    upper: f64,
    effort: f64,
    velocity: f64,
}

#[derive(Debug)]
struct Joint {
    name: String,
    kind: String,
    parent: String,
    child: String,
    origin: Frame,
    axis: Option<Vec3>,
    limit: Option<Limit>,
}

impl Joint {
    /// The transform parent -> child at joint angle `q` (ignored by a fixed joint).
    fn transform(&self, q: f64) -> Frame {
        match self.kind.as_str() {
            "fixed" => self.origin,
            "revolute" => self.origin.compose(&Frame {
                rotation: rz(q),
                translation: Vec3::zeros(),
            }),
            other => panic!("joint {}: unexpected type {other}", self.name),
        }
    }
}

#[derive(Debug)]
struct Inertial {
    origin: Frame,
    mass: f64,
    inertia: Mat3,
}

#[derive(Debug)]
struct Link {
    name: String,
    inertial: Option<Inertial>,
    visuals: usize,
}

struct Urdf {
    name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
}

fn load_urdf() -> Urdf {
    let text = asset("puma560.urdf");
    let doc = roxmltree::Document::parse(&text).expect("puma560.urdf is well-formed XML");
    let robot = doc.root_element();
    assert!(robot.has_tag_name("robot"));
    let links = robot
        .children()
        .filter(|n| n.has_tag_name("link"))
        .map(|l| Link {
            name: l.attribute("name").expect("link name").to_string(),
            inertial: child(l, "inertial").map(|i| {
                let m = child(i, "inertia").expect("<inertia>");
                let (ixx, iyy, izz) = (attr_f64(m, "ixx"), attr_f64(m, "iyy"), attr_f64(m, "izz"));
                let (ixy, ixz, iyz) = (attr_f64(m, "ixy"), attr_f64(m, "ixz"), attr_f64(m, "iyz"));
                Inertial {
                    origin: origin(i),
                    mass: attr_f64(child(i, "mass").expect("<mass>"), "value"),
                    inertia: Mat3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
                }
            }),
            visuals: l.children().filter(|n| n.has_tag_name("visual")).count(),
        })
        .collect();
    let joints = robot
        .children()
        .filter(|n| n.has_tag_name("joint"))
        .map(|j| {
            let link_of = |tag: &str| {
                child(j, tag)
                    .and_then(|n| n.attribute("link"))
                    .unwrap_or_else(|| panic!("joint without <{tag} link>"))
                    .to_string()
            };
            Joint {
                name: j.attribute("name").expect("joint name").to_string(),
                kind: j.attribute("type").expect("joint type").to_string(),
                parent: link_of("parent"),
                child: link_of("child"),
                origin: origin(j),
                axis: child(j, "axis").map(|a| parse_vec3(a.attribute("xyz").expect("axis xyz"))),
                limit: child(j, "limit").map(|l| Limit {
                    lower: attr_f64(l, "lower"),
                    upper: attr_f64(l, "upper"),
                    effort: attr_f64(l, "effort"),
                    velocity: attr_f64(l, "velocity"),
                }),
            }
        })
        .collect();
    Urdf {
        name: robot.attribute("name").unwrap_or_default().to_string(),
        links,
        joints,
    }
}

fn assert_frame_eq(actual: &Frame, expected: &Frame, ctx: &str) {
    let dr = (actual.rotation - expected.rotation).abs().max();
    let dt = (actual.translation - expected.translation).abs().max();
    assert!(
        dr <= TOL && dt <= TOL,
        "{ctx}: rotation off by {dr:e}, translation off by {dt:e}\nactual {actual:?}\nexpected {expected:?}"
    );
}

const JOINT_NAMES: [&str; 8] = [
    "world_to_base",
    "joint1",
    "joint2",
    "joint3",
    "joint4",
    "joint5",
    "joint6",
    "flange_joint",
];

#[test]
fn links_are_the_tf_frames() {
    let urdf = load_urdf();
    assert_eq!(urdf.name, "puma560");
    let names: Vec<&str> = urdf.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, TF_FRAMES);
}

#[test]
fn joints_chain_consecutive_tf_frames() {
    let urdf = load_urdf();
    let names: Vec<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, JOINT_NAMES);
    for (k, j) in urdf.joints.iter().enumerate() {
        assert_eq!(j.parent, TF_FRAMES[k], "{} parent", j.name);
        assert_eq!(j.child, TF_FRAMES[k + 1], "{} child", j.name);
        let expected = if (1..=6).contains(&k) {
            "revolute"
        } else {
            "fixed"
        };
        assert_eq!(j.kind, expected, "{} type", j.name);
    }
}

#[test]
fn joint_origins_are_the_model_urdf_origins() {
    let model = Puma560::plant();
    let urdf = load_urdf();
    for (k, j) in urdf.joints.iter().enumerate() {
        let expected = match k {
            // world -> base_link and base_link -> link1 (before Rz(q1)) are the identity.
            0 | 1 => Frame::identity(),
            // joint2..joint6 and flange_joint: Tz(d) Tx(a) Rx(alpha) of DH row k-1.
            _ => urdf_joint_origin(&model, k - 2),
        };
        assert_frame_eq(&j.origin, &expected, &format!("{} origin", j.name));
    }
}

#[test]
fn revolute_joints_turn_about_z_within_the_model_limits() {
    let model = Puma560::plant();
    let (lo, hi) = model.joint_limits();
    let urdf = load_urdf();
    for i in 0..6 {
        let j = &urdf.joints[i + 1];
        assert_eq!(j.axis, Some(Vec3::z()), "{} axis", j.name);
        let l = j
            .limit
            .as_ref()
            .unwrap_or_else(|| panic!("{} has no limit", j.name));
        assert!(
            (l.lower - lo[i]).abs() <= 1e-12,
            "{} lower {} vs {}",
            j.name,
            l.lower,
            lo[i]
        );
        assert!(
            (l.upper - hi[i]).abs() <= 1e-12,
            "{} upper {} vs {}",
            j.name,
            l.upper,
            hi[i]
        );
        assert!(l.effort.is_finite() && l.effort > 0.0, "{} effort", j.name);
        assert!(
            l.velocity.is_finite() && l.velocity > 0.0,
            "{} velocity",
            j.name
        );
    }
}

/// A small deterministic generator (64-bit LCG, Knuth's MMIX constants): uniform in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn urdf_forward_kinematics_is_fkine_and_the_tf_chain() {
    let model = Puma560::plant();
    let (lo, hi) = model.joint_limits();
    let urdf = load_urdf();
    let mut rng = Lcg(0x5eed_0560);
    for n in 0..20 {
        let q = Vec6::from_fn(|i, _| lo[i] + (hi[i] - lo[i]) * rng.next());
        let chain = urdf_chain(&model, &q);
        let mut pose = Frame::identity();
        for (k, j) in urdf.joints.iter().enumerate() {
            let qk = if (1..=6).contains(&k) { q[k - 1] } else { 0.0 };
            let t = j.transform(qk);
            if k >= 1 {
                // What `/tf` publishes for this parent -> child pair.
                assert_frame_eq(&t, &chain[k - 1], &format!("state {n}, {}", j.name));
            }
            pose = pose.compose(&t);
        }
        let err = (pose.to_homogeneous() - fkine(&model, &q)).abs().max();
        assert!(
            err <= TOL,
            "state {n} (q = {q:?}): flange pose off fkine by {err:e}"
        );
    }
}

#[test]
fn inertials_are_the_model_links_in_their_dh_frames() {
    let model = Puma560::plant();
    let urdf = load_urdf();
    for l in &urdf.links {
        let Some(i) = l
            .name
            .strip_prefix("link")
            .and_then(|s| s.parse::<usize>().ok())
        else {
            assert!(l.inertial.is_none(), "{}: no inertial expected", l.name);
            continue;
        };
        let p = &model.links[i - 1];
        let Some(inertial) = &l.inertial else {
            assert_eq!(p.m, 0.0, "{}: massive link without inertial", l.name);
            continue;
        };
        assert_eq!(inertial.mass, p.m, "{} mass", l.name);
        // DH frame {i} sits in URDF link i at the origin of the next joint.
        let dh = urdf_joint_origin(&model, i - 1);
        let com = Frame {
            rotation: dh.rotation,
            translation: dh.translation + dh.rotation * p.r,
        };
        assert_frame_eq(
            &inertial.origin,
            &com,
            &format!("{} inertial origin", l.name),
        );
        let di = (inertial.inertia - p.inertia_com).abs().max();
        assert!(di <= TOL, "{} inertia off by {di:e}", l.name);
    }
}

#[test]
fn visuals_are_coloured_primitives() {
    let text = asset("puma560.urdf");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let robot = doc.root_element();
    let materials: Vec<&str> = robot
        .children()
        .filter(|n| n.has_tag_name("material"))
        .inspect(|m| {
            let rgba = child(*m, "color").and_then(|c| c.attribute("rgba"));
            assert!(
                rgba.is_some(),
                "material {:?} without rgba",
                m.attribute("name")
            );
        })
        .filter_map(|m| m.attribute("name"))
        .collect();
    for v in doc.descendants().filter(|n| n.has_tag_name("visual")) {
        let link = v.parent().and_then(|p| p.attribute("name")).unwrap_or("?");
        let g = child(v, "geometry").unwrap_or_else(|| panic!("{link}: visual without geometry"));
        let shapes: Vec<&str> = g
            .children()
            .filter(|n| n.is_element())
            .map(|n| n.tag_name().name())
            .collect();
        assert!(
            matches!(shapes.as_slice(), ["box"] | ["cylinder"] | ["sphere"]),
            "{link}: geometry {shapes:?} is not one primitive"
        );
        let m = child(v, "material").and_then(|m| m.attribute("name"));
        assert!(
            m.is_some_and(|m| materials.contains(&m)),
            "{link}: visual material {m:?} is not defined"
        );
    }
    assert!(!text.contains("<mesh"), "meshes need URLs; primitives only");
    let urdf = load_urdf();
    for l in urdf.links.iter().filter(|l| l.name != "world") {
        assert!(l.visuals > 0, "{} has no visual", l.name);
    }
}

/// Every leaf (panel id) of a layout split tree.
fn panel_ids(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        Value::Object(split) => {
            for side in ["first", "second"] {
                panel_ids(
                    split
                        .get(side)
                        .unwrap_or_else(|| panic!("split without {side}")),
                    out,
                );
            }
            let dir = split["direction"].as_str();
            assert!(
                matches!(dir, Some("row" | "column")),
                "split direction {dir:?}"
            );
        }
        other => panic!("unexpected layout node {other}"),
    }
}

#[test]
fn layout_has_the_urdf_view_the_plots_and_the_log() {
    let layout: Value =
        serde_json::from_str(&asset("puma_layout.json")).expect("puma_layout.json is valid JSON");
    for key in ["globalVariables", "userNodes", "playbackConfig"] {
        assert!(layout[key].is_object(), "{key}");
    }
    let configs = layout["configById"].as_object().expect("configById");
    let mut ids = Vec::new();
    panel_ids(&layout["layout"], &mut ids);
    ids.sort();
    let mut config_ids: Vec<String> = configs.keys().cloned().collect();
    config_ids.sort();
    assert_eq!(ids, config_ids, "panels of the split tree vs configById");

    let urdf_layers: Vec<&Value> = configs
        .iter()
        .filter(|(id, _)| id.starts_with("3D!"))
        .inspect(|(_, c)| assert_eq!(c["followTf"], "world"))
        .flat_map(|(_, c)| c["layers"].as_object().expect("3D layers").values())
        .filter(|l| l["layerId"] == "foxglove.Urdf")
        .collect();
    assert_eq!(urdf_layers.len(), 1, "one URDF layer in a 3D panel");
    assert_eq!(urdf_layers[0]["controlMode"], "transforms");
    assert_eq!(urdf_layers[0]["sourceType"], "url");

    let paths: Vec<&str> = configs
        .iter()
        .filter(|(id, _)| id.starts_with("Plot!"))
        .flat_map(|(_, c)| c["paths"].as_array().expect("plot paths"))
        .inspect(|p| {
            assert_eq!(p["enabled"], true);
            assert!(matches!(
                p["timestampMethod"].as_str(),
                Some("receiveTime" | "publishTime")
            ));
        })
        .map(|p| p["value"].as_str().expect("path value"))
        .collect();
    for prefix in [
        "/joint_states.joints[",
        "/joint_states/desired.joints[",
        "/tracking.e[",
        "/control.v_applied[",
        "/control.v_cmd[",
        "/timing.loop_latency_us",
    ] {
        assert!(
            paths.iter().any(|p| p.starts_with(prefix)),
            "no plot of {prefix}"
        );
    }

    let logs: Vec<&Value> = configs
        .iter()
        .filter(|(id, _)| id.starts_with("RosOut!"))
        .map(|(_, c)| c)
        .collect();
    assert_eq!(logs.len(), 1, "one Log panel");
    assert_eq!(logs[0]["topicToRender"], "/log");
}
