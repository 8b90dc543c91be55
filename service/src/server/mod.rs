//! `bodyschema serve`: the gRPC server. `main` only wires; each service is a struct over the
//! shared [`ServerState`] that delegates to library code.

mod calibration;
mod convert;
mod hand_pose;
mod kinematics;
mod reachability;
mod robot;
mod servo;
mod state;
mod store;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result, bail};
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_proto::v1::calibration_server::CalibrationServer;
use bodyschema_proto::v1::hand_pose_server::HandPoseServer;
use bodyschema_proto::v1::reachability_server::ReachabilityServer;
use bodyschema_proto::v1::robot_server::RobotServer;
use bodyschema_proto::v1::servo_server::ServoServer;
use bodyschema_renderer::{AdapterChoice, Gpu};
use prost::Message;
use tokio::sync::Semaphore;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic::{Request, Status};

use self::state::{ArmEntry, ArmReach, Limits, RobotEntry, ServerState};
use crate::robot_args::RobotArgs;
use bodyschema_calib::reach::ReachSetup;
use bodyschema_model::HandGeometry;

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Address to listen on (port 0: any free port; the address is printed)
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// Folder for the server's state
    #[arg(long, value_name = "DIR")]
    data_dir: PathBuf,
    /// TLS certificate and key (PEM); required to listen on a non-loopback address
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Listen on a non-loopback address without TLS
    #[arg(long)]
    insecure: bool,
    /// A file holding the bearer token every call must carry (`authorization: Bearer TOKEN`)
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// Calibration sessions held at once
    #[arg(long, default_value_t = 16)]
    max_sessions: usize,
    /// Particles a session may ask for
    #[arg(long, default_value_t = 2000)]
    max_particles: usize,
    /// Pixels of one image
    #[arg(long, default_value_t = 4096 * 4096)]
    max_image_pixels: u64,
    /// Size of one request message (bytes)
    #[arg(long, default_value_t = 64 << 20)]
    max_message_bytes: usize,
    /// GPU jobs (frames, renders) run at once; the rest wait their turn in arrival order
    #[arg(long, default_value_t = 2)]
    gpu_jobs: usize,
}

/// The token check every call goes through, before any state is touched.
fn authenticate(token: Option<Arc<str>>) -> impl Fn(Request<()>) -> Result<Request<()>, Status> + Clone {
    move |request: Request<()>| {
        let Some(token) = &token else { return Ok(request) };
        let given = request.metadata().get("authorization").and_then(|v| v.to_str().ok()).unwrap_or_default();
        match given.strip_prefix("Bearer ") {
            Some(t) if t.as_bytes() == token.as_bytes() => Ok(request),
            _ => Err(Status::unauthenticated("a valid `authorization: Bearer TOKEN` is required")),
        }
    }
}

/// The robot and its arms' maps: the stored map of an arm when there is one, else an empty
/// map over the arm's gaze box.
fn robot_entry(args: &RobotArgs, store: &store::Store) -> Result<RobotEntry> {
    let loaded = args.load(true)?;
    let mut arms = Vec::new();
    for arm in &loaded.profile.arms {
        let hand = HandGeometry::new(&loaded.robot, &loaded.profile.cameras, &arm.hand, &arm.fingertips)
            .inspect_err(|e| tracing::warn!(arm = %arm.name, "HandPose is off for this arm: {e:#}"))
            .ok();
        // An arm without a gaze box (or a robot without a stereo head) serves no map.
        let reach = match ReachSetup::new(&loaded.robot, &loaded.profile, &arm.name) {
            Ok(setup) => {
                let body = setup.whole_body()?;
                let map = match store.map(&loaded.profile.name, &arm.name)? {
                    Some((json, revision)) => {
                        let map = ReachabilityMap::from_json(&json)
                            .with_context(|| format!("the stored {} arm map (revision {revision})", arm.name))?;
                        tracing::info!(arm = %arm.name, revision, attempts = map.attempts().len(), "map restored");
                        map
                    }
                    None => ReachabilityMap::new(&arm.name, setup.lower, setup.upper)?,
                };
                Some(ArmReach { body, map: Mutex::new(map) })
            }
            Err(e) => {
                tracing::warn!(arm = %arm.name, "Reachability is off for this arm: {e}");
                None
            }
        };
        arms.push(ArmEntry { name: arm.name.clone(), hand, reach });
    }
    Ok(RobotEntry { loaded, arms })
}

async fn resume_session(state: &Arc<ServerState>, row: &store::StoredSession) -> Result<state::Session> {
    let request = bodyschema_proto::v1::CreateSessionRequest::decode(row.request.as_slice())
        .context("its creation request does not decode")?;
    let (mut session, _) = calibration::open_session(state, &request, row.id.clone())
        .await
        .map_err(|e| anyhow::anyhow!("{}", e.message()))?;
    let progress = &row.progress;
    if let Some(snapshot) = &progress.filter_snapshot {
        session.calibrator.restore(snapshot)?;
    }
    (session.last_frame_used, session.last_timestamp_s) = (progress.last_frame_used, progress.last_timestamp_s);
    Ok(session)
}

/// Rebuilds the stored sessions, each with its particle cloud where it was.
async fn resume_sessions(state: &Arc<ServerState>) -> Result<()> {
    let stored = state::lock(&state.store).map_err(|e| anyhow::anyhow!("{e}"))?.sessions()?;
    for row in stored {
        // A session that cannot come back (its robot is no longer served, its snapshot does not
        // fit) is left in the database and named in the log; the others resume.
        match resume_session(state, &row).await {
            Ok(session) => {
                tracing::info!(session = %row.id, frames_used = session.calibrator.filter().frames_used(), "session resumed");
                state::lock(&state.sessions)
                    .map_err(|e| anyhow::anyhow!("{e}"))?
                    .insert(row.id.clone(), Arc::new(Mutex::new(session)));
            }
            Err(e) => tracing::error!(session = %row.id, "cannot resume the stored session: {e:#}"),
        }
    }
    Ok(())
}

async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut terminate = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("cannot listen for SIGTERM: {e}");
                let _ = interrupt.await;
                return;
            }
        };
        tokio::select! {
            _ = interrupt => {}
            _ = terminate.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = interrupt.await;
    tracing::info!("shutting down: finishing the calls in flight");
}

pub fn run(args: ServeArgs) -> Result<()> {
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(cert), Some(key)) => {
            let cert = std::fs::read(cert).with_context(|| format!("cannot read --tls-cert {}", cert.display()))?;
            let key = std::fs::read(key).with_context(|| format!("cannot read --tls-key {}", key.display()))?;
            Some(ServerTlsConfig::new().identity(Identity::from_pem(cert, key)))
        }
        _ => None,
    };
    if !args.listen.ip().is_loopback() && tls.is_none() && !args.insecure {
        bail!(
            "--listen {} is not a loopback address: give --tls-cert and --tls-key, or --insecure to serve it unencrypted",
            args.listen
        );
    }
    let token: Option<Arc<str>> = match &args.token_file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read --token-file {}", path.display()))?;
            let token = text.trim();
            if token.is_empty() {
                bail!("--token-file {} is empty", path.display());
            }
            Some(token.into())
        }
        None => None,
    };
    if args.gpu_jobs == 0 {
        bail!("--gpu-jobs must be at least 1");
    }
    std::fs::create_dir_all(&args.data_dir)
        .with_context(|| format!("cannot create --data-dir {}", args.data_dir.display()))?;
    let store = store::Store::open(&args.data_dir)?;
    tracing::info!(data_dir = %args.data_dir.display(), schema = store.schema_version()?, "database open");
    let entry = robot_entry(&args.robot, &store)?;
    let name = entry.loaded.profile.name.clone();
    store.put_robot(&name, &robot::describe(&entry).encode_to_vec())?;
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    tracing::info!(robot = %name, adapter = %gpu.report, "loaded");
    let state = Arc::new(ServerState {
        robots: HashMap::from([(name.clone(), Arc::new(entry))]),
        default_robot: name,
        gpu,
        sessions: Mutex::new(HashMap::new()),
        gpu_jobs: Semaphore::new(args.gpu_jobs),
        limits: Limits {
            max_sessions: args.max_sessions,
            max_particles: args.max_particles,
            max_image_pixels: args.max_image_pixels,
            max_message_bytes: args.max_message_bytes,
        },
        store: Mutex::new(store),
        renderers: Mutex::new(HashMap::new()),
    });
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start the runtime")?;
    runtime.block_on(async {
        resume_sessions(&state).await?;
        serve(args.listen, tls, token, state).await
    })
}

async fn serve(
    listen: SocketAddr,
    tls: Option<ServerTlsConfig>,
    token: Option<Arc<str>>,
    state: Arc<ServerState>,
) -> Result<()> {
    let limit = state.limits.max_message_bytes;
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<CalibrationServer<calibration::CalibrationService>>().await;
    health.set_serving::<ReachabilityServer<reachability::ReachabilityService>>().await;
    health.set_serving::<RobotServer<robot::RobotService>>().await;
    health.set_serving::<HandPoseServer<hand_pose::HandPoseService>>().await;
    health.set_serving::<ServoServer<servo::ServoService>>().await;
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(bodyschema_proto::v1::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    // v1 for grpcurl and current clients, v1alpha for older ones (grpcio-reflection).
    let reflection_v1 = reflection().build_v1().context("reflection")?;
    let reflection_v1alpha = reflection().build_v1alpha().context("reflection")?;
    let listener = tokio::net::TcpListener::bind(listen).await.with_context(|| format!("cannot listen on {listen}"))?;
    let address = listener.local_addr()?;
    let mut server = Server::builder();
    if let Some(tls) = tls {
        server = server.tls_config(tls).context("TLS")?;
    }
    let router = server
        .layer(tonic::service::InterceptorLayer::new(authenticate(token)))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(
            CalibrationServer::new(calibration::CalibrationService { state: state.clone() })
                .max_decoding_message_size(limit),
        )
        .add_service(
            ReachabilityServer::new(reachability::ReachabilityService { state: state.clone() })
                .max_decoding_message_size(limit),
        )
        .add_service(RobotServer::new(robot::RobotService { state: state.clone() }).max_decoding_message_size(limit))
        .add_service(
            HandPoseServer::new(hand_pose::HandPoseService { state: state.clone() }).max_decoding_message_size(limit),
        )
        .add_service(ServoServer::new(servo::ServoService { state: state.clone() }).max_decoding_message_size(limit));
    // The one line scripts wait for: the address actually bound (port 0 picks one).
    println!("listening on {address}");
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    tracing::info!(%address, "serving");
    router
        .serve_with_incoming_shutdown(tokio_stream::wrappers::TcpListenerStream::new(listener), shutdown_signal())
        .await
        .context("the server failed")?;
    tracing::info!("stopped");
    Ok(())
}
