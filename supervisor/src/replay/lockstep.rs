//! The re-simulation tick by tick ([`Lockstep`]): a fresh plant and controller in this
//! process, the recorded timing pattern imposed on each tick (or not), and the joint states
//! compared with the recorded ones, as the recorded ticks come.

use super::{Imposed, ResimFile, Setup, Source, TrackingPair};
use puma_analysis::online::OnlineTracking;
use puma_controller::{ControllerNode, Decision};
use puma_messages::{State, Tick, TickMode, Voltage, NO_SEQ};
use puma_model::trajectory::Reference;
use puma_model::{Puma560, N_JOINTS};
use puma_plant::Plant;
use puma_record::record::{RunMeta, TickRecord};
use puma_scenario::Scenario;
use puma_stack::inprocess::{self, InprocessError};
use puma_stack::tick::make_tick;
use std::collections::BTreeMap;

/// A re-simulation under way: the re-run's plant and controller, what it must follow of the
/// recording, and what it found so far.
pub(super) struct Lockstep {
    /// The recorded timing pattern is dropped: every tick, every voltage on time.
    ignore_timing: bool,
    plant: Plant,
    node: ControllerNode,
    /// The nominal model and the reference the ticks are made of.
    model: Puma560,
    reference: Reference,
    /// The re-run's identification.
    pub(super) meta: RunMeta,
    /// The tracking of the recorded ticks compared, and of the re-run over the same ticks.
    recorded_tracking: OnlineTracking,
    resim_tracking: OnlineTracking,
    notes: Vec<String>,
    imposed: Imposed,
    /// The commands computed and not yet applied, by tick.
    outputs: BTreeMap<u64, Voltage>,
    /// The ticks the recorded plant never answered not yet taken ([`Lockstep::take_not_answered`]):
    /// (first tick, count).
    not_answered: Vec<(u64, u64)>,
    /// The previous tick run.
    prev: Option<u64>,
    /// Recorded states compared, and the first that differs.
    ticks: u64,
    first: Option<u64>,
    /// Largest |re-simulated - recorded| position and velocity per joint.
    dq: [f64; N_JOINTS],
    dqd: [f64; N_JOINTS],
}

impl Lockstep {
    /// A fresh plant and controller for the configuration and faults of `setup`; `recorded`:
    /// the recorded run's identification.
    pub(super) fn start(
        setup: &Setup,
        recorded: &RunMeta,
        ignore_timing: bool,
    ) -> Result<Self, InprocessError> {
        let sc = &setup.scenario;
        let (plant, node) = inprocess::start(sc, setup.controller, &setup.schedule)?;
        let mode = if ignore_timing { "resim-free" } else { "resim" };
        let meta = RunMeta::of(sc, setup.controller.kind(), mode);
        let plant_model = sc.plant_dynamics().model;
        Ok(Lockstep {
            ignore_timing,
            plant,
            node,
            model: sc.nominal_model(),
            reference: sc.reference(),
            recorded_tracking: OnlineTracking::new(recorded.cartesian, plant_model),
            resim_tracking: OnlineTracking::new(meta.cartesian, plant_model),
            meta,
            notes: Vec::new(),
            imposed: Imposed::default(),
            outputs: BTreeMap::new(),
            not_answered: Vec::new(),
            prev: None,
            ticks: 0,
            first: None,
            dq: [0.0f64; N_JOINTS],
            dqd: [0.0f64; N_JOINTS],
        })
    }

    /// Run tick `k` of configuration `sc` (recorded as `rec`, if it is in the recording;
    /// `law`: the recorded law ran on its state): the plant's step, the law on its state, the
    /// comparison with the recorded state. The re-run's tick, or `None` once the re-run's plant
    /// has stopped (a note says why).
    pub(super) fn step(
        &mut self,
        sc: &Scenario,
        k: u64,
        rec: Option<&TickRecord>,
        law: bool,
    ) -> Result<Option<TickRecord>, InprocessError> {
        let mut tick = make_tick(sc, &self.model, &self.reference, k)?;
        if !self.ignore_timing {
            let rec = rec.expect("a recorded tick");
            self.impose(k, rec, &mut tick);
        }
        let state = self.plant.on_tick(&tick, 0, || 0);
        if let Some(e) = self.plant.fault() {
            self.notes
                .push(format!("the re-run's plant stopped at tick {k}: {e}"));
            return Ok(None);
        }
        let (voltage, withheld) = self.run_law(k, &tick, &state, rec.is_some(), law);
        let out = TickRecord {
            tick,
            state,
            voltage,
            withheld,
        };
        if let Some(r) = rec {
            self.compare(k, &out, r);
        }
        self.prev = Some(k);
        Ok(Some(out))
    }

    /// The runs of ticks the recorded plant never answered imposed since the last call:
    /// (first tick, count).
    pub(super) fn take_not_answered(&mut self) -> Vec<(u64, u64)> {
        std::mem::take(&mut self.not_answered)
    }

    /// Impose the recorded timing on tick `k` (recorded as `rec`): its mode, the ticks before
    /// it the recorded plant never answered, and the voltage the recorded plant applied (or
    /// held).
    fn impose(&mut self, k: u64, rec: &TickRecord, tick: &mut Tick) {
        // The recorded mode (a safe stop brakes); the reference is the configuration's own.
        tick.mode = rec.tick.mode;
        if let Some(p) = self.prev {
            if k > p + 1 {
                self.imposed.ticks_not_answered += k - p - 1;
                self.not_answered.push((p + 1, k - p - 1));
            }
        }
        let applied = rec.state.applied_voltage_seq;
        if applied != NO_SEQ {
            match self.outputs.remove(&applied) {
                Some(v) => {
                    self.plant.receive_voltage(&v, 0);
                }
                None => self.notes.push(format!(
                    "tick {k}: the recorded plant applied voltage {applied}, which the re-run never computed"
                )),
            }
        } else if self.prev.is_some() {
            self.imposed.held_voltages += 1;
        }
        // Older commands can no longer be applied (the plant takes only the previous one).
        self.outputs.retain(|&s, _| s >= k);
    }

    /// The law on the state of tick `k` where the recorded law ran on it (`law`; every tick
    /// with the pattern dropped); its command goes to the plant on time with the pattern
    /// dropped, or waits for the tick the recorded plant applied it. The command, and whether
    /// a fault withheld it.
    fn run_law(
        &mut self,
        k: u64,
        tick: &Tick,
        state: &State,
        recorded: bool,
        law: bool,
    ) -> (Option<Voltage>, bool) {
        let run_law = self.ignore_timing || law;
        let decision = if run_law && matches!(tick.mode(), Some(TickMode::Run | TickMode::Hello)) {
            self.node.on_state(tick, state, 0, || 0)
        } else {
            if recorded && !run_law && self.prev.is_some() {
                self.imposed.states_without_law += 1;
            }
            Decision::NoCommand
        };
        let voltage = decision.voltage().copied();
        let withheld = matches!(decision, Decision::Dropped(_));
        self.imposed.withheld += u64::from(withheld && !self.ignore_timing);
        if let Some(v) = voltage {
            if self.ignore_timing {
                // On time, every tick: the next step applies it.
                self.plant.receive_voltage(&v, 0);
            } else {
                self.outputs.insert(k, v);
            }
        }
        (voltage, withheld)
    }

    /// Compare the re-run's tick `k` (`out`) with the recorded one `r`, bit for bit, and add
    /// both to their tracking.
    fn compare(&mut self, k: u64, out: &TickRecord, r: &TickRecord) {
        self.ticks += 1;
        self.recorded_tracking.push(r);
        self.resim_tracking.push(out);
        let state = &out.state;
        let mut same = true;
        for j in 0..N_JOINTS {
            let (a, b) = (state.q[j], r.state.q[j]);
            let (c, d) = (state.qd[j], r.state.qd[j]);
            same &= a.to_bits() == b.to_bits() && c.to_bits() == d.to_bits();
            self.dq[j] = self.dq[j].max((a - b).abs());
            self.dqd[j] = self.dqd[j].max((c - d).abs());
        }
        if !same && self.first.is_none() {
            self.first = Some(k);
        }
    }

    /// What the re-run of `src` found, with `overrides` (the `--set` texts): the comparison and
    /// the tracking of both over the compared ticks.
    pub(super) fn finish(self, src: &Source, overrides: &[String]) -> ResimFile {
        let mut notes = src.notes.clone();
        notes.extend(self.notes);
        ResimFile {
            identical: self.first.is_none() && self.ticks > 0,
            ticks: self.ticks,
            first_divergent_tick: self.first,
            max_abs_dq_rad: self.dq,
            max_abs_dqd_rad_s: self.dqd,
            ignore_timing: self.ignore_timing,
            imposed: if self.ignore_timing {
                Imposed::default()
            } else {
                self.imposed
            },
            tracking: TrackingPair {
                recorded: self.recorded_tracking.tracking(),
                resim: self.resim_tracking.tracking(),
            },
            resim_mcap: None,
            source: src.rerun_of(overrides, notes),
        }
    }
}
