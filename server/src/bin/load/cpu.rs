//! CPU time from Linux's /proc: the relay's threads in this process, or a whole process.

/// CPU seconds used, in user space and in the kernel (system calls, and on loopback much of
/// the receiving side's TCP work too).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cpu {
    pub user: f64,
    pub system: f64,
}

impl Cpu {
    pub fn total(self) -> f64 {
        self.user + self.system
    }
}

impl std::ops::Sub for Cpu {
    type Output = Cpu;
    fn sub(self, earlier: Cpu) -> Cpu {
        Cpu {
            user: self.user - earlier.user,
            system: self.system - earlier.system,
        }
    }
}

impl std::ops::AddAssign for Cpu {
    fn add_assign(&mut self, more: Cpu) {
        self.user += more.user;
        self.system += more.system;
    }
}

#[cfg(target_os = "linux")]
fn of(stat: &procfs::process::Stat) -> Cpu {
    let ticks_per_second = procfs::ticks_per_second() as f64;
    Cpu {
        user: stat.utime as f64 / ticks_per_second,
        system: stat.stime as f64 / ticks_per_second,
    }
}

/// CPU time used so far by this process's threads whose names start with `prefix`.
#[cfg(target_os = "linux")]
pub fn threads_cpu(prefix: &str) -> anyhow::Result<Cpu> {
    let mut total = Cpu::default();
    for task in procfs::process::Process::myself()?.tasks()? {
        let stat = task?.stat()?;
        if stat.comm.starts_with(prefix) {
            total += of(&stat);
        }
    }
    Ok(total)
}

/// CPU time used so far by the process `pid`, every thread of it.
#[cfg(target_os = "linux")]
pub fn process_cpu(pid: i32) -> anyhow::Result<Cpu> {
    Ok(of(&procfs::process::Process::new(pid)?.stat()?))
}

/// Per-thread CPU time is read from Linux's /proc only.
#[cfg(not(target_os = "linux"))]
pub fn threads_cpu(_: &str) -> anyhow::Result<Cpu> {
    anyhow::bail!("CPU time is measured on Linux only")
}

/// Per-process CPU time is read from Linux's /proc only.
#[cfg(not(target_os = "linux"))]
pub fn process_cpu(_: i32) -> anyhow::Result<Cpu> {
    anyhow::bail!("CPU time is measured on Linux only")
}
