//! Where a run's other threads go: the recorder, the live server, the dead-node scan, the
//! progress bar and the running summary never share a core with the 1 ms loop. One rule
//! ([`side_cores`]) over the cores the run's plan pins its three processes to — the plan of the
//! *effective* hand-off, after the command line's `--handoff` — and one way to apply it
//! ([`SidePlacement`]), which threads born afterwards inherit.

use crate::rt::{cpus_of, RtPlan, ThreadSched};
use std::sync::Mutex;

/// The cores a run's other threads may use: every core of `available` that the plan does not
/// pin one of its processes to. `None` (leave them to the kernel) when the plan pins nothing or
/// its processes take every core (`timed-poll` on two cores: the plant polls on core 0, the
/// supervisor and the controller run on core 1).
pub fn side_cores(plan: &RtPlan, available: &[usize]) -> Option<Vec<usize>> {
    let control: Vec<usize> = [plan.supervisor, plan.plant, plan.controller]
        .iter()
        .filter_map(|r| r.core)
        .collect();
    if control.is_empty() {
        return None;
    }
    let side: Vec<usize> = available
        .iter()
        .copied()
        .filter(|c| !control.contains(c))
        .collect();
    (!side.is_empty()).then_some(side)
}

/// The cores the other threads of a run without deadline (lock-step) use: those its own
/// processes are pinned to, off the realtime loop's cores ([`RtPlan::without_deadline`]), so
/// that a lock-step run beside a realtime one takes nothing of the realtime core. `None` when
/// its processes are not pinned.
pub fn deadline_free_cores(plan: &RtPlan) -> Option<Vec<usize>> {
    let mut cores: Vec<usize> = [plan.supervisor, plan.plant, plan.controller]
        .iter()
        .filter_map(|r| r.core)
        .collect();
    cores.sort_unstable();
    cores.dedup();
    (!cores.is_empty()).then_some(cores)
}

/// The cores this process may run on (its affinity mask; empty if the kernel refuses to say).
pub fn available_cores() -> Vec<usize> {
    current_mask().map(|set| cpus_of(&set)).unwrap_or_default()
}

pub use crate::rt::online_cores;

/// The calling thread restricted to a set of cores while it lives (and every thread it starts
/// meanwhile, which inherit the mask); dropping it restores the thread's earlier mask, so a run's
/// placement never outlives the run on the caller's thread.
#[derive(Debug)]
pub struct SidePlacement {
    previous: Option<libc::cpu_set_t>,
    cpus: Option<Vec<usize>>,
}

impl SidePlacement {
    /// Restrict the calling thread to `cpus` (nothing if `None`, empty or refused: placement is
    /// a preference, never a reason not to run).
    pub fn enter(cpus: Option<&[usize]>) -> Self {
        let previous = current_mask();
        let applied = cpus.filter(|c| !c.is_empty()).filter(|c| set_cpus(c));
        SidePlacement {
            previous: applied.and(previous),
            cpus: applied.map(<[usize]>::to_vec),
        }
    }

    /// The cores applied (`None`: the thread kept its mask).
    pub fn cpus(&self) -> Option<&[usize]> {
        self.cpus.as_deref()
    }
}

impl Drop for SidePlacement {
    fn drop(&mut self) {
        if let Some(set) = &self.previous {
            // SAFETY: `set` is a mask the kernel gave for this thread; pid 0 is the caller.
            unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) };
        }
    }
}

/// Restrict the calling thread to `cpus`; whether the kernel accepted it.
pub fn set_cpus(cpus: &[usize]) -> bool {
    // SAFETY: a zeroed cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let mut any = false;
    for &c in cpus.iter().filter(|c| **c < libc::CPU_SETSIZE as usize) {
        // SAFETY: `c` is below CPU_SETSIZE, within the set.
        unsafe { libc::CPU_SET(c, &mut set) };
        any = true;
    }
    // SAFETY: valid set pointer and size; pid 0 is the calling thread.
    any && unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } == 0
}

fn current_mask() -> Option<libc::cpu_set_t> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; valid pointer and size.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let ok =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) }
            == 0;
    ok.then_some(set)
}

/// How a side thread ended up scheduled, recorded by the thread itself when it starts and read
/// by the run's summary (`timing.rt.threads`).
#[derive(Debug, Default)]
pub struct SchedCell(Mutex<Option<ThreadSched>>);

impl SchedCell {
    /// Record the calling thread's scheduling.
    pub fn record(&self) {
        if let Ok(mut g) = self.0.lock() {
            *g = Some(ThreadSched::current());
        }
    }

    /// What was recorded (`None` before the thread started).
    pub fn get(&self) -> Option<ThreadSched> {
        self.0.lock().ok().and_then(|g| g.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::RtRequest;

    fn plan(cores: [Option<usize>; 3]) -> RtPlan {
        let r = |core| RtRequest {
            core,
            ..Default::default()
        };
        RtPlan {
            supervisor: r(cores[0]),
            plant: r(cores[1]),
            controller: r(cores[2]),
            ..Default::default()
        }
    }

    #[test]
    fn side_threads_take_the_cores_the_loop_leaves() {
        let all = [0, 1, 2, 3];
        let one = plan([Some(1), Some(1), Some(1)]);
        assert_eq!(side_cores(&one, &all), Some(vec![0, 2, 3]));
        let poll = plan([Some(1), Some(0), Some(1)]);
        assert_eq!(side_cores(&poll, &all), Some(vec![2, 3]));
        // Two cores, both the loop's: left to the kernel, never onto the polling core alone.
        assert_eq!(side_cores(&poll, &[0, 1]), None);
        assert_eq!(side_cores(&plan([None; 3]), &all), None);
        // Lock-step: where its own processes are, off the realtime core.
        assert_eq!(deadline_free_cores(&plan([Some(0); 3])), Some(vec![0]));
        assert_eq!(deadline_free_cores(&plan([None; 3])), None);
    }

    #[test]
    fn a_placement_ends_with_its_guard() {
        let before = available_cores();
        let Some(&first) = before.first() else { return };
        {
            let p = SidePlacement::enter(Some(&[first]));
            assert_eq!(p.cpus(), Some(&[first][..]));
            assert_eq!(ThreadSched::current().cpus, vec![first]);
        }
        assert_eq!(ThreadSched::current().cpus, before);
    }
}
