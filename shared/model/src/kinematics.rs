//! Forward kinematics (standard DH) and the geometric Jacobian in the base frame.
//!
//! `A_i(q_i) = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`, `T_0^6 = A_1 ... A_6` (base and tool
//! are the identity, as in the toolbox model). Every function is allocation-free.

use crate::model::{Link, Puma560};
use crate::params::N_JOINTS;
use crate::{Mat3, Mat4, Mat6, Vec3, Vec6};

/// Sine and cosine of every joint angle (offset included), computed once per state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrig {
    /// cos(q_i + offset_i).
    pub c: [f64; N_JOINTS],
    /// sin(q_i + offset_i).
    pub s: [f64; N_JOINTS],
}

impl JointTrig {
    /// Evaluate the trigonometry of `q`.
    #[inline]
    pub fn new(model: &Puma560, q: &Vec6) -> Self {
        let mut c = [0.0; N_JOINTS];
        let mut s = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let (si, ci) = (q[i] + model.links[i].offset).sin_cos();
            c[i] = ci;
            s[i] = si;
        }
        JointTrig { c, s }
    }
}

/// `R_i v`: a vector in link frame `{i}` expressed in `{i-1}`, with `R_i = Rz(q) Rx(alpha)`.
#[inline(always)]
pub(crate) fn rot(l: &Link, c: f64, s: f64, v: &Vec3) -> Vec3 {
    // Rx(alpha) v
    let y = l.cos_alpha * v.y - l.sin_alpha * v.z;
    let z = l.sin_alpha * v.y + l.cos_alpha * v.z;
    // Rz(q) (v.x, y, z)
    Vec3::new(c * v.x - s * y, s * v.x + c * y, z)
}

/// `R_i^T v`: a vector in `{i-1}` expressed in `{i}`.
#[inline(always)]
pub(crate) fn rot_t(l: &Link, c: f64, s: f64, v: &Vec3) -> Vec3 {
    // Rz(-q) v
    let x = c * v.x + s * v.y;
    let y = -s * v.x + c * v.y;
    // Rx(-alpha) (x, y, v.z)
    Vec3::new(
        x,
        l.cos_alpha * y + l.sin_alpha * v.z,
        -l.sin_alpha * y + l.cos_alpha * v.z,
    )
}

/// The rotation `R_i = Rz(q) Rx(alpha)` of one DH link.
#[inline]
pub fn link_rotation(l: &Link, c: f64, s: f64) -> Mat3 {
    let (ca, sa) = (l.cos_alpha, l.sin_alpha);
    Mat3::new(c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca)
}

/// Origin of `{i}` in `{i-1}` coordinates: `(a cos q, a sin q, d)`.
#[inline]
pub fn link_translation(l: &Link, c: f64, s: f64) -> Vec3 {
    Vec3::new(l.a * c, l.a * s, l.d)
}

/// A rigid transform: rotation and translation (the frame's axes and origin in the parent frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Orientation.
    pub rotation: Mat3,
    /// Origin, m.
    pub translation: Vec3,
}

impl Frame {
    /// The identity transform.
    pub fn identity() -> Self {
        Frame {
            rotation: Mat3::identity(),
            translation: Vec3::zeros(),
        }
    }

    /// `self * other`.
    #[inline]
    pub fn compose(&self, other: &Frame) -> Frame {
        Frame {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The 4x4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> Mat4 {
        let mut t = Mat4::identity();
        t.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation);
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        t
    }
}

/// The link transform `A_i` of joint `i` (0-based).
#[inline]
pub fn link_transform(model: &Puma560, trig: &JointTrig, i: usize) -> Frame {
    let l = &model.links[i];
    Frame {
        rotation: link_rotation(l, trig.c[i], trig.s[i]),
        translation: link_translation(l, trig.c[i], trig.s[i]),
    }
}

/// Every link frame in the base frame: element `i` is `T_0^{i+1} = A_1 ... A_{i+1}`.
pub fn link_frames(model: &Puma560, q: &Vec6) -> [Frame; N_JOINTS] {
    let trig = JointTrig::new(model, q);
    let mut frames = [Frame::identity(); N_JOINTS];
    let mut t = Frame::identity();
    for (i, frame) in frames.iter_mut().enumerate() {
        t = t.compose(&link_transform(model, &trig, i));
        *frame = t;
    }
    frames
}

/// Forward kinematics `T_0^6` as a homogeneous matrix (the toolbox's `fkine`).
pub fn fkine(model: &Puma560, q: &Vec6) -> Mat4 {
    link_frames(model, q)[N_JOINTS - 1].to_homogeneous()
}

/// Origin of frame 6 in the base frame, m. For this arm (a4 = a5 = a6 = d5 = d6 = 0) it is the
/// wrist centre, and it does not depend on q4..q6.
pub fn wrist_centre(model: &Puma560, q: &Vec6) -> Vec3 {
    link_frames(model, q)[N_JOINTS - 1].translation
}

/// The geometric Jacobian of the frame-6 origin in the base frame, rows `[v; w]` (the toolbox's
/// `jacob0`): column `i` is `[z_{i-1} x (o_6 - o_{i-1}); z_{i-1}]`.
pub fn jacobian(model: &Puma560, q: &Vec6) -> Mat6 {
    let frames = link_frames(model, q);
    let o6 = frames[N_JOINTS - 1].translation;
    let mut j = Mat6::zeros();
    for i in 0..N_JOINTS {
        let (z, o) = if i == 0 {
            (Vec3::z(), Vec3::zeros())
        } else {
            (
                frames[i - 1].rotation.column(2).into_owned(),
                frames[i - 1].translation,
            )
        };
        let v = z.cross(&(o6 - o));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
    }
    j
}

/// One of the two solutions of a closed-form inverse-kinematics step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sign {
    /// The `+` root.
    Plus,
    /// The `-` root.
    Minus,
}

impl Sign {
    #[inline]
    fn value(self) -> f64 {
        match self {
            Sign::Plus => 1.0,
            Sign::Minus => -1.0,
        }
    }
}

/// Which of the four closed-form wrist-centre solutions to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct IkBranch {
    /// Sign of the horizontal reach `r` of the wrist centre in the arm plane (`Plus`: the wrist
    /// is in front of the shoulder).
    pub reach: Sign,
    /// Sign of `q3 + atan2(d4, a3)` (the elbow configuration).
    pub elbow: Sign,
}

impl Default for IkBranch {
    /// The docs/paper.md branch: through `q1..q3 = (0.871, 0.006, 0.143)` rad at the start of the
    /// butterfly.
    fn default() -> Self {
        IkBranch {
            reach: Sign::Plus,
            elbow: Sign::Plus,
        }
    }
}

/// Why a wrist-centre point has no inverse-kinematics solution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The point is closer to the base axis than the shoulder offset `d3`.
    #[error("point ({x:.4}, {y:.4}, {z:.4}) m is inside the shoulder-offset cylinder (radius {d3} m) and cannot be reached")]
    InsideShoulderOffset {
        /// Base-frame x, m.
        x: f64,
        /// Base-frame y, m.
        y: f64,
        /// Base-frame z, m.
        z: f64,
        /// Shoulder offset, m.
        d3: f64,
    },
    /// The point is outside the arm's reach (or inside its inner hole).
    #[error("point ({x:.4}, {y:.4}, {z:.4}) m is out of the arm's reach ({distance:.4} m from the shoulder; reachable {min:.4}..{max:.4} m)")]
    OutOfReach {
        /// Base-frame x, m.
        x: f64,
        /// Base-frame y, m.
        y: f64,
        /// Base-frame z, m.
        z: f64,
        /// Distance from the shoulder in the arm plane, m.
        distance: f64,
        /// Smallest reachable distance, m.
        min: f64,
        /// Largest reachable distance, m.
        max: f64,
    },
    /// The point is not finite.
    #[error("point ({x}, {y}, {z}) is not finite")]
    NotFinite {
        /// Base-frame x.
        x: f64,
        /// Base-frame y.
        y: f64,
        /// Base-frame z.
        z: f64,
    },
}

/// The constants of the PUMA's regional structure used by the closed-form wrist kinematics:
/// `d1` (shoulder height), `a2` (upper arm), `d3` (shoulder offset), `a3`, `d4` (forearm).
/// Valid for the PUMA 560 DH table (alpha = (pi/2, 0, -pi/2, ...), a1 = d2 = 0, offsets 0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ArmGeometry {
    d1: f64,
    a2: f64,
    d3: f64,
    a3: f64,
    d4: f64,
}

impl ArmGeometry {
    fn of(model: &Puma560) -> Self {
        ArmGeometry {
            d1: model.links[0].d,
            a2: model.links[1].a,
            d3: model.links[2].d,
            a3: model.links[2].a,
            d4: model.links[3].d,
        }
    }
}

/// Closed-form inverse kinematics of the wrist centre (frame-6 origin) for `q4..q6 = 0`:
/// `q1..q3` such that `wrist_centre(q) = p`.
pub fn wrist_centre_ik(model: &Puma560, p: &Vec3, branch: IkBranch) -> Result<Vec3, IkError> {
    let g = ArmGeometry::of(model);
    let (x, y, z) = (p.x, p.y, p.z);
    if !(x.is_finite() && y.is_finite() && z.is_finite()) {
        return Err(IkError::NotFinite { x, y, z });
    }
    let rr = x * x + y * y - g.d3 * g.d3;
    if rr < 0.0 {
        return Err(IkError::InsideShoulderOffset { x, y, z, d3: g.d3 });
    }
    let r = branch.reach.value() * rr.sqrt();
    let q1 = y.atan2(x) - (-g.d3).atan2(r);
    let zeta = z - g.d1;
    let l = (g.a3 * g.a3 + g.d4 * g.d4).sqrt();
    let phi = g.d4.atan2(g.a3);
    let dist2 = r * r + zeta * zeta;
    let cos_elbow = (dist2 - g.a2 * g.a2 - l * l) / (2.0 * g.a2 * l);
    if !(-1.0..=1.0).contains(&cos_elbow) {
        return Err(IkError::OutOfReach {
            x,
            y,
            z,
            distance: dist2.sqrt(),
            min: (g.a2 - l).abs(),
            max: g.a2 + l,
        });
    }
    let elbow = branch.elbow.value() * cos_elbow.acos();
    let q3 = elbow - phi;
    let q2 = zeta.atan2(r) - (l * elbow.sin()).atan2(g.a2 + l * elbow.cos());
    Ok(Vec3::new(wrap(q1), wrap(q2), wrap(q3)))
}

/// Wrap an angle into (-pi, pi].
fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * core::f64::consts::PI;
    let mut w = a % two_pi;
    if w > core::f64::consts::PI {
        w -= two_pi;
    } else if w <= -core::f64::consts::PI {
        w += two_pi;
    }
    w
}

/// Wrist-centre position, its 3x3 Jacobian with respect to `q1..q3`, and the velocity-product
/// acceleration `J_dot(q) qd`, in closed form (for the Cartesian reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristKinematics {
    /// Wrist-centre position in the base frame, m.
    pub position: Vec3,
    /// `d position / d (q1, q2, q3)`, m/rad.
    pub jacobian: Mat3,
    /// `J_dot qd`, m/s^2: the wrist-centre acceleration for `qdd = 0`.
    pub jdot_qd: Vec3,
}

/// Evaluate [`WristKinematics`] at `q1..q3` moving with `qd1..qd3`.
pub fn wrist_kinematics(model: &Puma560, q: &Vec3, qd: &Vec3) -> WristKinematics {
    let g = ArmGeometry::of(model);
    let (s1, c1) = q[0].sin_cos();
    let (s2, c2) = q[1].sin_cos();
    let (s23, c23) = (q[1] + q[2]).sin_cos();
    // Arm-plane coordinates: reach r and height zeta above the shoulder.
    let a = g.a3 * s23 + g.d4 * c23;
    let b = g.a3 * c23 - g.d4 * s23;
    let r = g.a2 * c2 + b;
    let zeta = g.a2 * s2 + a;
    // Partial derivatives in the arm plane.
    let (r_2, r_3) = (-zeta, -a);
    let (z_2, z_3) = (r, b);
    let (w1, w2, w3) = (qd[0], qd[1], qd[2]);
    let w23 = w2 + w3;
    let r_dot = r_2 * w2 + r_3 * w3;
    // Velocity-product accelerations of r and zeta (qdd = 0).
    let r_ddot = -(g.a2 * c2 * w2 + b * w23) * w2 - b * w23 * w3;
    let z_ddot = -(g.a2 * s2 * w2 + a * w23) * w2 - a * w23 * w3;
    let position = Vec3::new(c1 * r + s1 * g.d3, s1 * r - c1 * g.d3, g.d1 + zeta);
    let jacobian = Mat3::new(
        -s1 * r + c1 * g.d3,
        c1 * r_2,
        c1 * r_3,
        c1 * r + s1 * g.d3,
        s1 * r_2,
        s1 * r_3,
        0.0,
        z_2,
        z_3,
    );
    let jdot_qd = Vec3::new(
        -c1 * w1 * w1 * r - 2.0 * s1 * w1 * r_dot + c1 * r_ddot - s1 * w1 * w1 * g.d3,
        -s1 * w1 * w1 * r + 2.0 * c1 * w1 * r_dot + s1 * r_ddot + c1 * w1 * w1 * g.d3,
        z_ddot,
    );
    WristKinematics {
        position,
        jacobian,
        jdot_qd,
    }
}

/// Frame names of the arm as the URDF (`foxglove/puma560.urdf`) and `/tf` name them, from the
/// world down to the flange.
pub const TF_FRAMES: [&str; 9] = [
    "world",
    "base_link",
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "flange",
];

/// The chain `base_link -> link1 -> ... -> link6 -> flange` as URDF joints see it.
///
/// Standard DH frames cannot be URDF link frames when `a != 0` (a URDF joint is a fixed origin,
/// then a rotation about an axis through the child's origin, while `A_i = Rz(q_i) Tz(d_i)
/// Tx(a_i) Rx(alpha_i)` rotates first), so the product is split differently:
/// - `base_link -> link1 = Rz(q1)`;
/// - `link(i-1) -> link(i) = Tz(d_(i-1)) Tx(a_(i-1)) Rx(alpha_(i-1)) Rz(q_i)` for i = 2..6;
/// - `link6 -> flange = Tz(d6) Tx(a6) Rx(alpha6)` (fixed).
///
/// Element `j` is the transform of URDF joint `j` (parent `TF_FRAMES[j + 1]`, child
/// `TF_FRAMES[j + 2]`); their product equals `A_1 ... A_6`. The world -> base_link transform is
/// the identity.
pub fn urdf_chain(model: &Puma560, q: &Vec6) -> [Frame; N_JOINTS + 1] {
    let trig = JointTrig::new(model, q);
    let rz = |i: usize| Frame {
        rotation: Mat3::new(
            trig.c[i], -trig.s[i], 0.0, trig.s[i], trig.c[i], 0.0, 0.0, 0.0, 1.0,
        ),
        translation: Vec3::zeros(),
    };
    let fixed = |i: usize| urdf_joint_origin(model, i);
    let mut chain = [Frame::identity(); N_JOINTS + 1];
    chain[0] = rz(0);
    for i in 1..N_JOINTS {
        chain[i] = fixed(i - 1).compose(&rz(i));
    }
    chain[N_JOINTS] = fixed(N_JOINTS - 1);
    chain
}

/// The fixed part `Tz(d_i) Tx(a_i) Rx(alpha_i)` of DH row `i` (0-based): the `origin` of the
/// URDF joint that follows link `i + 1` (`xyz = (a_i, 0, d_i)`, `rpy = (alpha_i, 0, 0)`).
pub fn urdf_joint_origin(model: &Puma560, i: usize) -> Frame {
    let l = &model.links[i];
    Frame {
        rotation: Mat3::new(
            1.0,
            0.0,
            0.0,
            0.0,
            l.cos_alpha,
            -l.sin_alpha,
            0.0,
            l.sin_alpha,
            l.cos_alpha,
        ),
        translation: Vec3::new(l.a, 0.0, l.d),
    }
}
