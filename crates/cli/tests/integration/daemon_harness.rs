//! The daemon tests' shared harness (`daemon_lifecycle`, `daemon_faults`): a scratch directory with its
//! own runtime directory and service prefix, a daemon process with its stderr in a file, a publisher
//! of sample blocks, a health watcher. Every wait is on a condition with a bounded watchdog.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::ServiceNames;
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport};
use robodiag_edge_daemon::wire::{self, SampleBlock};

/// The `robodiag` binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_robodiag");

/// A scratch directory of its own (runtime dir, logs) and a unique service prefix, so tests run in
/// parallel without seeing each other.
pub struct Scratch {
    dir: tempfile::TempDir,
    /// The service prefix (`--prefix`).
    pub prefix: String,
}

impl Scratch {
    pub fn new(tag: &str) -> Self {
        let dir = tempfile::Builder::new()
            .prefix(&format!("rdtest-{tag}-"))
            .tempdir()
            .unwrap();
        Self {
            dir,
            prefix: format!("rdtest-{}-{tag}/", std::process::id()),
        }
    }

    /// The runtime directory (`ROBODIAG_RUNTIME_DIR`) of every process of this test.
    pub fn runtime(&self) -> PathBuf {
        self.dir.path().join("run")
    }

    /// A file in the scratch directory.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `robodiag` with this test's runtime directory and no systemd variables.
    pub fn command(&self) -> Command {
        let mut cmd = Command::new(BIN);
        cmd.env("ROBODIAG_RUNTIME_DIR", self.runtime())
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID");
        cmd
    }

    /// A transport on this test's runtime directory.
    pub fn transport(&self, node: &str) -> ShmTransport {
        ShmTransport::with_runtime_dir(node, &self.runtime())
    }
}

/// A daemon process with its stderr in a file; killed on drop if still running.
pub struct Daemon {
    child: Option<Child>,
    stderr: PathBuf,
}

impl Daemon {
    /// Spawns `robodiag daemon --prefix P --health-period 0.2 ARGS` (with `env` added), not waiting.
    pub fn spawn(s: &Scratch, name: &str, args: &[&str], env: &[(&str, &str)]) -> Self {
        let stderr = s.path(&format!("{name}.err"));
        let mut cmd = s.command();
        cmd.arg("daemon")
            .args(["--prefix", &s.prefix, "--health-period", "0.2"])
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap());
        for (k, v) in env {
            cmd.env(k, v);
        }
        Self {
            child: Some(cmd.spawn().unwrap()),
            stderr,
        }
    }

    /// A daemon the test spawned itself (its own `Command`): only its log, read from `stderr`.
    pub fn log_only(stderr: PathBuf) -> Self {
        Self {
            child: None,
            stderr,
        }
    }

    /// [`Daemon::spawn`], then waits (bounded) until it listens.
    pub fn start(s: &Scratch, name: &str, args: &[&str]) -> Self {
        let d = Self::spawn(s, name, args, &[]);
        d.wait_for_log("listening on", 60);
        d
    }

    /// Its standard error so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Waits (bounded) until its log contains `needle`.
    pub fn wait_for_log(&self, needle: &str, secs: u64) {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while !self.log().contains(needle) {
            assert!(
                Instant::now() < deadline,
                "watchdog: no {needle:?} in the daemon's log within {secs} s:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }

    pub fn signal(&self, sig: i32) {
        signal(self.pid(), sig);
    }

    /// Waits (bounded) for the exit.
    pub fn wait(&mut self, secs: u64) -> std::process::ExitStatus {
        let child = self.child.as_mut().unwrap();
        let deadline = Instant::now() + Duration::from_secs(secs);
        loop {
            if let Some(st) = child.try_wait().unwrap() {
                self.child = None;
                return st;
            }
            assert!(
                Instant::now() < deadline,
                "watchdog: the daemon did not exit within {secs} s:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The final health report its log ends with.
    pub fn final_health(&self) -> serde_json::Value {
        let log = self.log();
        let line = log
            .lines()
            .find_map(|l| l.strip_prefix("robodiag daemon: final health "))
            .unwrap_or_else(|| panic!("no final health in the daemon's log:\n{log}"));
        serde_json::from_str(line).unwrap()
    }

    /// SIGTERM, a bounded wait for the exit; the exit status and the final health.
    pub fn stop(mut self) -> (std::process::ExitStatus, serde_json::Value) {
        self.signal(libc::SIGTERM);
        let status = self.wait(30);
        (status, self.final_health())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Sends `sig` to a process this test spawned.
pub fn signal(pid: u32, sig: i32) {
    let pid = i32::try_from(pid).unwrap();
    // SAFETY: kill(2) on a pid this test spawned with a valid signal number; no memory involved.
    let rc = unsafe { libc::kill(pid, sig) };
    assert_eq!(rc, 0, "kill({pid}, {sig})");
}

/// Waits (bounded) for another child's exit; kills it when the watchdog fires.
pub fn wait_bounded(child: &mut Child, secs: u64) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!(
                "watchdog: process {} did not exit within {secs} s",
                child.id()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A sample publisher on the test's services, once the daemon has subscribed (bounded wait).
pub fn publisher(s: &Scratch) -> <ShmTransport as Transport>::Publisher<SampleBlock> {
    let p = s
        .transport("rdtest-pub")
        .publisher::<SampleBlock>(
            &ServiceNames::with_prefix(&s.prefix).samples,
            OnFull::Wait(Duration::from_secs(5)),
        )
        .unwrap();
    robodiag_testkit::wait_for("the daemon subscribes", Duration::from_secs(30), || {
        p.subscribers() > 0
    });
    p
}

/// The daemon's health reports, read until one satisfies a condition or the watchdog fires.
pub struct HealthWatch(<ShmTransport as Transport>::Subscriber<wire::Health>);

impl HealthWatch {
    pub fn new(s: &Scratch) -> Self {
        HealthWatch(
            s.transport("rdtest-health")
                .subscriber::<wire::Health>(&ServiceNames::with_prefix(&s.prefix).health)
                .unwrap(),
        )
    }

    /// The first report that satisfies `done` (`secs` is generous: a loaded machine may deschedule
    /// the daemon for a while).
    pub fn until(
        &mut self,
        secs: u64,
        what: &str,
        done: impl Fn(&wire::Health) -> bool,
    ) -> wire::Health {
        let deadline = Instant::now() + Duration::from_secs(secs);
        let mut last: Option<wire::Health> = None;
        loop {
            if let Some(h) = last.filter(|h| done(h)) {
                return h;
            }
            assert!(
                Instant::now() < deadline,
                "watchdog: no health report with {what} within {secs} s; the last: {}",
                last.map_or_else(
                    || "none".to_owned(),
                    |h| {
                        let mut s = String::new();
                        h.write_json(&mut s);
                        s
                    }
                )
            );
            self.0.wait(Duration::from_millis(200)).unwrap();
            while self
                .0
                .receive(&mut |h: &wire::Health| last = Some(*h))
                .unwrap()
            {}
        }
    }
}
