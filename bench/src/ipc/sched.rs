//! The initiator's thread state (scheduling policy and affinity), saved before and restored
//! after each entry.

use puma_runtime::rt::PmQosGuard;

/// The calling thread's scheduling policy, priority and affinity.
pub(super) struct ThreadSched {
    policy: libc::c_int,
    param: libc::sched_param,
    cpus: Option<libc::cpu_set_t>,
}

impl ThreadSched {
    pub(super) fn save() -> Self {
        // SAFETY: pid 0 is the calling thread; the out-pointers are valid.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let mut param: libc::sched_param = core::mem::zeroed();
            libc::sched_getparam(0, &mut param);
            let mut cpus: libc::cpu_set_t = core::mem::zeroed();
            let ok =
                libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut cpus) == 0;
            ThreadSched {
                policy: policy.max(0),
                param,
                cpus: ok.then_some(cpus),
            }
        }
    }

    fn restore(&self) {
        // SAFETY: valid pointers; pid 0 is the calling thread.
        unsafe {
            libc::sched_setscheduler(0, self.policy, &self.param);
            if let Some(cpus) = &self.cpus {
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), cpus);
            }
        }
    }
}

/// The initiator's RT knobs of one entry; restores the thread's previous state on drop.
pub(super) struct RtScope {
    pub(super) saved: ThreadSched,
    pub(super) _pm_qos: Option<PmQosGuard>,
}

impl Drop for RtScope {
    fn drop(&mut self) {
        self.saved.restore();
    }
}
