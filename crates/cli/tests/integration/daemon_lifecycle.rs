//! The daemon's process lifecycle, driving the binary: a failed worker ends the process (exit 1, naming
//! the worker and the cause); SIGQUIT and SIGUSR1 end it like SIGTERM; SIGHUP reloads the bundle and
//! keeps the old one when the new one is invalid (counted in health); systemd's READY=1 and WATCHDOG=1
//! reach a fake `NOTIFY_SOCKET`; a second daemon on the same services refuses to start naming the
//! first; the runtime directory is robodiag's own (a config in the working directory is not obeyed,
//! another user's directory is refused); a publisher counts the blocks no daemon received.
//!
//! Each test has its own runtime directory (`ROBODIAG_RUNTIME_DIR`) and service prefix, so they run in
//! parallel. Every wait is on a condition (a log line, an exit) with a bounded watchdog.

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use robodiag_edge_daemon::transport::Publisher;
use robodiag_edge_daemon::wire::SampleBlock;

use crate::daemon_harness::{Daemon, HealthWatch, Scratch, publisher, signal};

fn send(p: &mut impl Publisher<SampleBlock>, seq: u64) {
    p.publish(&mut |b: &mut SampleBlock| {
        b.set_header("s0", 1, 1000.0, seq, 0).unwrap();
        b.samples_mut(100).unwrap().fill(1.0);
    })
    .unwrap();
}

/// Files (not directories) under `dir`, recursively (the daemon's lock file included).
fn files_left(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}

/// Waits (bounded) until the daemon's health says it has received `n` blocks.
fn wait_for_blocks(s: &Scratch, n: u64) {
    HealthWatch::new(s).until(60, &format!("{n} blocks received"), |h| h.total.blocks >= n);
}

#[test]
fn a_failed_worker_ends_the_daemon_with_exit_1_naming_the_worker_and_the_cause() {
    let s = Scratch::new("fail");
    let mut d = Daemon::start(
        &s,
        "d",
        &["--fake-engine", "10", "--fail-worker-after", "2"],
    );
    let mut p = publisher(&s);
    for seq in 0..3 {
        send(&mut p, seq);
    }
    let status = d.wait(30);
    let log = d.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains(
            "the worker thread \"robodiag-worker\" failed: injected failure after 2 block(s)"
        ),
        "{log}"
    );
    assert!(!log.contains("final health"), "{log}");
}

#[test]
fn sigquit_and_sigusr1_end_the_daemon_cleanly_with_final_health_and_no_files_left() {
    for (sig, name) in [(libc::SIGQUIT, "SIGQUIT"), (libc::SIGUSR1, "SIGUSR1")] {
        let s = Scratch::new(&name.to_lowercase());
        let mut d = Daemon::start(&s, "d", &["--fake-engine", "10"]);
        {
            let mut p = publisher(&s);
            for seq in 0..5 {
                send(&mut p, seq);
            }
            // A stop drains what the daemon has received, not what is published: wait for it.
            wait_for_blocks(&s, 5);
        }
        d.signal(sig);
        let status = d.wait(30);
        let log = d.log();
        assert!(status.success(), "{name}: {status}\n{log}");
        assert!(
            log.contains(&format!("{name}: draining and stopping")),
            "{log}"
        );
        let h = d.final_health();
        assert_eq!(h["final"], true);
        assert_eq!(h["total"]["blocks"], 5, "{h}");
        assert_eq!(h["total"]["verdicts"], 50, "{h}");
        let left = files_left(&s.runtime());
        assert!(left.is_empty(), "{name}: files left: {left:?}");
    }
}

#[test]
fn sighup_reloads_the_bundle_and_keeps_the_old_one_when_the_new_one_is_invalid() {
    let s = Scratch::new("hup");
    let bundle = s.path("bundle");
    std::fs::create_dir(&bundle).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
    for e in std::fs::read_dir(&src).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), bundle.join(e.file_name())).unwrap();
    }
    let mut d = Daemon::start(&s, "d", &["--bundle", bundle.to_str().unwrap()]);
    d.signal(libc::SIGHUP);
    d.wait_for_log("the worker swapped in the reloaded bundle", 60);
    std::fs::write(bundle.join("bundle.json"), b"{ not json").unwrap();
    d.signal(libc::SIGHUP);
    d.wait_for_log("keeping the running ones", 60);
    assert!(d.log().contains("bundle.json"), "{}", d.log());
    d.signal(libc::SIGTERM);
    let status = d.wait(30);
    assert!(status.success(), "{}", d.log());
    let h = d.final_health();
    assert_eq!(h["reloads"], 1, "{h}");
    assert_eq!(h["reload_failures"], 1, "{h}");
}

#[test]
fn the_daemon_notifies_ready_watchdog_and_stopping_on_notify_socket() {
    let s = Scratch::new("notify");
    let sock_path = s.path("notify.sock");
    let sock = std::os::unix::net::UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut d = Daemon::spawn(
        &s,
        "d",
        &["--fake-engine", "10"],
        &[
            ("NOTIFY_SOCKET", sock_path.to_str().unwrap()),
            ("WATCHDOG_USEC", "200000"),
        ],
    );
    // The datagrams received, in order; wait until `done` holds of them.
    let mut got: Vec<String> = Vec::new();
    let mut buf = [0u8; 4096];
    let mut recv_until = |what: &str, got: &mut Vec<String>, done: &dyn Fn(&[String]) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !done(got) {
            assert!(
                Instant::now() < deadline,
                "watchdog: no {what} on NOTIFY_SOCKET; got {got:?}"
            );
            if let Ok(n) = sock.recv(&mut buf) {
                got.push(String::from_utf8_lossy(&buf[..n]).trim().to_owned());
            }
        }
    };
    let after_ready = |g: &[String], msg: &str| {
        g.iter()
            .position(|m| m == "READY=1")
            .map_or(0, |r| g[r..].iter().filter(|m| *m == msg).count())
    };
    recv_until("READY=1", &mut got, &|g| g.iter().any(|m| m == "READY=1"));
    // Watchdog pings keep coming while idle: two after READY.
    recv_until("two WATCHDOG=1 after READY=1", &mut got, &|g| {
        after_ready(g, "WATCHDOG=1") >= 2
    });
    d.signal(libc::SIGTERM);
    recv_until("STOPPING=1", &mut got, &|g| {
        after_ready(g, "STOPPING=1") == 1
    });
    assert!(d.wait(30).success(), "{}", d.log());
}

#[test]
fn a_second_daemon_on_the_same_services_refuses_to_start_naming_the_first() {
    let s = Scratch::new("two");
    let first = Daemon::start(&s, "first", &["--fake-engine", "10"]);
    let mut second = Daemon::spawn(&s, "second", &["--fake-engine", "10"], &[]);
    let status = second.wait(30);
    let log = second.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains(&format!(
            "another robodiag daemon (pid {}) is running",
            first.pid()
        )),
        "{log}"
    );
    assert!(!log.contains("listening on"), "{log}");
    drop(first);
}

#[test]
fn a_config_in_the_working_directory_is_not_obeyed() {
    let s = Scratch::new("cwd");
    let cwd = s.path("shared");
    let evil = s.path("evil");
    std::fs::create_dir_all(cwd.join("config")).unwrap();
    std::fs::write(
        cwd.join("config/iceoryx2.toml"),
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"evil_\"\n",
            evil.display()
        ),
    )
    .unwrap();
    let stderr = s.path("d.err");
    let mut child = s
        .command()
        .current_dir(&cwd)
        .args(["daemon", "--fake-engine", "10", "--prefix", &s.prefix])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .unwrap();
    let d = Daemon::log_only(stderr);
    d.wait_for_log("listening on", 60);
    assert!(!evil.exists(), "iceoryx2 obeyed ./config/iceoryx2.toml");
    assert!(s.runtime().join("nodes").is_dir() || s.runtime().read_dir().unwrap().count() > 0);
    signal(child.id(), libc::SIGTERM);
    assert!(child.wait().unwrap().success(), "{}", d.log());
    // Nothing robodiag made is writable by others: its runtime directory, its shared memory (iceoryx2's
    // global node counter included, which iceoryx2 itself makes 0666).
    let mut stack = vec![s.runtime()];
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with("robodiag_") {
            stack.push(e.path());
        }
    }
    while let Some(p) = stack.pop() {
        // Other tests' files may go away meanwhile.
        let Ok(m) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        assert_eq!(
            m.permissions().mode() & 0o002,
            0,
            "{} is world-writable",
            p.display()
        );
        if m.is_dir()
            && let Ok(rd) = std::fs::read_dir(&p)
        {
            stack.extend(rd.flatten().map(|e| e.path()));
        }
    }
}

#[test]
fn a_runtime_directory_of_another_user_is_refused_naming_the_path_and_the_owner() {
    if robodiag_edge_daemon::runtime::current_uid().unwrap() != 0 {
        return; // chown needs root
    }
    let s = Scratch::new("owner");
    std::fs::create_dir(s.runtime()).unwrap();
    std::fs::set_permissions(s.runtime(), std::fs::Permissions::from_mode(0o700)).unwrap();
    std::os::unix::fs::chown(s.runtime(), Some(65534), Some(65534)).unwrap();
    let mut d = Daemon::spawn(&s, "d", &["--fake-engine", "10"], &[]);
    let status = d.wait(30);
    let log = d.log();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(log.contains(&s.runtime().display().to_string()), "{log}");
    assert!(log.contains("uid 65534"), "{log}");
    assert!(!log.contains("listening on"), "{log}");
}

#[test]
fn publishing_with_no_daemon_reports_the_blocks_that_reached_nobody() {
    let s = Scratch::new("nodaemon");
    let npy = s.path("x.npy");
    robodiag_io::npy::NpyArray {
        shape: vec![4000],
        data: robodiag_io::npy::NpyData::F32(vec![0.5; 4000]),
    }
    .write(&npy)
    .unwrap();
    let out = s
        .command()
        .args([
            "publish",
            npy.to_str().unwrap(),
            "--fs",
            "1000",
            "--speed",
            "0",
        ])
        .args(["--prefix", &s.prefix, "--wait-subscriber", "0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // 4000 frames in blocks of 256: 16 blocks, none received.
    assert!(
        err.contains("16 blocks") && err.contains("16 reached no subscriber"),
        "{err}"
    );
    assert!(
        err.contains("16 of 16 block(s) may not have reached a daemon"),
        "{err}"
    );
}

#[test]
fn a_daemon_killed_mid_stream_is_counted_by_the_publisher() {
    let s = Scratch::new("kill9");
    let mut d = Daemon::start(&s, "d", &["--fake-engine", "256"]);
    let npy = s.path("x.npy");
    // 24 blocks of 256 frames at 1 kHz: about 6 s at real time.
    robodiag_io::npy::NpyArray {
        shape: vec![24 * 256],
        data: robodiag_io::npy::NpyData::F32(vec![0.5; 24 * 256]),
    }
    .write(&npy)
    .unwrap();
    let pub_err = s.path("pub.err");
    let mut publish = s
        .command()
        .args([
            "publish",
            npy.to_str().unwrap(),
            "--fs",
            "1000",
            "--speed",
            "1",
        ])
        .args(["--prefix", &s.prefix, "--wait-subscriber", "30"])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&pub_err).unwrap())
        .spawn()
        .unwrap();
    // Kill the daemon once it has received blocks.
    wait_for_blocks(&s, 2);
    d.signal(libc::SIGKILL);
    d.wait(30);
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = publish.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "watchdog: publish did not end");
        std::thread::sleep(Duration::from_millis(20));
    };
    let err = std::fs::read_to_string(&pub_err).unwrap();
    assert!(status.success(), "{err}");
    let number_before = |needle: &str| -> u64 {
        let at = err
            .find(needle)
            .unwrap_or_else(|| panic!("no {needle:?} in {err}"));
        err[..at]
            .trim_end()
            .rsplit(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    let unreached = number_before("reached no subscriber");
    let lost = number_before("sent to a subscriber that died");
    // The blocks sent to the dead daemon before its subscriber was found dead, and every block after.
    assert!(lost >= 1, "{err}");
    assert!(unreached >= 1, "{err}");
    assert!(unreached + lost <= 24, "{err}");
    assert!(err.contains("dead subscriber(s) cleaned up"), "{err}");
}

#[test]
fn a_daemon_killed_with_sigkill_is_replaced_by_a_new_one_on_the_same_services() {
    // The first daemon dies without cleaning up: its lock file and iceoryx2 files stay behind.
    let s = Scratch::new("restart");
    let mut first = Daemon::start(&s, "first", &["--fake-engine", "10"]);
    {
        let mut p = publisher(&s);
        for seq in 0..3 {
            send(&mut p, seq);
        }
        wait_for_blocks(&s, 3);
    }
    first.signal(libc::SIGKILL);
    assert!(!first.wait(30).success());
    assert!(
        !files_left(&s.runtime()).is_empty(),
        "a SIGKILLed daemon leaves its files"
    );
    // The second takes the stale lock over, cleans the dead node's resources and works: every block
    // published to it is counted, each gives its verdicts, and a clean stop leaves nothing behind.
    let second = Daemon::start(&s, "second", &["--fake-engine", "10"]);
    {
        let mut p = publisher(&s);
        for seq in 0..4 {
            send(&mut p, seq);
        }
        wait_for_blocks(&s, 4);
    }
    let log = second.log();
    assert!(!log.contains("another robodiag daemon"), "{log}");
    let (status, h) = second.stop();
    assert!(status.success(), "{h}");
    assert_eq!(h["total"]["blocks"], 4, "{h}");
    assert_eq!(h["total"]["verdicts"], 40, "{h}");
    let left = files_left(&s.runtime());
    assert!(left.is_empty(), "files left: {left:?}");
}
