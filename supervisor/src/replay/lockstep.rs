//! The re-simulation tick by tick ([`Lockstep`]): a fresh plant and controller in this
//! process, the recorded timing pattern imposed on each tick (or not), and the joint states
//! compared with the recorded ones.

use super::closed_loop::only;
use super::{Imposed, ReplayError, ResimFile, Resimulated, Source, TrackingPair};
use puma_controller::{ControllerNode, Decision};
use puma_messages::{State, Tick, TickMode, Voltage, NO_SEQ};
use puma_model::trajectory::Reference;
use puma_model::{Puma560, N_JOINTS};
use puma_plant::Plant;
use puma_record::record::{RunMeta, RunRecord, TickRecord};
use puma_stack::inprocess::{self, InprocessError};
use puma_stack::tick::make_tick;
use std::collections::{BTreeMap, BTreeSet};

/// A re-simulation under way: the re-run's plant and controller, what it must follow of the
/// recording, and what it found so far.
pub(super) struct Lockstep<'a> {
    src: &'a Source,
    /// The recorded timing pattern is dropped: every tick, every voltage on time.
    ignore_timing: bool,
    plant: Plant,
    node: ControllerNode,
    /// The nominal model and the reference the ticks are made of.
    model: Puma560,
    reference: Reference,
    /// The ticks whose state the recorded law ran on.
    law: BTreeSet<u64>,
    /// The recorded ticks that can be reproduced, by tick.
    recorded: BTreeMap<u64, &'a TickRecord>,
    /// The re-run, tick by tick.
    out: RunRecord,
    /// The recorded ticks compared, for their tracking.
    rec_cmp: RunRecord,
    notes: Vec<String>,
    imposed: Imposed,
    /// The commands computed and not yet applied, by tick.
    outputs: BTreeMap<u64, Voltage>,
    /// The ticks the recorded plant never answered: (first tick, count).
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

/// The re-run of `src` could not go on.
fn run_error(src: &Source, source: InprocessError) -> ReplayError {
    ReplayError::Run {
        path: src.path.clone(),
        source,
    }
}

impl<'a> Lockstep<'a> {
    /// A fresh plant and controller for `src`'s configuration and faults.
    pub(super) fn start(src: &'a Source, ignore_timing: bool) -> Result<Self, ReplayError> {
        let sc = &src.scenario;
        let (plant, node) =
            inprocess::start(sc, src.controller, &src.schedule).map_err(|e| run_error(src, e))?;
        let recorded: BTreeMap<u64, &TickRecord> = src.ticks().map(|t| (t.tick.seq, t)).collect();
        let mode = if ignore_timing { "resim-free" } else { "resim" };
        let meta = RunMeta::of(sc, src.controller.kind(), mode);
        Ok(Lockstep {
            src,
            ignore_timing,
            plant,
            node,
            model: sc.nominal_model(),
            reference: sc.reference(),
            law: src.law_runs().into_keys().collect(),
            out: RunRecord::with_capacity(meta, recorded.len()),
            rec_cmp: RunRecord::with_capacity(src.run.record.meta.clone(), recorded.len()),
            recorded,
            notes: src.notes.clone(),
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

    /// The ticks to run: the recorded ones, or with the pattern dropped every tick of the
    /// reproducible span.
    pub(super) fn ticks_to_run(&self) -> Vec<u64> {
        if self.ignore_timing {
            (0..=self.src.last_tick).collect()
        } else {
            self.recorded.keys().copied().collect()
        }
    }

    /// Run tick `k`: the plant's step, the law on its state, the comparison with the recorded
    /// state; `false` once the re-run's plant has stopped (a note says why).
    pub(super) fn step(&mut self, k: u64) -> Result<bool, ReplayError> {
        let src = self.src;
        let mut tick = make_tick(&src.scenario, &self.model, &self.reference, k)
            .map_err(|e| run_error(src, e.into()))?;
        let rec = self.recorded.get(&k).copied();
        if !self.ignore_timing {
            let rec = rec.expect("a recorded tick");
            self.impose(k, rec, &mut tick);
        }
        let state = self.plant.on_tick(&tick, 0, || 0);
        if let Some(e) = self.plant.fault() {
            self.notes
                .push(format!("the re-run's plant stopped at tick {k}: {e}"));
            return Ok(false);
        }
        let (voltage, withheld) = self.run_law(k, &tick, &state, rec.is_some());
        self.out.ticks.push(TickRecord {
            tick,
            state,
            voltage,
            withheld,
        });
        if let Some(r) = rec {
            self.compare(k, &state, r);
        }
        self.prev = Some(k);
        Ok(true)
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

    /// The law on the state of tick `k` where the recorded law ran on it (every tick with the
    /// pattern dropped); its command goes to the plant on time with the pattern dropped, or
    /// waits for the tick the recorded plant applied it. The command, and whether a fault
    /// withheld it.
    fn run_law(
        &mut self,
        k: u64,
        tick: &Tick,
        state: &State,
        recorded: bool,
    ) -> (Option<Voltage>, bool) {
        let run_law = self.ignore_timing || self.law.contains(&k);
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

    /// Compare the re-run's `state` of tick `k` with the recorded one `r`, bit for bit.
    fn compare(&mut self, k: u64, state: &State, r: &TickRecord) {
        self.ticks += 1;
        self.rec_cmp.ticks.push(*r);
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

    /// What the re-run found, with `overrides` (the `--set` texts): the comparison, the
    /// tracking of both over the compared ticks, the re-run's record.
    pub(super) fn finish(self, overrides: &[String]) -> Resimulated {
        let plant_model = self.src.scenario.plant_dynamics().model;
        let tracking = TrackingPair {
            recorded: puma_analysis::online::tracking(&self.rec_cmp, &plant_model),
            resim: puma_analysis::online::tracking(&only(&self.out, &self.recorded), &plant_model),
        };
        Resimulated {
            file: ResimFile {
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
                tracking,
                resim_mcap: None,
                source: self.src.rerun_of(overrides, self.notes),
            },
            record: self.out,
            not_answered: self.not_answered,
        }
    }
}
