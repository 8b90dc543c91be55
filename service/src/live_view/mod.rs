//! The live view: what a command or the server is doing, logged to rerun (a `.rrd`
//! recording, a running viewer, or the web viewer `serve --viewer` hosts). Entities live
//! under one root (`/` for a command, `/sessions/<id>/` for a server session) on two
//! timelines: `frame` (the frame's index) and `time` (the frame's timestamp, seconds).
//! Logging never fails a calibration: a viewer that went away is warned about once, and
//! the work goes on.

mod calibration;
mod reach;
mod server;
mod servo;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder};

pub use calibration::{CalibrationView, ViewedFrame};
pub use reach::{log_reach_map, log_strategy_sweep};
pub use server::{ViewerArgs, ViewerServer};
pub use servo::log_servo;

/// `simulate --rerun`: each camera's picture (`cameras/<camera>`) and the encoders
/// (`encoders/<port>/<index>`, degrees) of frame `index`; the true offsets go to `truth`.
pub fn log_simulated_frame(
    view: &LiveView,
    index: u64,
    time_s: f64,
    cameras: &[bodyschema_model::Camera],
    frame: &bodyschema_experiments::SimulatedFrame,
) {
    view.at_frame(index, time_s);
    for (camera, image) in cameras.iter().zip(&frame.images) {
        view.log(&format!("cameras/{}", camera.name), &calibration::image_archetype(image));
    }
    for (port, values) in &frame.encoders {
        for (k, value) in values.iter().enumerate() {
            view.log(&format!("encoders/{port}/{k}"), &rerun::Scalars::single(*value));
        }
    }
}

/// Where the address of `--rerun-connect` points when none is given: a viewer started with
/// `rerun` on this machine.
pub const DEFAULT_CONNECT: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The live-view flags of a command.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RerunArgs {
    /// Save a rerun recording of the run to FILE (.rrd; open it with `rerun FILE`)
    #[arg(long, value_name = "FILE")]
    pub rerun: Option<PathBuf>,
    /// Stream the run to a running rerun viewer [default address: rerun+http://127.0.0.1:9876/proxy]
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_CONNECT)]
    pub rerun_connect: Option<String>,
}

impl RerunArgs {
    /// Refuses both flags at once and an address that is not a rerun proxy's, before any
    /// work starts.
    pub fn check(&self) -> Result<()> {
        if self.rerun.is_some() && self.rerun_connect.is_some() {
            anyhow::bail!("give --rerun FILE or --rerun-connect ADDR, not both");
        }
        if let Some(address) = &self.rerun_connect {
            let proxy = matches!(
                address.parse::<rerun::external::re_uri::RedapUri>(),
                Ok(rerun::external::re_uri::RedapUri::Proxy(_))
            );
            if !proxy {
                anyhow::bail!("--rerun-connect {address}: not a rerun viewer's address (rerun+http://HOST:PORT/proxy)");
            }
            // rerun's client waits for its viewer without end: one that is not there would
            // hold the command at its last frame.
            if !listening(address) {
                anyhow::bail!(
                    "--rerun-connect {address}: nothing listens there; start the viewer first (`rerun`, or `bodyschema serve --viewer`)"
                );
            }
        }
        Ok(())
    }

    /// The live view the flags ask for (`None`: neither flag), recorded as application
    /// `application` (`bodyschema_<command>`: rerun's application ids take no spaces).
    pub fn open(&self, application: &'static str) -> Result<Option<LiveView>> {
        self.check()?;
        let builder = || RecordingStreamBuilder::new(application);
        let stream = match (&self.rerun, &self.rerun_connect) {
            (Some(path), _) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("--rerun: cannot create {}", dir.display()))?;
                }
                builder().save(path).with_context(|| format!("--rerun: cannot write {}", path.display()))?
            }
            (None, Some(address)) => builder()
                .connect_grpc_opts(address.clone())
                .with_context(|| format!("--rerun-connect {address}: cannot stream to it"))?,
            (None, None) => return Ok(None),
        };
        Ok(Some(LiveView::new(stream, "")))
    }
}

/// Whether something accepts a TCP connection at the host and port of a rerun address
/// (`rerun+http://HOST:PORT/...`) within two seconds.
fn listening(address: &str) -> bool {
    use std::net::ToSocketAddrs;
    let rest = address.split_once("://").map_or(address, |(_, rest)| rest);
    let host_port = rest.split('/').next().unwrap_or_default();
    let Ok(addresses) = host_port.to_socket_addrs() else { return false };
    addresses.into_iter().any(|a| std::net::TcpStream::connect_timeout(&a, std::time::Duration::from_secs(2)).is_ok())
}

/// How long the end of a command waits for its viewer to take what is buffered.
const FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(20);

/// A rerun stream and the entity root this view logs under.
#[derive(Debug)]
pub struct LiveView {
    stream: RecordingStream,
    root: String,
    warned: AtomicBool,
    /// A flush that timed out: the stream is not dropped (rerun's client would wait for its
    /// viewer without end), it goes with the process.
    stuck: AtomicBool,
}

impl Drop for LiveView {
    fn drop(&mut self) {
        if self.stuck.load(Ordering::Relaxed) {
            // One more reference that is never released keeps the stream's blocking drop
            // from running.
            std::mem::forget(self.stream.clone());
        }
    }
}

impl LiveView {
    /// Logs under `root` (no leading or trailing `/`; empty: the recording's root).
    pub fn new(stream: RecordingStream, root: &str) -> LiveView {
        let root = root.trim_matches('/').to_owned();
        LiveView { stream, root, warned: AtomicBool::new(false), stuck: AtomicBool::new(false) }
    }

    /// The full entity path of `path` under this view's root.
    pub fn path(&self, path: &str) -> String {
        if self.root.is_empty() { path.to_owned() } else { format!("{}/{path}", self.root) }
    }

    /// What follows is logged at frame `index`, timestamp `time_s`.
    pub fn at_frame(&self, index: u64, time_s: f64) {
        self.stream.set_time_sequence("frame", index as i64);
        self.stream.set_duration_secs("time", time_s);
    }

    /// Logs `what` at `path` under the root.
    pub fn log(&self, path: &str, what: &impl AsComponents) {
        self.report(self.stream.log(self.path(path), what));
    }

    /// Logs `what` at `path` once, outside the timelines (descriptions, settings).
    pub fn log_static(&self, path: &str, what: &impl AsComponents) {
        self.report(self.stream.log_static(self.path(path), what));
    }

    /// A line in the view's text log (`log` under the root) at `level`
    /// (`rerun::TextLogLevel::INFO`, `WARN`, …).
    pub fn text(&self, level: &str, text: impl Into<String>) {
        self.log("log", &rerun::TextLog::new(text.into()).with_level(level));
    }

    /// Writes out what is buffered (the end of a command), waiting at most [`FLUSH_TIMEOUT`].
    pub fn flush(&self) {
        if let Err(e) = self.stream.flush_with_timeout(FLUSH_TIMEOUT) {
            tracing::warn!("the live view could not deliver all it was given (the results are written): {e}");
            self.stuck.store(true, Ordering::Relaxed);
        }
    }

    fn report(&self, logged: rerun::RecordingStreamResult<()>) {
        if let Err(e) = logged
            && !self.warned.swap(true, Ordering::Relaxed)
        {
            tracing::warn!("the live view refused an entry (the run goes on): {e}");
        }
    }
}
