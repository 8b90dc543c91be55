//! `serve --viewer`: rerun's web viewer (served from the binary itself: the `rerun` crate
//! carries it, nothing is downloaded) and the rerun gRPC proxy it reads from, on the next
//! port. Every calibration session logs under `/sessions/<id>/`, servo steps under
//! `/servo/<session>/`. Bounded twice: pictures at
//! most `--viewer-images-per-second` per session, and the proxy's buffer at
//! `--viewer-memory` bytes (the oldest data goes first; a viewer that connects late sees the
//! newest).

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use bodyschema_model::{Camera, HandGeometry, JointOffsets, PartSet};
use bodyschema_renderer::Gpu;
use rerun::{MemoryLimit, PlaybackBehavior, RecordingStream, RecordingStreamBuilder, ServerOptions};

use super::{CalibrationView, LiveView};

/// The viewer's flags of `bodyschema serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewerArgs {
    /// Serve rerun's web viewer on PORT (the sessions live under /sessions/<id>/; the viewer
    /// reads them from a rerun proxy on PORT + 1) [default port: 9090]. Off without it.
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "9090")]
    pub viewer: Option<u16>,
    /// Bytes the viewer's proxy buffers at most (the oldest data is dropped first)
    #[arg(long, value_name = "BYTES", default_value_t = 256 << 20)]
    pub viewer_memory: u64,
    /// Pictures (images, edges, outlines) a session sends the viewer per second at most; the
    /// scalars go every frame
    #[arg(long, value_name = "N", default_value_t = 10.0)]
    pub viewer_images_per_second: f64,
}

/// The hosted viewer and the stream every session logs to.
pub struct ViewerServer {
    stream: RecordingStream,
    /// The servo steps' `time`: seconds since the viewer started.
    started: std::time::Instant,
    /// Servo steps logged so far (their `frame`).
    servo_steps: std::sync::atomic::AtomicU64,
    picture_interval: Duration,
    /// Dropping it stops the web server.
    _web: re_web_viewer_server::WebViewerServer,
    url: String,
}

impl std::fmt::Debug for ViewerServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewerServer")
            .field("url", &self.url)
            .field("picture_interval", &self.picture_interval)
            .finish()
    }
}

impl ViewerArgs {
    /// Refuses what cannot be served, before the server loads anything. The proxy and the
    /// web server have no TLS and no tokens: off a loopback address they need `insecure`,
    /// and they are refused beside a token (they would show what it guards).
    pub fn check(&self, listen: SocketAddr, insecure: bool, token: bool) -> Result<()> {
        let Some(port) = self.viewer else { return Ok(()) };
        let ip = listen.ip();
        if !ip.is_loopback() {
            if token {
                bail!(
                    "--viewer on {ip}: the viewer cannot check --token-file's token; listen on a loopback address (reach it through an SSH tunnel) or leave --viewer off"
                );
            }
            if !insecure {
                bail!(
                    "--viewer on {ip}: the viewer has no TLS; give --insecure to serve it unencrypted, or listen on a loopback address"
                );
            }
        }
        if !(self.viewer_images_per_second.is_finite() && self.viewer_images_per_second > 0.0) {
            bail!("--viewer-images-per-second must be a positive number, got {}", self.viewer_images_per_second);
        }
        if self.viewer_memory < 1 << 20 {
            bail!("--viewer-memory must be at least 1048576 bytes (1 MiB), got {}", self.viewer_memory);
        }
        if port == 0 || port == u16::MAX {
            bail!("--viewer {port}: the proxy needs the next port as well; give a port from 1 to 65534");
        }
        Ok(())
    }
}

impl ViewerServer {
    /// The viewer of `args` (checked by [`ViewerArgs::check`]) on `listen`'s address, when
    /// `--viewer` asks for one.
    pub fn start(args: &ViewerArgs, listen: SocketAddr, insecure: bool, token: bool) -> Result<Option<ViewerServer>> {
        args.check(listen, insecure, token)?;
        let Some(port) = args.viewer else { return Ok(None) };
        let (ip, proxy_port) = (listen.ip(), port + 1);
        let bind = ip.to_string();
        let options = ServerOptions {
            playback_behavior: PlaybackBehavior::NewestFirst,
            memory_limit: MemoryLimit::from_bytes(args.viewer_memory),
            ..Default::default()
        };
        let stream = RecordingStreamBuilder::new("bodyschema_serve")
            .serve_grpc_opts(&bind, proxy_port, options)
            .with_context(|| format!("--viewer: cannot serve the viewer's proxy on {bind}:{proxy_port}"))?;
        let host = host_for_urls(ip);
        let proxy = format!("rerun+http://{host}:{proxy_port}/proxy");
        let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
            bind_ip: bind.clone(),
            web_port: port.into(),
            connect_to: vec![proxy.clone()],
            open_browser: false,
            ..Default::default()
        })
        .with_context(|| format!("--viewer: cannot serve the web viewer on {bind}:{port}"))?;
        let url = format!("http://{host}:{port}/?url={}", proxy.replace('+', "%2B"));
        tracing::info!(url = %url, "viewer");
        Ok(Some(ViewerServer {
            stream,
            started: std::time::Instant::now(),
            servo_steps: std::sync::atomic::AtomicU64::new(0),
            picture_interval: Duration::from_secs_f64(1.0 / args.viewer_images_per_second),
            _web: web,
            url,
        }))
    }

    /// The address to open in a browser.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The view of calibration session `id`.
    pub fn calibration(
        &self,
        id: &str,
        gpu: Arc<Gpu>,
        parts: &PartSet,
        cameras: &[Camera],
        geometry: HandGeometry,
        offsets: JointOffsets,
    ) -> Result<CalibrationView> {
        let view = LiveView::new(self.stream.clone(), &format!("sessions/{id}"));
        Ok(CalibrationView::new(view, gpu, parts, cameras, geometry, offsets)?
            .with_picture_interval(self.picture_interval))
    }
}

impl ViewerServer {
    /// One `Servo.Step` under `servo/<key>/` (`key`: the session, or `raw`): the hand on the
    /// calibrated kinematics and the desired position in the camera (m), and the step's
    /// errors; `frame` counts the server's servo steps, `time` is seconds since it started.
    pub fn servo_step(&self, key: &str, hand_m: [f64; 3], goal_m: [f64; 3], errors: (f64, f64)) {
        let view = LiveView::new(self.stream.clone(), &format!("servo/{key}"));
        let step = self.servo_steps.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        view.at_frame(step, self.started.elapsed().as_secs_f64());
        let point = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
        let radius = rerun::Radius::new_ui_points(6.0);
        view.log(
            "hand",
            &rerun::Points3D::new([point(hand_m)]).with_colors([crate::overlay::AFTER]).with_radii([radius]),
        );
        view.log("goal", &rerun::Points3D::new([point(goal_m)]).with_colors([[255, 255, 255]]).with_radii([radius]));
        view.log("error/translation_m", &rerun::Scalars::single(errors.0));
        view.log("error/rotation_deg", &rerun::Scalars::single(errors.1));
    }
}

/// The host a browser on this machine reaches `ip` by.
fn host_for_urls(ip: IpAddr) -> String {
    match ip {
        ip if ip.is_unspecified() || ip.is_loopback() => "127.0.0.1".to_owned(),
        IpAddr::V6(v6) => format!("[{v6}]"),
        IpAddr::V4(v4) => v4.to_string(),
    }
}
