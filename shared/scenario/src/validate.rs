//! The accepted range of every scenario value ([`Scenario::validate`]), checked after
//! loading and after every override: duration and step, reference, plant, motor constants,
//! gains, real-time settings and the start of each fault.

use crate::faults::FaultSpec;
use crate::realtime::Handoff;
use crate::reference::ReferenceSpec;
use crate::{Scenario, ScenarioError};
use puma_model::model::Puma560;
use puma_model::params::PUMA560_MOTORS;
use puma_model::trajectory::{Butterfly, JointElliptic};
use puma_model::{Vec6, N_JOINTS};

/// Motor constants (`model.km`, `model.ke`, `model.ra`) are accepted within this factor of the
/// PUMA 560's.
pub const MOTOR_RANGE: f64 = 10.0;
/// Largest step accepted, s.
pub const MAX_DT_S: f64 = 0.01;
/// Smallest step accepted, s (0.1 ms: a 10 kHz loop; finer steps only make a run endless).
pub const MIN_DT_S: f64 = 1e-4;
/// Longest run accepted, s: none (a run's memory does not grow with its length); `inf` runs
/// until a signal stops it.
pub const MAX_DURATION_S: f64 = f64::INFINITY;

impl Scenario {
    fn error(&self, key: &str, message: String) -> ScenarioError {
        ScenarioError {
            file: self.path.clone(),
            key: key.to_string(),
            message,
        }
    }

    /// Check every value against its accepted range.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        // Any positive length; `inf` (`--duration forever`) runs until a signal stops it.
        if self.duration_s.is_nan() || self.duration_s <= 0.0 {
            return Err(self.error(
                "duration_s",
                format!(
                    "{} is out of range: accepted > 0 s (or inf: run until stopped)",
                    self.duration_s
                ),
            ));
        }
        if !(self.dt_s.is_finite() && (MIN_DT_S..=MAX_DT_S).contains(&self.dt_s)) {
            return Err(self.error(
                "dt_s",
                format!(
                    "{} is out of range: accepted {MIN_DT_S} to {MAX_DT_S} s (0.1 to 10 ms)",
                    self.dt_s
                ),
            ));
        }
        if self.duration_s < self.dt_s {
            return Err(self.error(
                "duration_s",
                format!(
                    "{} s is shorter than one step (dt_s = {} s)",
                    self.duration_s, self.dt_s
                ),
            ));
        }
        let model = self.nominal_model();
        self.validate_reference(&model)?;
        self.validate_plant()?;
        self.validate_model()?;
        self.validate_gains()?;
        self.validate_realtime()?;
        for (i, f) in self.faults.iter().enumerate() {
            self.validate_fault_time(f, &format!("fault[{i}]"))?;
        }
        Ok(())
    }

    /// A fault must start within the run.
    pub fn validate_fault_time(&self, f: &FaultSpec, origin: &str) -> Result<(), ScenarioError> {
        let (start, _) = f.interval();
        if start >= self.duration_s {
            return Err(self.error(
                origin,
                format!(
                    "{} starts at {start} s, after the end of the run; accepted: a start in [0, {}) s",
                    f.kind(),
                    self.duration_s
                ),
            ));
        }
        Ok(())
    }

    fn validate_realtime(&self) -> Result<(), ScenarioError> {
        let r = &self.realtime;
        if r.wake_lead_us > 500 {
            return Err(self.error(
                "realtime.wake_lead_us",
                format!("{} is out of range: accepted 0..=500 us", r.wake_lead_us),
            ));
        }
        if r.max_consecutive_misses == 0 {
            return Err(self.error(
                "realtime.max_consecutive_misses",
                "0 is out of range: accepted >= 1".into(),
            ));
        }
        for (key, p) in [
            ("realtime.priority_supervisor", r.priority_supervisor),
            ("realtime.priority_plant", r.priority_plant),
            ("realtime.priority_controller", r.priority_controller),
        ] {
            if !(1..=99).contains(&p) {
                return Err(self.error(
                    key,
                    format!("{p} is out of range: accepted 1..=99 (SCHED_FIFO priorities)"),
                ));
            }
        }
        for (key, c) in [
            ("realtime.core_supervisor", r.core_supervisor),
            ("realtime.core_plant", r.core_plant),
            ("realtime.core_controller", r.core_controller),
        ] {
            if c >= 1024 {
                return Err(self.error(
                    key,
                    format!("{c} is out of range: accepted a core number < 1024"),
                ));
            }
        }
        if r.handoff == Handoff::TimedPoll {
            self.validate_poll()?;
        }
        Ok(())
    }

    /// The `timed-poll` knobs fit the period: a poll longer than a period would run into the
    /// next tick. (Checked for every scenario that asks for `timed-poll`, and by the supervisor
    /// when `--handoff timed-poll` asks for it.)
    pub fn validate_poll(&self) -> Result<(), ScenarioError> {
        let r = &self.realtime;
        let period_us = (self.dt_s * 1e6).floor() as u64;
        for (key, v) in [
            ("realtime.poll_lead_us", r.poll_lead_us),
            ("realtime.poll_window_us", r.poll_window_us),
        ] {
            if v == 0 || v >= period_us {
                return Err(self.error(
                    key,
                    format!(
                        "{v} is out of range: accepted 1..{period_us} us (more than 0, less than one period, dt_s = {} s)",
                        self.dt_s
                    ),
                ));
            }
        }
        if r.poll_offset_us >= period_us {
            return Err(self.error(
                "realtime.poll_offset_us",
                format!(
                    "{} is out of range: accepted 0..{period_us} us (0: learnt; else less than one period, dt_s = {} s)",
                    r.poll_offset_us, self.dt_s
                ),
            ));
        }
        // A poller takes its core while it polls: the process it waits for must not be the
        // one it keeps from running.
        let [sup, plant, controller] = r.cores(Handoff::TimedPoll);
        if plant == controller {
            return Err(self.error(
                "realtime.core_plant",
                format!(
                    "plant and controller share core {plant}; timed-poll needs them on different cores (the plant polls for the voltage the controller computes); accepted: realtime.core_plant != realtime.core_controller"
                ),
            ));
        }
        for (key, core, prio, who) in [
            ("realtime.priority_plant", plant, r.priority_plant, "plant"),
            (
                "realtime.priority_controller",
                controller,
                r.priority_controller,
                "controller",
            ),
        ] {
            if core == sup && prio >= r.priority_supervisor {
                return Err(self.error(
                    key,
                    format!(
                        "{prio}: the {who} shares core {core} with the supervisor and would poll ahead of it; timed-poll needs it below realtime.priority_supervisor ({}); accepted: 1..{}",
                        r.priority_supervisor, r.priority_supervisor
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_reference(&self, model: &Puma560) -> Result<(), ScenarioError> {
        match &self.reference {
            ReferenceSpec::JointElliptic(j) => self.validate_elliptic(j, model),
            ReferenceSpec::Butterfly(b) => self.validate_butterfly(b, model),
        }
    }

    fn validate_elliptic(&self, j: &JointElliptic, model: &Puma560) -> Result<(), ScenarioError> {
        if !(j.alpha > 0.0 && j.alpha < 1.0) {
            return Err(self.error(
                "reference.alpha",
                format!("{} is out of range: accepted 0 < alpha < 1", j.alpha),
            ));
        }
        if !(j.period_s.is_finite() && j.period_s > 0.0) {
            return Err(self.error(
                "reference.period_s",
                format!("{} is out of range: accepted > 0 s", j.period_s),
            ));
        }
        if !(j.t0_s.is_finite() && j.t0_s >= 0.0) {
            return Err(self.error(
                "reference.t0_s",
                format!("{} is out of range: accepted >= 0 s", j.t0_s),
            ));
        }
        let limits = model.joint_limits();
        for (key, q) in [("reference.q0", &j.q0), ("reference.qf", &j.qf)] {
            self.within_joint_limits(key, q, &limits)?;
        }
        Ok(())
    }

    fn validate_butterfly(&self, b: &Butterfly, model: &Puma560) -> Result<(), ScenarioError> {
        for (key, v) in [
            ("reference.scale_m", b.scale_m),
            ("reference.rate_rad_per_s", b.rate_rad_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.error(key, format!("{v} is out of range: accepted > 0")));
            }
        }
        for (key, v) in [
            ("reference.centre_x_m", b.centre_x_m),
            ("reference.centre_y_m", b.centre_y_m),
            ("reference.z_above_shoulder_m", b.z_above_shoulder_m),
        ] {
            if !v.is_finite() {
                return Err(self.error(key, format!("{v} is not a finite number")));
            }
        }
        // Every point of the run must be reachable: check the whole path once.
        let reference = self.reference.reference();
        let ticks = self.ticks();
        let stride = (ticks / 2000).max(1);
        for k in (0..ticks)
            .step_by(stride as usize)
            .chain(std::iter::once(ticks - 1))
        {
            let t = k as f64 * self.dt_s;
            if let Err(e) = reference.sample(model, t) {
                return Err(self.error("reference", e.to_string()));
            }
        }
        Ok(())
    }

    /// Every joint of `q` (the value of `key`) within `limits` (lower, upper), rad.
    fn within_joint_limits(
        &self,
        key: &str,
        q: &[f64; N_JOINTS],
        (lo, hi): &(Vec6, Vec6),
    ) -> Result<(), ScenarioError> {
        for i in 0..N_JOINTS {
            if !(q[i].is_finite() && q[i] >= lo[i] && q[i] <= hi[i]) {
                return Err(self.error(
                    key,
                    format!(
                        "joint {} = {} rad is outside the joint limits [{:.4}, {:.4}] rad",
                        i + 1,
                        q[i],
                        lo[i],
                        hi[i]
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_plant(&self) -> Result<(), ScenarioError> {
        let p = &self.plant;
        if !(p.delta_m.is_finite() && p.delta_m > -0.9 && p.delta_m <= 10.0) {
            return Err(self.error(
                "plant.delta_m",
                format!(
                    "{} is out of range: accepted -0.9 < delta_m <= 10",
                    p.delta_m
                ),
            ));
        }
        if !(p.delta_h.is_finite() && p.delta_h >= -1.0 && p.delta_h <= 10.0) {
            return Err(self.error(
                "plant.delta_h",
                format!(
                    "{} is out of range: accepted -1 <= delta_h <= 10",
                    p.delta_h
                ),
            ));
        }
        if !(p.disturbance_scale.is_finite()
            && p.disturbance_scale >= 0.0
            && p.disturbance_scale <= 10.0)
        {
            return Err(self.error(
                "plant.disturbance_scale",
                format!(
                    "{} is out of range: accepted 0 <= disturbance_scale <= 10 (1: eq. 29 as in the paper)",
                    p.disturbance_scale
                ),
            ));
        }
        if !(p.v_max.is_finite() && p.v_max > 0.0 && p.v_max <= 1000.0) {
            return Err(self.error(
                "plant.v_max",
                format!("{} is out of range: accepted 0 < v_max <= 1000 V", p.v_max),
            ));
        }
        if let Some(q) = p.initial_q {
            self.within_joint_limits("plant.initial_q", &q, &Puma560::plant().joint_limits())?;
        }
        Ok(())
    }

    fn validate_model(&self) -> Result<(), ScenarioError> {
        // Within a factor MOTOR_RANGE of the PUMA 560's own constants: beyond that the motor's
        // back-EMF damping (g^2 km ke / ra) makes the plant's fixed-step integration diverge
        // (e.g. ke = 7.6e16 on every joint gave a non-finite state at tick 2).
        for (key, v, nominal) in [
            ("model.km", self.model.km, PUMA560_MOTORS.km),
            ("model.ke", self.model.ke, PUMA560_MOTORS.ke),
            ("model.ra", self.model.ra, PUMA560_MOTORS.ra),
        ] {
            if let Some(v) = v {
                let ok = |i: usize| {
                    v[i].is_finite()
                        && v[i] >= nominal[i] / MOTOR_RANGE
                        && v[i] <= nominal[i] * MOTOR_RANGE
                };
                if let Some(i) = (0..N_JOINTS).find(|&i| !ok(i)) {
                    return Err(self.error(
                        key,
                        format!(
                            "joint {} = {} is out of range: accepted {} to {} (the PUMA 560's {} \
                             within a factor of {MOTOR_RANGE})",
                            i + 1,
                            v[i],
                            nominal[i] / MOTOR_RANGE,
                            nominal[i] * MOTOR_RANGE,
                            nominal[i]
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_gains(&self) -> Result<(), ScenarioError> {
        let a = &self.controller.ansmc;
        let s = &self.controller.smc;
        for (key, g) in [
            ("controller.ansmc.lambda", a.lambda),
            ("controller.ansmc.d", a.d),
            ("controller.ansmc.eta", a.eta),
            ("controller.ansmc.friction_epsilon", a.friction_epsilon),
            ("controller.smc.lambda", s.lambda),
            ("controller.smc.k", s.k),
        ] {
            if let Some(i) = g.0.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
                return Err(self.error(
                    key,
                    format!(
                        "joint {} = {} is out of range: accepted a finite number > 0",
                        i + 1,
                        g.0[i]
                    ),
                ));
            }
        }
        let pd = &self.controller.pd;
        for (key, g) in [("controller.pd.kp", pd.kp), ("controller.pd.kd", pd.kd)] {
            if let Some(i) = g.0.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(self.error(
                    key,
                    format!(
                        "joint {} = {} is out of range: accepted a finite number >= 0",
                        i + 1,
                        g.0[i]
                    ),
                ));
            }
        }
        Ok(())
    }
}
