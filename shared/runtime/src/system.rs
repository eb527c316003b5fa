//! What machine a run or a benchmark ran on.

use serde::Serialize;

/// The machine.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Machine {
    /// CPU model (`/proc/cpuinfo`).
    pub cpu_model: String,
    /// Cores available to this process.
    pub cores: usize,
    /// Kernel release (`uname -r`).
    pub kernel: String,
    /// Host name.
    pub host: String,
    /// The cpuidle driver (`none` when the idle states cannot be tuned, which makes
    /// `/dev/cpu_dma_latency` ineffective).
    pub cpuidle_driver: String,
}

fn uname() -> (String, String) {
    // SAFETY: uname fills a zeroed utsname.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return ("unknown".into(), "unknown".into());
    }
    let s = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f
            .iter()
            .take_while(|c| **c != 0)
            .map(|c| *c as u8)
            .collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    (s(&u.release), s(&u.nodename))
}

/// Read the machine's description.
pub fn machine() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let (kernel, host) = uname();
    Machine {
        cpu_model,
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        kernel,
        host,
        cpuidle_driver: std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown".into()),
    }
}

/// The GNU build id of the running executable (hex; the linker's hash of the linked file), read
/// from its `PT_NOTE` segments in memory; `None` if it was linked without one. Two runs with
/// the same build id ran the same machine code: their lock-step results are bit-identical.
pub fn build_id() -> Option<String> {
    unsafe extern "C" fn first(
        info: *mut libc::dl_phdr_info,
        _size: libc::size_t,
        data: *mut libc::c_void,
    ) -> libc::c_int {
        // SAFETY: the loader hands a valid `dl_phdr_info` whose headers and segments are
        // mapped; the first object is the executable itself.
        unsafe {
            let out = &mut *(data as *mut Option<String>);
            let info = &*info;
            for i in 0..info.dlpi_phnum as usize {
                let ph = &*info.dlpi_phdr.add(i);
                if ph.p_type != libc::PT_NOTE {
                    continue;
                }
                let start = (info.dlpi_addr as usize + ph.p_vaddr as usize) as *const u8;
                let bytes = std::slice::from_raw_parts(start, ph.p_memsz as usize);
                if let Some(id) = gnu_build_id(bytes) {
                    *out = Some(id);
                    break;
                }
            }
        }
        1 // only the executable
    }
    let mut out: Option<String> = None;
    // SAFETY: `first` only reads what the loader passes and writes through `data`, which
    // points to `out` for the duration of the call.
    unsafe {
        libc::dl_iterate_phdr(
            Some(first),
            &mut out as *mut Option<String> as *mut libc::c_void,
        );
    }
    out
}

/// The `NT_GNU_BUILD_ID` descriptor of a note segment, as hex.
fn gnu_build_id(mut notes: &[u8]) -> Option<String> {
    let word = |b: &[u8], at: usize| -> Option<usize> {
        Some(u32::from_ne_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize)
    };
    let align = |n: usize| (n + 3) & !3;
    while notes.len() >= 12 {
        let (namesz, descsz, kind) = (word(notes, 0)?, word(notes, 4)?, word(notes, 8)?);
        let name = notes.get(12..12 + namesz)?;
        let desc_at = 12 + align(namesz);
        let desc = notes.get(desc_at..desc_at + descsz)?;
        if kind == 3 && name == b"GNU\0" {
            return Some(desc.iter().map(|b| format!("{b:02x}")).collect());
        }
        notes = notes.get(desc_at + align(descsz)..)?;
    }
    None
}

#[cfg(test)]
mod build_id_tests {
    #[test]
    fn the_running_executable_has_a_stable_build_id() {
        // The toolchain here links with --build-id (gcc's default on Linux).
        let id = super::build_id().expect("a GNU build id");
        assert!(
            id.len() >= 16 && id.chars().all(|c| c.is_ascii_hexdigit()),
            "{id}"
        );
        assert_eq!(super::build_id().as_deref(), Some(id.as_str()));
    }

    #[test]
    fn a_note_segment_is_parsed() {
        let mut n = Vec::new();
        // An ABI tag note first, then the build id.
        for (name, kind, desc) in [
            (&b"GNU\0"[..], 1u32, &[0u8; 16][..]),
            (&b"GNU\0"[..], 3u32, &[0xab, 0xcd, 0x01][..]),
        ] {
            n.extend((name.len() as u32).to_ne_bytes());
            n.extend((desc.len() as u32).to_ne_bytes());
            n.extend(kind.to_ne_bytes());
            n.extend(name);
            n.extend(desc);
            while n.len() % 4 != 0 {
                n.push(0);
            }
        }
        assert_eq!(super::gnu_build_id(&n).as_deref(), Some("abcd01"));
        assert_eq!(super::gnu_build_id(&n[..20]), None);
    }
}
