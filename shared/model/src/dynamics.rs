//! Rigid-body dynamics of the PUMA 560 with its actuators: `M(q) qdd + h(q, qd) = tau` (eq. 17).
//!
//! - [`inverse_dynamics`]: recursive Newton-Euler in the DH link frames (the toolbox's `rne`),
//!   plus `G^2 Jm qdd`, friction and back-EMF damping from [`crate::model::Actuators`];
//! - [`mass_matrix`]: composite rigid body algorithm in the link frames, plus `diag(G^2 Jm)`;
//! - [`gravity_torque`], [`coriolis_qd`] and [`bias_torque`] (`h`) as special cases of the RNE;
//! - [`forward_dynamics`]: `qdd = M^-1 (tau - h)` by a Cholesky factorisation of `M`.
//!
//! Pure, allocation-free functions on fixed-size nalgebra types.

use crate::kinematics::{link_translation, rot, rot_t, JointTrig};
use crate::model::Puma560;
use crate::params::N_JOINTS;
use crate::{Mat3, Mat6, Vec3, Vec6};
use nalgebra::Cholesky;

/// Why a dynamics evaluation could not produce a result.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// The mass matrix is not numerically positive definite (a non-finite state or a model with
    /// a non-positive inertia).
    #[error("the mass matrix is not positive definite (non-finite state or invalid model)")]
    MassMatrixNotPositiveDefinite,
}

/// Rigid-body RNE: `M_rb(q) qdd + C(q, qd) qd + g(q)` for the gravity vector `gravity`
/// (base frame; the base is given the acceleration `-gravity`, as in the toolbox).
#[inline]
fn rne_rigid(model: &Puma560, trig: &JointTrig, qd: &Vec6, qdd: &Vec6, gravity: &Vec3) -> Vec6 {
    let links = &model.links;
    let mut w = Vec3::zeros();
    let mut wd = Vec3::zeros();
    let mut vd = -gravity;
    let mut force = [Vec3::zeros(); N_JOINTS];
    let mut moment = [Vec3::zeros(); N_JOINTS];

    // Outward recursion: angular velocity and acceleration of link i, linear acceleration of
    // the origin of {i}, all in {i} coordinates.
    for i in 0..N_JOINTS {
        let l = &links[i];
        let (c, s) = (trig.c[i], trig.s[i]);
        // w x (0, 0, qd_i)
        let w_cross_z = Vec3::new(w.y * qd[i], -w.x * qd[i], 0.0);
        wd = rot_t(l, c, s, &(wd + Vec3::new(0.0, 0.0, qdd[i]) + w_cross_z));
        w = rot_t(l, c, s, &(w + Vec3::new(0.0, 0.0, qd[i])));
        vd = wd.cross(&l.p_star) + w.cross(&w.cross(&l.p_star)) + rot_t(l, c, s, &vd);
        // Inertial force of link i, and its moment about the origin of {i}.
        let h = &l.first_moment;
        force[i] = vd * l.m + wd.cross(h) + w.cross(&w.cross(h));
        moment[i] = l.inertia_origin * wd + w.cross(&(l.inertia_origin * w)) + h.cross(&vd);
    }

    // Inward recursion: force and moment (about the origin of {i-1}) that link i-1 exerts on
    // link i, in {i} coordinates; the joint torque is the moment about z_{i-1}.
    let mut tau = Vec6::zeros();
    let mut f = Vec3::zeros();
    let mut n = Vec3::zeros();
    for i in (0..N_JOINTS).rev() {
        let l = &links[i];
        let (f_next, n_next) = if i + 1 < N_JOINTS {
            let ln = &links[i + 1];
            let (c, s) = (trig.c[i + 1], trig.s[i + 1]);
            (rot(ln, c, s, &f), rot(ln, c, s, &n))
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        f = f_next + force[i];
        n = n_next + l.p_star.cross(&f) + moment[i];
        // z_{i-1} in {i} coordinates is (0, sin alpha, cos alpha).
        tau[i] = n.y * l.sin_alpha + n.z * l.cos_alpha;
    }
    tau
}

/// Inverse dynamics `tau = M(q) qdd + h(q, qd)` (the toolbox's `rne`, with the actuator terms
/// of the model: `G^2 Jm qdd + G^2 B qd + |G| Tc + G^2 Km Ke / Ra qd`).
pub fn inverse_dynamics(model: &Puma560, q: &Vec6, qd: &Vec6, qdd: &Vec6) -> Vec6 {
    let trig = JointTrig::new(model, q);
    rne_rigid(model, &trig, qd, qdd, &model.gravity)
        + model.actuators.armature.component_mul(qdd)
        + model.actuators.velocity_torque(qd)
}

/// Gravity torque `g(q)`: the torque the joints must supply to hold the arm still (the
/// toolbox's `gravload`).
pub fn gravity_torque(model: &Puma560, q: &Vec6) -> Vec6 {
    let trig = JointTrig::new(model, q);
    rne_rigid(model, &trig, &Vec6::zeros(), &Vec6::zeros(), &model.gravity)
}

/// Centrifugal and Coriolis torque `C(q, qd) qd` (rigid body only, as the toolbox's
/// `coriolis(q, qd) @ qd`).
pub fn coriolis_qd(model: &Puma560, q: &Vec6, qd: &Vec6) -> Vec6 {
    let trig = JointTrig::new(model, q);
    rne_rigid(model, &trig, qd, &Vec6::zeros(), &Vec3::zeros())
}

/// `h(q, qd)` of eq. 17-18: `C(q, qd) qd + g(q)` plus friction and back-EMF damping.
pub fn bias_torque(model: &Puma560, q: &Vec6, qd: &Vec6) -> Vec6 {
    let trig = JointTrig::new(model, q);
    bias_with_trig(model, &trig, qd)
}

#[inline]
fn bias_with_trig(model: &Puma560, trig: &JointTrig, qd: &Vec6) -> Vec6 {
    rne_rigid(model, trig, qd, &Vec6::zeros(), &model.gravity) + model.actuators.velocity_torque(qd)
}

/// A symmetric 3x3 matrix (an inertia tensor), six numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sym3 {
    xx: f64,
    yy: f64,
    zz: f64,
    xy: f64,
    xz: f64,
    yz: f64,
}

impl Sym3 {
    #[inline(always)]
    fn of(m: &Mat3) -> Self {
        Sym3 {
            xx: m[(0, 0)],
            yy: m[(1, 1)],
            zz: m[(2, 2)],
            xy: m[(0, 1)],
            xz: m[(0, 2)],
            yz: m[(1, 2)],
        }
    }

    #[inline(always)]
    fn add(&self, o: &Sym3) -> Sym3 {
        Sym3 {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yz: self.yz + o.yz,
        }
    }

    /// `Rx I Rx^T` for a rotation about x with cosine `c`, sine `s`.
    #[inline(always)]
    fn rotate_x(&self, c: f64, s: f64) -> Sym3 {
        let (cc, ss, cs) = (c * c, s * s, c * s);
        Sym3 {
            xx: self.xx,
            xy: c * self.xy - s * self.xz,
            xz: s * self.xy + c * self.xz,
            yy: cc * self.yy - 2.0 * cs * self.yz + ss * self.zz,
            zz: ss * self.yy + 2.0 * cs * self.yz + cc * self.zz,
            yz: cs * (self.yy - self.zz) + (cc - ss) * self.yz,
        }
    }

    /// `Rz I Rz^T` for a rotation about z with cosine `c`, sine `s`.
    #[inline(always)]
    fn rotate_z(&self, c: f64, s: f64) -> Sym3 {
        let (cc, ss, cs) = (c * c, s * s, c * s);
        Sym3 {
            zz: self.zz,
            xz: c * self.xz - s * self.yz,
            yz: s * self.xz + c * self.yz,
            xx: cc * self.xx - 2.0 * cs * self.xy + ss * self.yy,
            yy: ss * self.xx + 2.0 * cs * self.xy + cc * self.yy,
            xy: cs * (self.xx - self.yy) + (cc - ss) * self.xy,
        }
    }

    /// The inertia about a point `-p` from the current one, for a body of mass `m` whose first
    /// moment about the current point is `h`: `I + (2 p.h + m |p|^2) E - (p h^T + h p^T + m p p^T)`.
    #[inline(always)]
    fn shift(&self, p: &Vec3, h: &Vec3, m: f64) -> Sym3 {
        let diag = 2.0 * p.dot(h) + m * p.norm_squared();
        Sym3 {
            xx: self.xx + diag - 2.0 * p.x * h.x - m * p.x * p.x,
            yy: self.yy + diag - 2.0 * p.y * h.y - m * p.y * p.y,
            zz: self.zz + diag - 2.0 * p.z * h.z - m * p.z * p.z,
            xy: self.xy - (p.x * h.y + h.x * p.y + m * p.x * p.y),
            xz: self.xz - (p.x * h.z + h.x * p.z + m * p.x * p.z),
            yz: self.yz - (p.y * h.z + h.y * p.z + m * p.y * p.z),
        }
    }
}

/// Composite rigid body algorithm in the DH link frames.
#[inline]
fn crba(model: &Puma560, trig: &JointTrig) -> Mat6 {
    let links = &model.links;
    let mut m = Mat6::zeros();
    // Composite body of links i..6: mass, first moment and inertia about the origin of {i-1},
    // in {i-1} coordinates, i.e. where joint i's axis (z through the origin) lives.
    let mut mass = 0.0;
    let mut h = Vec3::zeros();
    let mut inertia = Sym3::of(&Mat3::zeros());
    // Saved per joint for the off-diagonal pass: n = I z and f = z x h in {i-1}.
    let mut n_axis = [Vec3::zeros(); N_JOINTS];
    let mut f_axis = [Vec3::zeros(); N_JOINTS];
    for i in (0..N_JOINTS).rev() {
        let l = &links[i];
        let (c, s) = (trig.c[i], trig.s[i]);
        // Add link i (in {i}, about its origin) to the composite of links i+1.. (already in {i}).
        mass += l.m;
        h += l.first_moment;
        inertia = inertia.add(&Sym3::of(&l.inertia_origin));
        // Rotate the composite into {i-1} axes (R_i = Rz(q) Rx(alpha)), then move it from o_i
        // to o_{i-1}.
        let h_rot = rot(l, c, s, &h);
        let p = link_translation(l, c, s);
        inertia = inertia
            .rotate_x(l.cos_alpha, l.sin_alpha)
            .rotate_z(c, s)
            .shift(&p, &h_rot, mass);
        h = h_rot + p * mass;
        m[(i, i)] = inertia.zz;
        n_axis[i] = Vec3::new(inertia.xz, inertia.yz, inertia.zz);
        f_axis[i] = Vec3::new(-h.y, h.x, 0.0);
    }
    // Off-diagonal: carry the spatial force of joint i's unit motion down the chain.
    for i in (1..N_JOINTS).rev() {
        let mut n = n_axis[i];
        let mut f = f_axis[i];
        for k in (0..i).rev() {
            // From the axes of frame {k+1} to those of {k} (the frame of joint k's axis).
            let l = &links[k];
            let (c, s) = (trig.c[k], trig.s[k]);
            f = rot(l, c, s, &f);
            n = rot(l, c, s, &n) + link_translation(l, c, s).cross(&f);
            m[(k, i)] = n.z;
            m[(i, k)] = n.z;
        }
    }
    m
}

/// Joint-space mass matrix `M(q)` (the toolbox's `inertia`), including `diag(G^2 Jm)`.
pub fn mass_matrix(model: &Puma560, q: &Vec6) -> Mat6 {
    let trig = JointTrig::new(model, q);
    mass_with_trig(model, &trig)
}

#[inline]
fn mass_with_trig(model: &Puma560, trig: &JointTrig) -> Mat6 {
    let mut m = crba(model, trig);
    for i in 0..N_JOINTS {
        m[(i, i)] += model.actuators.armature[i];
    }
    m
}

/// `M(q)` and `h(q, qd)` together, sharing the trigonometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsTerms {
    /// Mass matrix `M(q)`, kg m^2.
    pub mass: Mat6,
    /// `h(q, qd)`, N m.
    pub bias: Vec6,
}

/// Evaluate `M(q)` and `h(q, qd)`.
pub fn dynamics_terms(model: &Puma560, q: &Vec6, qd: &Vec6) -> DynamicsTerms {
    let trig = JointTrig::new(model, q);
    DynamicsTerms {
        mass: mass_with_trig(model, &trig),
        bias: bias_with_trig(model, &trig, qd),
    }
}

/// Solve `mass x = rhs` by Cholesky.
#[inline]
pub fn solve_spd(mass: &Mat6, rhs: &Vec6) -> Result<Vec6, DynamicsError> {
    Cholesky::new(*mass)
        .map(|ch| ch.solve(rhs))
        .ok_or(DynamicsError::MassMatrixNotPositiveDefinite)
}

/// Forward dynamics `qdd = M(q)^-1 (tau - h(q, qd))` (the toolbox's `accel`).
pub fn forward_dynamics(
    model: &Puma560,
    q: &Vec6,
    qd: &Vec6,
    tau: &Vec6,
) -> Result<Vec6, DynamicsError> {
    let terms = dynamics_terms(model, q, qd);
    solve_spd(&terms.mass, &(tau - terms.bias))
}

/// Kinetic energy `0.5 qd^T M(q) qd`, J.
pub fn kinetic_energy(model: &Puma560, q: &Vec6, qd: &Vec6) -> f64 {
    0.5 * qd.dot(&(mass_matrix(model, q) * qd))
}
