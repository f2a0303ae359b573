//! Starting SUMO as a child process on a free loopback port, and reaping it.
//!
//! SUMO is killed and reaped when its [`SumoProcess`] drops, which covers returns, errors
//! and panics. On Linux it also dies with our process when that is killed outright
//! (SIGKILL, the OOM killer), where no destructor runs: the child asks the kernel for
//! SIGKILL when its parent goes (`PR_SET_PDEATHSIG`). The kernel means the parent
//! *thread*, and environments start SUMO on short-lived threads (episode prefetch), so
//! every SUMO is spawned by one spawner thread that lives as long as the process.
//! SUMO runs in its own process group, so a terminal's Ctrl-C reaches only our process;
//! a program that handles SIGINT (`train eval`) can then stop between steps and close
//! its SUMOs itself.

use std::ffi::OsString;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::net::{Ipv4Addr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use super::error::{Error, Result};

/// How to start SUMO: the process, not the simulation. What the simulation is (step
/// length, collision handling, seed) belongs to the `.sumocfg` file, which the scenario
/// writes ([`crate::scenario`]); nothing here repeats it, so the file is what SUMO runs.
/// [`SumoConfig::seed`] is the one override, for runs of one scenario with several seeds.
#[derive(Debug, Clone)]
pub struct SumoConfig {
    /// The `sumo` binary; `None` finds it with [`crate::sumo::find_sumo`].
    pub binary: Option<PathBuf>,
    /// The `.sumocfg` file (`-c`).
    pub config_file: PathBuf,
    /// `--seed`, overriding the file's; `None` keeps the file's. SUMO's seed is a C `int`.
    pub seed: Option<i32>,
    /// Pass `--no-warnings` (off by default: collision warnings are useful in the log).
    pub no_warnings: bool,
    /// Further arguments appended as given.
    pub extra_args: Vec<OsString>,
    /// File for SUMO's stdout and stderr; `None` uses a temporary file removed with the
    /// client (its tail goes into [`Error::SumoExited`] either way).
    pub log_file: Option<PathBuf>,
    /// How long to keep trying to connect while SUMO starts up.
    pub connect_timeout: Duration,
    /// Socket read and write timeout for every round trip.
    pub reply_timeout: Duration,
}

impl SumoConfig {
    /// `config_file` as it is: the file's seed, warnings on, 30 s to connect (SUMO on an
    /// emulated CPU, as in the vcan VM, can take over 10 s to listen), 60 s per reply.
    pub fn new(config_file: impl Into<PathBuf>) -> Self {
        SumoConfig {
            binary: None,
            config_file: config_file.into(),
            seed: None,
            no_warnings: false,
            extra_args: Vec::new(),
            log_file: None,
            connect_timeout: Duration::from_secs(30),
            reply_timeout: Duration::from_secs(60),
        }
    }

    /// The command-line arguments for a SUMO listening on `port`.
    pub fn args(&self, port: u16) -> Vec<OsString> {
        let mut args: Vec<OsString> = vec![
            "-c".into(),
            self.config_file.clone().into(),
            "--remote-port".into(),
            port.to_string().into(),
            "--no-step-log".into(),
        ];
        if let Some(seed) = self.seed {
            args.push("--seed".into());
            args.push(seed.to_string().into());
        }
        if self.no_warnings {
            args.push("--no-warnings".into());
        }
        args.extend(self.extra_args.iter().cloned());
        args
    }
}

/// Where SUMO's output goes.
#[derive(Debug)]
enum Log {
    Kept(PathBuf),
    Temporary(tempfile::NamedTempFile),
}

impl Log {
    fn path(&self) -> &Path {
        match self {
            Log::Kept(path) => path,
            Log::Temporary(file) => file.path(),
        }
    }
}

/// A running SUMO child; killed and reaped on drop.
#[derive(Debug)]
pub(crate) struct SumoProcess {
    child: Child,
    log: Log,
    exit: Option<ExitStatus>,
}

/// Most of SUMO's log kept for an error message.
const LOG_TAIL_BYTES: u64 = 4096;

impl SumoProcess {
    /// Starts SUMO for `config` and returns it with the address it listens on.
    pub(crate) fn start(config: &SumoConfig) -> Result<(SumoProcess, SocketAddr)> {
        crate::leftovers::clean_once();
        let binary = match &config.binary {
            Some(binary) => binary.clone(),
            None => crate::sumo::find_sumo().map_err(|e| Error::Spawn(e.to_string()))?,
        };
        let port = free_loopback_port()?;
        let log = match &config.log_file {
            Some(path) => Log::Kept(path.clone()),
            None => Log::Temporary(
                tempfile::Builder::new()
                    .prefix(&crate::leftovers::sumo_log_prefix())
                    .suffix(".log")
                    .tempfile()?,
            ),
        };
        let out = File::create(log.path())?;
        let err = out.try_clone()?;
        let mut command = crate::sumo::command(&binary);
        command
            .args(config.args(port))
            .stdin(Stdio::null())
            .stdout(Stdio::from(out))
            .stderr(Stdio::from(err));
        // Its own process group: a Ctrl-C in the terminal goes to our process, which
        // decides how to stop (and SUMO dies with it in any case, see the module docs).
        #[cfg(unix)]
        {
            use std::os::unix::process::CommandExt as _;
            command.process_group(0);
        }
        let child = spawn_tied_to_process(command)
            .map_err(|e| Error::Spawn(format!("{}: {e}", binary.display())))?;
        let process = SumoProcess {
            child,
            log,
            exit: None,
        };
        Ok((process, SocketAddr::from((Ipv4Addr::LOCALHOST, port))))
    }

    pub(crate) fn pid(&self) -> u32 {
        self.child.id()
    }

    pub(crate) fn log_path(&self) -> &Path {
        self.log.path()
    }

    /// The exit status if SUMO has ended (reaping it).
    pub(crate) fn try_exit(&mut self) -> Option<ExitStatus> {
        if self.exit.is_none() {
            self.exit = self.child.try_wait().ok().flatten();
        }
        self.exit
    }

    /// Waits up to `limit` for SUMO to end.
    pub(crate) fn wait_exit(&mut self, limit: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(status) = self.try_exit() {
                return Some(status);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// [`Error::SumoExited`] for an ended SUMO.
    pub(crate) fn exited_error(&self, status: ExitStatus) -> Error {
        Error::SumoExited {
            status: status.to_string(),
            log_tail: self.log_tail(),
        }
    }

    /// The last lines of the log (at most 4 KiB).
    pub(crate) fn log_tail(&self) -> String {
        let mut text = String::new();
        if let Ok(mut file) = File::open(self.log.path()) {
            let len = file.metadata().map(|m| m.len()).unwrap_or(0);
            let from = len.saturating_sub(LOG_TAIL_BYTES);
            let mut bytes = Vec::new();
            if file.seek(SeekFrom::Start(from)).is_ok() && file.read_to_end(&mut bytes).is_ok() {
                text = String::from_utf8_lossy(&bytes).into_owned();
            }
        }
        text
    }

    /// Kills SUMO (if still running) and reaps it.
    pub(crate) fn kill(&mut self) {
        if self.try_exit().is_none() {
            // Fails only if it has just exited; the wait below reaps it either way.
            let _ = self.child.kill();
            self.exit = self.child.wait().ok();
        }
    }
}

impl Drop for SumoProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Spawns `command` so that the child dies with this process (see the module docs).
#[cfg(target_os = "linux")]
fn spawn_tied_to_process(command: Command) -> std::io::Result<Child> {
    use std::sync::mpsc::{channel, SendError, Sender};
    use std::sync::{Mutex, OnceLock};

    type Request = (Command, Sender<std::io::Result<Child>>);
    static SPAWNER: OnceLock<Mutex<Sender<Request>>> = OnceLock::new();

    let spawner = SPAWNER.get_or_init(|| {
        let (requests, incoming) = channel::<Request>();
        let started = std::thread::Builder::new()
            .name("sumo-spawner".into())
            .spawn(move || {
                // Every SUMO's parent-death link: the loop ends only with the process
                // (the sender lives in a static).
                for (mut command, reply) in incoming {
                    die_with_parent(&mut command);
                    let _ = reply.send(command.spawn());
                }
            });
        if let Err(e) = started {
            tracing::warn!(error = %e, "no SUMO spawner thread; SUMO may outlive a killed run");
        }
        Mutex::new(requests)
    });
    let (reply, answer) = channel();
    let sent = spawner
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .send((command, reply));
    match sent {
        Ok(()) => answer
            .recv()
            .unwrap_or_else(|_| Err(std::io::Error::other("the SUMO spawner thread is gone"))),
        // No spawner thread: spawn here, without the link (this thread may be short-lived).
        Err(SendError((mut command, _))) => command.spawn(),
    }
}

/// Makes the child of `command` receive SIGKILL when the spawning thread ends.
#[cfg(target_os = "linux")]
fn die_with_parent(command: &mut Command) {
    use rustix::process::{getpid, getppid, set_parent_process_death_signal, Signal};
    use std::os::unix::process::CommandExt as _;
    let parent = getpid();
    // SAFETY: the hook runs in the forked child before exec and makes only
    // async-signal-safe calls (the prctl and getppid system calls, no allocation).
    unsafe {
        command.pre_exec(move || {
            set_parent_process_death_signal(Some(Signal::KILL))?;
            // The parent may have died before the request took effect.
            if getppid() != Some(parent) {
                return Err(std::io::Error::other("parent exited during spawn"));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn spawn_tied_to_process(mut command: Command) -> std::io::Result<Child> {
    command.spawn()
}

/// A loopback port that was free a moment ago: bind port 0, read it, release it. Another
/// process could take it before SUMO binds it; SUMO then exits and the connect loop
/// reports [`Error::SumoExited`] with its log.
fn free_loopback_port() -> Result<u16> {
    let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?;
    Ok(listener.local_addr()?.port())
}
