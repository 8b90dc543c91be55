//! `bodyschema serve`: the gRPC server. `run` only wires: each service is a struct holding
//! the state it needs (the robots, sessions, jobs and database it shares with others behind
//! `Arc`, what it alone uses by value) and delegates to library code. [`lifecycle`] holds what a server
//! does once: the data-dir lock, restoring (or quarantining) stored state, the shutdown.

mod auth;
mod calibration;
mod connections;
mod convert;
mod database;
mod filter_settings;
mod frame_in;
mod hand_pose;
mod jobs;
mod kinematics;
mod lifecycle;
mod limits;
mod reach;
mod reachability;
mod reaching;
mod renderer_cache;
mod robot;
mod robots;
mod servo;
mod sessions;
mod status;
mod store;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use bodyschema_proto::v1::calibration_server::CalibrationServer;
use bodyschema_proto::v1::hand_pose_server::HandPoseServer;
use bodyschema_proto::v1::reach_server::ReachServer;
use bodyschema_proto::v1::reachability_server::ReachabilityServer;
use bodyschema_proto::v1::reaching_server::ReachingServer;
use bodyschema_proto::v1::robot_server::RobotServer;
use bodyschema_proto::v1::servo_server::ServoServer;
use bodyschema_renderer::{AdapterChoice, Gpu};
use prost::Message;
use tokio::sync::Semaphore;
use tonic::transport::{Identity, Server, ServerTlsConfig};

use self::calibration::{CalibrationService, CalibrationServiceState};
use self::connections::ConnectionLimits;
use self::database::Database;
use self::hand_pose::HandPoseService;
use self::jobs::Jobs;
use self::kinematics::Postures;
use self::limits::Limits;
use self::reach::{ReachService, ReachState};
use self::reachability::{ReachabilityService, ReachabilityState};
use self::reaching::{ReachingService, ReachingState};
use self::renderer_cache::RendererCache;
use self::robot::RobotService;
use self::robots::Robots;
use self::servo::ServoService;
use self::sessions::SessionTable;
use crate::live_view::{ViewerArgs, ViewerServer};
use crate::robot_args::RobotArgs;
use crate::set_files::SetFiles;

/// `bodyschema serve`'s flags: where it listens and keeps its state, and the limits that keep
/// one client from exhausting it (each error a client gets names the flag it ran into).
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Address to listen on (port 0: any free port; the address is printed)
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// Folder for the server's state (one server per folder: a lock file refuses a second)
    #[arg(long, value_name = "DIR")]
    data_dir: PathBuf,
    /// Folder Replay reads recorded sets from (paths relative to it; no symbolic links);
    /// without it Replay is off
    #[arg(long, value_name = "DIR")]
    sets_dir: Option<PathBuf>,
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
    /// Calibration sessions held at once (also when stored ones are resumed)
    #[arg(long, default_value_t = 16)]
    max_sessions: usize,
    /// Particles a session may ask for
    #[arg(long, default_value_t = 2000)]
    max_particles: usize,
    /// Views one frame of a session renders: particles × cameras × window
    #[arg(long, default_value_t = 16_000)]
    max_views_per_frame: usize,
    /// Frames a session keeps for its window: (window − 1) × window_spacing
    #[arg(long, default_value_t = 64)]
    max_window_frames: usize,
    /// Pixels of one image (checked against the header before decoding)
    #[arg(long, default_value_t = 4096 * 4096)]
    max_image_pixels: u64,
    /// Size of one request message (bytes)
    #[arg(long, default_value_t = 16 << 20)]
    max_message_bytes: usize,
    /// Frames the server holds at once, read and waiting or in work (a stream is read from
    /// only when there is room)
    #[arg(long, default_value_t = 16)]
    max_queued_frames: usize,
    /// Frames of one session waiting or in work (more: RESOURCE_EXHAUSTED)
    #[arg(long, default_value_t = 2)]
    max_session_queue: usize,
    /// GPU jobs (frames, renders) run at once; the rest wait their turn in arrival order
    #[arg(long, default_value_t = 2)]
    gpu_jobs: usize,
    /// CPU jobs (image decoding, kinematics, maps) run at once [default: the CPU cores]
    #[arg(long)]
    cpu_jobs: Option<usize>,
    /// Memory the sessions' shared renderers may take (bytes, counted at 16 per atlas pixel: what a renderer allocates)
    #[arg(long, default_value_t = 2 << 30)]
    max_renderer_bytes: u64,
    /// TCP connections held at once
    #[arg(long, default_value_t = 256)]
    max_connections: usize,
    /// TCP connections held at once from one address
    #[arg(long, default_value_t = 64)]
    max_connections_per_ip: usize,
    /// Concurrent calls (HTTP/2 streams) on one connection
    #[arg(long, default_value_t = 32)]
    max_streams_per_connection: u32,
    /// Seconds a new connection has to send its first bytes
    #[arg(long, default_value_t = 10)]
    handshake_timeout_s: u64,
    /// Seconds a connection may send nothing (keep-alive pings are sent every 30 s)
    #[arg(long, default_value_t = 300)]
    idle_timeout_s: u64,
    /// Entries one History call returns at most
    #[arg(long, default_value_t = 10_000)]
    max_history_page: usize,
    /// Attempts one reachability map holds
    #[arg(long, default_value_t = 20_000)]
    max_map_attempts: usize,
    /// Largest file Replay reads from a set (bytes)
    #[arg(long, default_value_t = crate::set_files::DEFAULT_MAX_FILE_BYTES)]
    max_set_file_bytes: u64,
    #[command(flatten)]
    viewer: ViewerArgs,
}

impl ServeArgs {
    fn limits(&self) -> Limits {
        Limits {
            max_sessions: self.max_sessions,
            max_particles: self.max_particles,
            max_image_pixels: self.max_image_pixels,
            max_message_bytes: self.max_message_bytes,
            max_views_per_frame: self.max_views_per_frame,
            max_window_frames: self.max_window_frames,
            max_session_queue: self.max_session_queue,
            max_history: self.max_history_page,
            max_map_attempts: self.max_map_attempts,
        }
    }

    fn connection_limits(&self) -> ConnectionLimits {
        ConnectionLimits {
            total: self.max_connections,
            per_ip: self.max_connections_per_ip,
            handshake: Duration::from_secs(self.handshake_timeout_s),
            idle: Duration::from_secs(self.idle_timeout_s),
        }
    }

    /// Refuses limits of 0 (every one must let something through).
    fn check(&self) -> Result<()> {
        let counts = [
            ("--gpu-jobs", self.gpu_jobs),
            ("--max-queued-frames", self.max_queued_frames),
            ("--max-session-queue", self.max_session_queue),
            ("--max-connections", self.max_connections),
            ("--max-connections-per-ip", self.max_connections_per_ip),
            ("--max-streams-per-connection", self.max_streams_per_connection as usize),
            ("--handshake-timeout-s", self.handshake_timeout_s as usize),
            ("--idle-timeout-s", self.idle_timeout_s as usize),
        ];
        if let Some((flag, _)) = counts.iter().find(|(_, v)| *v == 0) {
            bail!("{flag} must be at least 1");
        }
        if self.cpu_jobs == Some(0) {
            bail!("--cpu-jobs must be at least 1");
        }
        Ok(())
    }
}

fn tls_config(args: &ServeArgs) -> Result<Option<ServerTlsConfig>> {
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
    Ok(tls)
}

fn token(args: &ServeArgs) -> Result<Option<Arc<str>>> {
    let Some(path) = &args.token_file else { return Ok(None) };
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read --token-file {}", path.display()))?;
    let token = text.trim();
    if token.is_empty() {
        bail!("--token-file {} is empty", path.display());
    }
    Ok(Some(token.into()))
}

pub fn run(args: ServeArgs) -> Result<()> {
    args.check()?;
    let tls = tls_config(&args)?;
    let token = token(&args)?;
    args.viewer.check(args.listen, args.insecure, token.is_some())?;
    std::fs::create_dir_all(&args.data_dir)
        .with_context(|| format!("cannot create --data-dir {}", args.data_dir.display()))?;
    // Held until the process ends: a second server on the folder is refused.
    let _lock = lifecycle::lock_data_dir(&args.data_dir)?;
    let sets = match &args.sets_dir {
        Some(dir) => Some(
            SetFiles::under(dir, args.max_set_file_bytes, args.max_image_pixels)
                .with_context(|| format!("--sets-dir {}", dir.display()))?,
        ),
        None => None,
    };
    let mut store = store::Store::open(&args.data_dir)?;
    tracing::info!(data_dir = %args.data_dir.display(), schema = store.schema_version()?, "database open");
    let entry = lifecycle::robot_entry(&args.robot, &mut store)?;
    let name = entry.loaded.profile.name.clone();
    store.put_robot(&name, &robot::describe(&entry).encode_to_vec())?;
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    tracing::info!(robot = %name, adapter = %gpu.report, "loaded");
    let viewer = ViewerServer::start(&args.viewer, args.listen, args.insecure, token.is_some())?.map(Arc::new);
    if let Some(viewer) = &viewer {
        // Printed, like the gRPC address, for people and scripts to open.
        println!("viewer at {}", viewer.url());
    }
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let (stop, stopping) = tokio::sync::watch::channel(false);
    let limits = args.limits();
    let robots = Arc::new(Robots::one(entry));
    let sessions = Arc::new(Mutex::new(SessionTable::default()));
    let jobs = Arc::new(Jobs::new(args.gpu_jobs, args.cpu_jobs.unwrap_or(cores), stopping));
    let database = Arc::new(Database::new(store));
    let postures = Postures { robots: robots.clone(), sessions: sessions.clone() };
    let services = Services {
        calibration: CalibrationService {
            state: Arc::new(CalibrationServiceState {
                robots: robots.clone(),
                sessions,
                jobs: jobs.clone(),
                database: database.clone(),
                gpu: gpu.clone(),
                renderers: Mutex::new(RendererCache::new(args.max_renderer_bytes)),
                sets,
                frame_queue: Arc::new(Semaphore::new(args.max_queued_frames)),
                limits,
                viewer: viewer.clone(),
            }),
        },
        reachability: ReachabilityService {
            state: Arc::new(ReachabilityState {
                robots: robots.clone(),
                jobs: jobs.clone(),
                database: database.clone(),
                max_map_attempts: limits.max_map_attempts,
            }),
        },
        reach: ReachService {
            state: Arc::new(ReachState {
                postures: postures.clone(),
                jobs: jobs.clone(),
                deciders: Mutex::new(reach::Deciders::default()),
            }),
        },
        reaching: ReachingService {
            state: Arc::new(ReachingState { robots: robots.clone(), jobs: jobs.clone(), database: database.clone() }),
        },
        robot: RobotService { robots: robots.clone(), jobs: jobs.clone(), gpu },
        hand_pose: HandPoseService { postures: postures.clone(), jobs: jobs.clone() },
        servo: ServoService { postures, jobs: jobs.clone(), viewer: viewer.clone() },
    };
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start the runtime")?;
    let served = runtime.block_on(async {
        lifecycle::resume_sessions(&services.calibration.state).await?;
        serve(&args, tls, token, &services, &jobs, limits.max_message_bytes, stop).await
    });
    // Work still running on blocking threads (a frame on the GPU) is left behind: each save is
    // one transaction, so at most that frame is lost.
    runtime.shutdown_timeout(Duration::from_millis(500));
    // The learnt maps' observations since their last write (they are written every few s).
    reaching::store_changed(&services.reaching.state);
    tracing::info!("stopped");
    served
}

/// The services the server answers, each over the state it needs.
struct Services {
    calibration: CalibrationService,
    reachability: ReachabilityService,
    reach: ReachService,
    reaching: ReachingService,
    robot: RobotService,
    hand_pose: HandPoseService,
    servo: ServoService,
}

async fn serve(
    args: &ServeArgs,
    tls: Option<ServerTlsConfig>,
    token: Option<Arc<str>>,
    services: &Services,
    jobs: &Jobs,
    limit: usize,
    stop: tokio::sync::watch::Sender<bool>,
) -> Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<CalibrationServer<CalibrationService>>().await;
    health.set_serving::<ReachabilityServer<ReachabilityService>>().await;
    health.set_serving::<ReachServer<ReachService>>().await;
    health.set_serving::<ReachingServer<ReachingService>>().await;
    health.set_serving::<RobotServer<RobotService>>().await;
    health.set_serving::<HandPoseServer<HandPoseService>>().await;
    health.set_serving::<ServoServer<ServoService>>().await;
    let reflection = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(bodyschema_proto::v1::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    // v1 for grpcurl and current clients, v1alpha for older ones (grpcio-reflection).
    let reflection_v1 = reflection().build_v1().context("reflection")?;
    let reflection_v1alpha = reflection().build_v1alpha().context("reflection")?;
    let listen = args.listen;
    let listener = tokio::net::TcpListener::bind(listen).await.with_context(|| format!("cannot listen on {listen}"))?;
    let address = listener.local_addr()?;
    let mut server = Server::builder()
        .max_concurrent_streams(args.max_streams_per_connection)
        .http2_keepalive_interval(Some(Duration::from_secs(30)))
        .http2_keepalive_timeout(Some(Duration::from_secs(20)))
        .http2_max_header_list_size(64 << 10);
    if let Some(tls) = tls {
        server = server.tls_config(tls).context("TLS")?;
    }
    let router = server
        .layer(tonic::service::InterceptorLayer::new(auth::authenticate(token)))
        .add_service(health_service)
        .add_service(reflection_v1)
        .add_service(reflection_v1alpha)
        .add_service(CalibrationServer::new(services.calibration.clone()).max_decoding_message_size(limit))
        .add_service(ReachabilityServer::new(services.reachability.clone()).max_decoding_message_size(limit))
        .add_service(ReachServer::new(services.reach.clone()).max_decoding_message_size(limit))
        .add_service(ReachingServer::new(services.reaching.clone()).max_decoding_message_size(limit))
        .add_service(RobotServer::new(services.robot.clone()).max_decoding_message_size(limit))
        .add_service(HandPoseServer::new(services.hand_pose.clone()).max_decoding_message_size(limit))
        .add_service(ServoServer::new(services.servo.clone()).max_decoding_message_size(limit));
    // The one line scripts wait for: the address actually bound (port 0 picks one).
    println!("listening on {address}");
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    tracing::info!(%address, "serving");
    let incoming = connections::admitted(listener, args.connection_limits());
    tokio::spawn(async move {
        lifecycle::shutdown_signal().await;
        let _ = stop.send(true);
    });
    let mut signalled = jobs.shutdown.clone();
    let serving = router.serve_with_incoming_shutdown(incoming, async move {
        let _ = signalled.wait_for(|stop| *stop).await;
    });
    let mut signalled = jobs.shutdown.clone();
    let deadline = async move {
        let _ = signalled.wait_for(|stop| *stop).await;
        tokio::time::sleep(lifecycle::SHUTDOWN_GRACE).await;
    };
    tokio::select! {
        served = serving => served.context("the server failed")?,
        _ = deadline => tracing::warn!("calls still open {:?} after the signal: stopping without them", lifecycle::SHUTDOWN_GRACE),
    }
    Ok(())
}
