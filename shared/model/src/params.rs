//! The PUMA 560 parameters, exactly as Corke's Robotics Toolbox `Puma560` carries them.
//!
//! Provenance (copied into `shared/data/` with `PROVENANCE.md`):
//! - rigid body and drivetrain: `roboticstoolbox.models.DH.Puma560()`, roboticstoolbox-python
//!   1.5.0 (`data/puma560_params.json`), i.e. the Corke & Armstrong-Helouvry 1994 consensus data
//!   with the inertial data of Armstrong, Khatib & Burdick 1986;
//! - DC motors: `data/puma560_motors.json` (Corke, Robotica 14(4) 1996). **Low confidence:** `Km`
//!   of joints 1 and 3-6 are recalled, unchecked values (expected within ~10 %) and every `Ra` is an
//!   assumption of the order of magnitude. They set the input gain `K = |G| Km / Ra` and the
//!   back-EMF damping `G^2 Km Ke / Ra`, so they are fields of [`MotorParams`] that a scenario may
//!   override.
//!
//! Units are SI: m, rad, kg, kg m^2, N m, N m s/rad. `jm`, `b`, `tc` are motor-side values; the
//! toolbox reflects them to the link side as `G^2 Jm`, `G^2 B`, `|G| Tc`.

/// Number of joints.
pub const N_JOINTS: usize = 6;

/// Gravitational acceleration in the base frame (z up), m/s^2.
pub const GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// Voltage limit of every motor amplifier, V (paper, section 3: |V_i| <= 40 V).
pub const V_MAX: f64 = 40.0;

/// One link of the standard (distal) DH chain with its inertial and drivetrain parameters.
///
/// `A_i(q_i) = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)`; the inertial data are given in the link
/// frame `{i}` (after `A_i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkParams {
    /// DH link offset along z_{i-1}, m.
    pub d: f64,
    /// DH link length along x_i, m.
    pub a: f64,
    /// DH twist about x_i, rad.
    pub alpha: f64,
    /// Joint angle offset, rad (0 for every joint of this model).
    pub offset: f64,
    /// Joint limits `[lo, hi]`, rad.
    pub qlim: [f64; 2],
    /// Link mass, kg.
    pub m: f64,
    /// Centre of mass in the link frame, m.
    pub r: [f64; 3],
    /// Inertia tensor about the centre of mass, axes of the link frame, kg m^2.
    pub inertia: [[f64; 3]; 3],
    /// Motor rotor inertia (motor side), kg m^2.
    pub jm: f64,
    /// Motor viscous friction (motor side), N m s/rad.
    pub b: f64,
    /// Motor Coulomb friction `[Tc+, Tc-]` (motor side), N m; `Tc+` applies for a positive joint
    /// velocity, `Tc-` (negative) for a negative one.
    pub tc: [f64; 2],
    /// Gear ratio, motor angle / link angle (signed; only `G^2` and `|G|` are used).
    pub g: f64,
}

const fn diag(x: f64, y: f64, z: f64) -> [[f64; 3]; 3] {
    [[x, 0.0, 0.0], [0.0, y, 0.0], [0.0, 0.0, z]]
}

const HALF_PI: f64 = core::f64::consts::FRAC_PI_2;

/// The six links of `Puma560()` (roboticstoolbox-python 1.5.0), in joint order.
///
/// `m1 = 0`: Armstrong et al. give no mass for link 1; it drops out of the dynamics because
/// link 1 only rotates about its own axis (toolbox comment).
pub const PUMA560_LINKS: [LinkParams; N_JOINTS] = [
    LinkParams {
        d: 0.6718299999999999,
        a: 0.0,
        alpha: HALF_PI,
        offset: 0.0,
        qlim: [-2.792526803190927, 2.792526803190927],
        m: 0.0,
        r: [0.0, 0.0, 0.0],
        inertia: diag(0.0, 0.35, 0.0),
        jm: 0.0002,
        b: 0.00148,
        tc: [0.395, -0.435],
        g: -62.6111,
    },
    LinkParams {
        d: 0.0,
        a: 0.4318,
        alpha: 0.0,
        offset: 0.0,
        qlim: [-core::f64::consts::FRAC_PI_4, 3.9269908169872414],
        m: 17.4,
        r: [-0.3638, 0.006, 0.2275],
        inertia: diag(0.13, 0.524, 0.539),
        jm: 0.0002,
        b: 0.000817,
        tc: [0.126, -0.071],
        g: 107.815,
    },
    LinkParams {
        d: 0.15005,
        a: 0.0203,
        alpha: -HALF_PI,
        offset: 0.0,
        qlim: [-3.9269908169872414, core::f64::consts::FRAC_PI_4],
        m: 4.8,
        r: [-0.0203, -0.0141, 0.07],
        inertia: diag(0.066, 0.086, 0.0125),
        jm: 0.0002,
        b: 0.00138,
        tc: [0.132, -0.105],
        g: -53.7063,
    },
    LinkParams {
        d: 0.4318,
        a: 0.0,
        alpha: HALF_PI,
        offset: 0.0,
        qlim: [-1.9198621771937625, 2.9670597283903604],
        m: 0.82,
        r: [0.0, 0.019, 0.0],
        inertia: diag(0.0018, 0.0013, 0.0018),
        jm: 3.3e-05,
        b: 7.12e-05,
        tc: [0.0112, -0.0169],
        g: 76.0364,
    },
    LinkParams {
        d: 0.0,
        a: 0.0,
        alpha: -HALF_PI,
        offset: 0.0,
        qlim: [-1.7453292519943295, 1.7453292519943295],
        m: 0.34,
        r: [0.0, 0.0, 0.0],
        inertia: diag(0.0003, 0.0004, 0.0003),
        jm: 3.3e-05,
        b: 8.26e-05,
        tc: [0.00926, -0.0145],
        g: 71.923,
    },
    LinkParams {
        d: 0.0,
        a: 0.0,
        alpha: 0.0,
        offset: 0.0,
        qlim: [-4.642575810304916, 4.642575810304916],
        m: 0.09,
        r: [0.0, 0.0, 0.032],
        inertia: diag(0.00015, 0.00015, 4e-05),
        jm: 3.3e-05,
        b: 3.67e-05,
        tc: [0.00396, -0.0105],
        g: 76.686,
    },
];

/// DC motor electrical constants (motor side, SI), eq. 16-18 of the paper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorParams {
    /// Torque constant, N m/A. Joint 2 checked against Corke's RVC3 code; joints 1 and 3-6
    /// recalled, unchecked (**low confidence**, expected within ~10 %).
    pub km: [f64; N_JOINTS],
    /// Back-EMF constant, V s/rad; equal to `km` for a PM DC motor in SI units.
    pub ke: [f64; N_JOINTS],
    /// Armature resistance, ohm. **Assumption** (order of magnitude only, no verified primary
    /// value): treat as a tunable plant parameter.
    pub ra: [f64; N_JOINTS],
}

/// The motor constants of `data/puma560_motors.json`.
pub const PUMA560_MOTORS: MotorParams = MotorParams {
    km: [0.227, 0.228, 0.238, 0.0718, 0.0789, 0.061],
    ke: [0.227, 0.228, 0.238, 0.0718, 0.0789, 0.061],
    ra: [2.1, 2.1, 2.1, 6.7, 6.7, 6.7],
};

/// Named configurations of the toolbox model, rad.
pub mod configurations {
    use super::N_JOINTS;
    /// Zero angle pose.
    pub const QZ: [f64; N_JOINTS] = [0.0; N_JOINTS];
    /// Ready pose, arm up.
    pub const QR: [f64; N_JOINTS] = [
        0.0,
        core::f64::consts::FRAC_PI_2,
        -core::f64::consts::FRAC_PI_2,
        0.0,
        0.0,
        0.0,
    ];
    /// Stretched pose, arm horizontal.
    pub const QS: [f64; N_JOINTS] = [0.0, 0.0, -core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    /// Nominal table-top pose.
    pub const QN: [f64; N_JOINTS] = [
        0.0,
        core::f64::consts::FRAC_PI_4,
        -core::f64::consts::PI,
        0.0,
        core::f64::consts::FRAC_PI_4,
        0.0,
    ];
}
