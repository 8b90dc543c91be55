//! The `Calibration` service: sessions of the particle filter, fed frame by frame.
//!
//! A frame goes through three steps, none on an async worker: its images are decoded on the
//! CPU pool (sizes checked before any pixel buffer is made); the session is taken (an async
//! lock, so other calls never wait on a worker for it); the filter step and the save run on
//! the GPU pool. Each step's permits travel with its blocking job, so a cancelled call still
//! holds its slot until its work ends. A session's last estimate is published apart from its
//! work: GetEstimate, ListSessions and HandPose never wait for a frame.

use std::pin::Pin;
use std::sync::{Arc, Mutex};

use bodyschema_calib::estimation::{
    CalibrationState, Calibrator, CalibratorRenderers, CalibratorSettings, PublishedKind,
};
use bodyschema_calib::vision::Image8;
use bodyschema_model::{ArmProfile, Camera, HandGeometry, JointOffsets, PartSet};
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::calibration_server::Calibration;
use bodyschema_renderer::Gpu;
use prost::Message;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use super::database::Database;
use super::filter_settings::settings;
use super::frame_in::{FrameIn, decode_frame};
use super::jobs::Jobs;
use super::limits::Limits;
use super::renderer_cache::{RendererCache, RendererKey, calibrator_renderer_bytes};
use super::robots::{RobotEntry, Robots};
use super::sessions::{Published, Session, SessionHandle, SessionTable, find_session};
use super::status::{clip, finite, internal, invalid, lock, shutting_down};
use super::store::{self, SessionProgress};
use crate::live_view::{CalibrationView, ViewedFrame, ViewerServer};
use crate::recording::{Recording, SetFormat};
use crate::set_files::SetFiles;

#[derive(Debug, Clone)]
pub(crate) struct CalibrationService {
    pub(crate) state: Arc<CalibrationServiceState>,
}

/// What the calibration sessions need: the robots, the sessions and the database they share
/// with the other services, the renderers and the recorded sets they alone use.
#[derive(Debug)]
pub(crate) struct CalibrationServiceState {
    pub(crate) robots: Arc<Robots>,
    pub(crate) sessions: Arc<Mutex<SessionTable>>,
    pub(crate) jobs: Arc<Jobs>,
    pub(crate) database: Arc<Database>,
    /// The one GPU device every session renders on.
    pub(crate) gpu: Arc<Gpu>,
    /// One set of renderers per robot, arm, camera list and window, shared by the sessions
    /// that have them (each frame takes them in turn).
    pub(crate) renderers: Mutex<RendererCache>,
    /// Where Replay may read recorded sets; `None`: Replay is off.
    pub(crate) sets: Option<SetFiles>,
    /// Frames held by the server (read from a client or a set, waiting or in work).
    pub(crate) frame_queue: Arc<Semaphore>,
    pub(crate) limits: Limits,
    /// `--viewer`: where every session shows what it does; `None`: off.
    pub(crate) viewer: Option<Arc<ViewerServer>>,
}

/// Every frame goes through the filter, used or skipped.
fn frames_seen(session: &Session) -> u64 {
    let filter = session.calibrator.filter();
    (filter.frames_used() + filter.frames_skipped()) as u64
}

/// The estimate the session publishes now as the wire carries it, and its offsets.
fn published(id: &str, session: &Session) -> Published {
    let calibrator = &session.calibrator;
    let now = calibrator.published();
    let names = calibrator.offsets().names();
    let joint_offsets = |offsets: &[f64], std: &[f64]| -> Vec<pb::JointOffset> {
        names
            .iter()
            .zip(offsets.iter().zip(std))
            .map(|(joint, (o, s))| pb::JointOffset {
                joint: joint.clone(),
                offset_deg: o.to_degrees(),
                std_deg: s.to_degrees(),
            })
            .collect()
    };
    let kind = match now.kind {
        PublishedKind::Filter => pb::EstimateKind::Filter,
        PublishedKind::Online => pb::EstimateKind::Refined,
    };
    let message = pb::CalibrationEstimate {
        session_id: id.to_owned(),
        timestamp_s: session.last_timestamp_s,
        frames: frames_seen(session),
        frames_used: calibrator.filter().frames_used() as u64,
        last_frame_used: session.last_frame_used,
        offsets: joint_offsets(&now.offsets, &now.std),
        confidence: now.confidence,
        chamfer_px: now.chamfer_px,
        kind: kind as i32,
        filter_offsets: now.filter.as_ref().map(|f| joint_offsets(&f.offsets, &f.std)).unwrap_or_default(),
        refine_generations: now.refine_generations as u64,
        state: match now.verdict.state {
            CalibrationState::Converged => pb::CalibrationState::Converged,
            CalibrationState::NotConverged => pb::CalibrationState::NotConverged,
        } as i32,
        reason: now.verdict.reason.clone().unwrap_or_default(),
        candidate_offsets: joint_offsets(&now.candidate, &now.std),
        validation_frames: now.verdict.frames as u64,
        validation_gain_px: now.verdict.gain_px,
        std_source: now.std_source.name().to_owned(),
        validation_noise_px: now.verdict.noise_px,
    };
    Published { estimate: message, offsets: now.offsets }
}

/// The session's cameras, by the names it was made with.
fn session_cameras(robot: &RobotEntry, names: &[String]) -> Result<Vec<Camera>, Status> {
    names.iter().map(|n| robot.loaded.profile.camera(n).cloned().map_err(internal)).collect()
}

/// Goes back to the filter as last stored (or the prior) after a frame that could not be saved.
fn roll_back(session: &mut Session, before: (bool, f64)) {
    let restored = match &session.stored_snapshot {
        Some(snapshot) => session.calibrator.restore(snapshot),
        None => session.calibrator.reset(),
    };
    if let Err(e) = restored {
        tracing::error!("a session could not go back to its stored state: {e}");
    }
    (session.last_frame_used, session.last_timestamp_s) = before;
}

/// The filter step and the save of one decoded frame; on any failure the session goes back
/// to where it was.
fn step(
    state: &CalibrationServiceState,
    handle: &SessionHandle,
    session: &mut Session,
    (q, images): (Vec<f64>, Vec<Image8>),
    timestamp: f64,
) -> Result<pb::CalibrationEstimate, Status> {
    let frame = session.calibrator.frame_edges(&images).map_err(|e| invalid("frame.images", e))?;
    let before = (session.last_frame_used, session.last_timestamp_s);
    let viewed_edges = session.view.is_some().then(|| frame.edges.clone());
    let outcome = match session.calibrator.observe(q.clone(), frame) {
        Ok(outcome) => outcome,
        Err(e) => {
            roll_back(session, before);
            return Err(internal(e));
        }
    };
    let index = frames_seen(session).saturating_sub(1);
    if let (Some(view), Some(edges)) = (session.view.as_mut(), &viewed_edges) {
        let viewed = ViewedFrame { index, time_s: timestamp, images: &images, edges, measured: &q, outcome: &outcome };
        // The view is for people: a frame it cannot draw is still calibrated.
        if let Err(e) = view.frame(viewed, &session.calibrator) {
            tracing::warn!(session = %handle.info.session_id, "the viewer could not draw a frame: {e:#}");
        }
    }
    (session.last_frame_used, session.last_timestamp_s) = (outcome.used, timestamp);
    let now = published(&handle.info.session_id, session);
    let estimate = (!now.estimate.offsets.is_empty()).then_some(&now.estimate);
    match record(state, &handle.info, session, estimate) {
        Ok(snapshot) => {
            session.stored_snapshot = Some(snapshot);
            let message = now.estimate.clone();
            *lock(&handle.published)? = now;
            Ok(message)
        }
        Err(status) => {
            roll_back(session, before);
            Err(status)
        }
    }
}

/// One frame of a stream: checked and decoded, then scored on the GPU in turn. `queued` is the
/// frame's place in the server's queue, held until its work ends.
async fn observe(
    state: &Arc<CalibrationServiceState>,
    frame: FrameIn,
    queued: OwnedSemaphorePermit,
) -> Result<pb::CalibrationEstimate, Status> {
    let session_id = match &frame {
        FrameIn::Wire(request) => request.session_id.as_str(),
        FrameIn::Recorded { session_id, .. } => session_id.as_str(),
    };
    let handle = find_session(&state.sessions, session_id, "session_id")?;
    let in_session = handle.queue.clone().try_acquire_owned().map_err(|_| {
        Status::resource_exhausted(format!(
            "session_id: the session has {} frames waiting already (the server's --max-session-queue)",
            state.limits.max_session_queue
        ))
    })?;
    let timestamp = match &frame {
        FrameIn::Wire(request) => request.frame.as_ref().ok_or_else(|| invalid("frame", "missing"))?.timestamp_s,
        FrameIn::Recorded { timestamp_s, .. } => *timestamp_s,
    };
    let timestamp = finite("frame.timestamp_s", timestamp)?;
    let robot = state.robots.get(&handle.info.robot, "robot")?;
    let cameras = session_cameras(&robot, &handle.info.cameras)?;
    let max_pixels = state.limits.max_image_pixels;
    let decoded =
        state.jobs.on_cpu("decoding the frame", move || decode_frame(&robot, &cameras, frame, max_pixels)).await?;
    let mut session = handle.work.clone().lock_owned().await;
    let worker = state.clone();
    state
        .jobs
        .on_gpu("the frame", move || {
            let _held = (queued, in_session);
            step(&worker, &handle, &mut session, decoded, timestamp)
        })
        .await
}

/// A session from its creation request, with the request as it is stored (robot, joints,
/// cameras and filter settings resolved, so a restart rebuilds the same session), going on
/// from `progress` when it is resumed.
pub(crate) async fn open_session(
    state: &Arc<CalibrationServiceState>,
    request: &pb::CreateSessionRequest,
    id: String,
    progress: Option<SessionProgress>,
) -> Result<(SessionHandle, pb::CreateSessionRequest), Status> {
    let entry = state.robots.get(&request.robot, "robot")?;
    let (robot, profile) = (&entry.loaded.robot, &entry.loaded.profile);
    let arm = profile.arm(&request.arm).map_err(|e| Status::not_found(format!("arm: {e}")))?;
    let arm_joints: Vec<String> = if request.joints.is_empty() { arm.joints.clone() } else { request.joints.clone() };
    let mut offsets = JointOffsets::new(robot, &arm_joints).map_err(|e| invalid("joints", e))?;
    let cameras: Vec<Camera> = if request.cameras.is_empty() {
        profile.cameras.clone()
    } else {
        let mut found = Vec::with_capacity(request.cameras.len());
        for (k, name) in request.cameras.iter().enumerate() {
            if request.cameras[..k].contains(name) {
                return Err(invalid(&format!("cameras[{k}]"), format!("'{}' is named twice", clip(name))));
            }
            found.push(profile.camera(name).cloned().map_err(|e| Status::not_found(format!("cameras[{k}]: {e}")))?);
        }
        found
    };
    if cameras.is_empty() {
        return Err(invalid("cameras", "the robot profile has no cameras"));
    }
    let (filter, settings) = settings(request.filter.as_ref(), &state.limits, cameras.len())?;
    let settings = settings.with_scoring_budget(profile.scoring_triangles(), profile.filter_triangles);
    let (mut prior_scale, mut filter_scale) = (vec![1.0; offsets.len()], vec![1.0; offsets.len()]);
    if request.calibrate_head {
        let head = entry
            .loaded
            .with_head(&arm_joints, settings.filter.max_offset_deg)
            .map_err(|e| Status::failed_precondition(format!("calibrate_head: {e:#}")))?;
        (offsets, prior_scale, filter_scale) = (head.offsets, head.scale, head.filter_scale);
    }
    let joints = offsets.names().to_vec();
    let stored = pb::CreateSessionRequest {
        robot: profile.name.clone(),
        joints: arm_joints,
        cameras: cameras.iter().map(|c| c.name.clone()).collect(),
        filter: Some(filter),
        arm: arm.name.clone(),
        calibrate_head: request.calibrate_head,
    };
    let key: RendererKey = (profile.name.clone(), arm.name.clone(), stored.cameras.clone(), settings.window);
    let (worker, render_from, budget) = (entry.clone(), arm.render_from.clone(), profile.scoring_triangles());
    let parts = state
        .jobs
        .on_cpu("preparing the session's meshes", move || {
            let parts = PartSet::below(&worker.loaded.robot, &cameras, &render_from).map_err(internal)?;
            Ok((parts.within_triangle_budget(budget), cameras))
        })
        .await?;
    let (worker, session_offsets, view_id) = (state.clone(), offsets.clone(), (id.clone(), arm.clone(), entry.clone()));
    let session = state
        .jobs
        .on_gpu("creating the session", move || {
            let (parts, cameras) = parts;
            let renderers = shared_renderers(&worker, key, &parts, &cameras, &settings)?;
            let view = match &worker.viewer {
                Some(viewer) => Some(session_view(viewer, &worker, &view_id, &parts, &cameras, &session_offsets)?),
                None => None,
            };
            let calibrator =
                Calibrator::with_renderers(worker.gpu.clone(), renderers, parts, cameras, session_offsets, settings)
                    .and_then(|c| c.with_prior_scale(prior_scale, filter_scale))
                    .map_err(internal)?;
            Ok(Session { view, ..resumed(calibrator, progress)? })
        })
        .await?;
    let info = pb::Session {
        session_id: id,
        robot: profile.name.clone(),
        joints,
        cameras: stored.cameras.clone(),
        filter: Some(filter),
        arm: arm.name.clone(),
    };
    let now = published(&info.session_id, &session);
    let handle = SessionHandle {
        info,
        joints: offsets,
        published: Mutex::new(now),
        work: Arc::new(tokio::sync::Mutex::new(session)),
        queue: Arc::new(Semaphore::new(state.limits.max_session_queue)),
    };
    Ok((handle, stored))
}

/// A new session's work state, going on from `progress` when it is resumed.
fn resumed(mut calibrator: Calibrator, progress: Option<SessionProgress>) -> Result<Session, Status> {
    let Some(progress) = progress else {
        return Ok(Session {
            calibrator,
            last_frame_used: false,
            last_timestamp_s: 0.0,
            stored_snapshot: None,
            view: None,
        });
    };
    if let Some(snapshot) = &progress.filter_snapshot {
        calibrator.restore(snapshot).map_err(|e| invalid("filter_snapshot", e))?;
    }
    Ok(Session {
        calibrator,
        last_frame_used: progress.last_frame_used,
        last_timestamp_s: finite("last_timestamp_s", progress.last_timestamp_s)?,
        stored_snapshot: progress.filter_snapshot,
        view: None,
    })
}

/// The viewer's view of session `id` on `arm`.
fn session_view(
    viewer: &ViewerServer,
    state: &CalibrationServiceState,
    (id, arm, robot): &(String, ArmProfile, Arc<RobotEntry>),
    parts: &PartSet,
    cameras: &[Camera],
    offsets: &JointOffsets,
) -> Result<CalibrationView, Status> {
    let geometry = HandGeometry::new(&robot.loaded.robot, cameras, &arm.hand, &arm.fingertips).map_err(internal)?;
    viewer.calibration(id, state.gpu.clone(), parts, cameras, geometry, offsets.clone()).map_err(internal)
}

/// The renderers for `key`, shared when there are some, else made within the renderer budget.
fn shared_renderers(
    state: &CalibrationServiceState,
    key: RendererKey,
    parts: &PartSet,
    cameras: &[Camera],
    settings: &CalibratorSettings,
) -> Result<CalibratorRenderers, Status> {
    // Held while renderers are made, so that two new ones cannot both take the last room.
    let mut cache = lock(&state.renderers)?;
    if let Some(renderers) = cache.get(&key) {
        return Ok(renderers);
    }
    let bytes = calibrator_renderer_bytes(cameras, settings);
    cache.reserve(bytes)?;
    let renderers = Calibrator::renderers_for(state.gpu.clone(), parts, cameras, settings).map_err(internal)?;
    let renderers = cache.insert(key, renderers, bytes);
    tracing::info!(bytes = cache.bytes(), "renderers held");
    Ok(renderers)
}

/// Saves the session's calibrator state and counters, and `published` when it is an
/// estimate; returns the snapshot as stored.
fn record(
    state: &CalibrationServiceState,
    info: &pb::Session,
    session: &Session,
    published: Option<&pb::CalibrationEstimate>,
) -> Result<String, Status> {
    let progress = SessionProgress {
        // The whole calibrator: the filter, the online refinement and the frames they score.
        filter_snapshot: Some(session.calibrator.to_json().map_err(internal)?),
        last_frame_used: session.last_frame_used,
        last_timestamp_s: session.last_timestamp_s,
    };
    let bytes = published.map(|e| e.encode_to_vec());
    let published = published.zip(bytes.as_deref()).map(|(e, estimate)| store::Published {
        frames: e.frames,
        frames_used: e.frames_used,
        estimate,
    });
    state.database.lock()?.record_frame(&info.session_id, &info.robot, &progress, published).map_err(|e| {
        tracing::error!(session = %info.session_id, "cannot store the frame's estimate: {e:#}");
        Status::internal("cannot store the frame's estimate (see the server's log); the session is as it was")
    })?;
    Ok(progress.filter_snapshot.unwrap_or_default())
}

/// A status for a recorded set that cannot be read: the access problem when it is one (the
/// path relative to --sets-dir and what is wrong), else a general one; the details go to the log.
fn set_status(field: &str, error: &anyhow::Error) -> Status {
    tracing::warn!("{field}: {error:#}");
    match error.chain().find_map(|c| c.downcast_ref::<crate::set_files::SetFileError>()) {
        Some(access) if access.is_missing() => Status::not_found(format!("{field}: {access}")),
        Some(access) => invalid(field, access),
        None => invalid(field, "not a recorded set the server can read (its log says why)"),
    }
}

/// Frame `k` of a recorded set for session `session_id`: its encoder ports and its images,
/// decoded as they are read.
fn replay_frame(recording: &Recording, k: usize, session_id: String) -> Result<FrameIn, Status> {
    let record = &recording.frames[k];
    let ports = record
        .encoders
        .iter()
        .map(|(port, values)| pb::PortReading { port: port.clone(), values_deg: values.clone() })
        .collect();
    let mut images = Vec::with_capacity(recording.manifest.cameras.len());
    for camera in &recording.manifest.cameras {
        let image = recording.image(record, camera).map_err(|e| {
            let status = set_status(&format!("path (frame {})", record.index), &e);
            Status::data_loss(status.message())
        })?;
        images.push((camera.name.clone(), image));
    }
    Ok(FrameIn::Recorded {
        session_id,
        timestamp_s: record.timestamp,
        encoders: pb::Encoders { ports, joints_deg: Default::default() },
        images,
    })
}

/// Where a stream's frames come from.
enum FrameSource {
    /// A client's `Stream` call.
    Client(Streaming<pb::StreamRequest>),
    /// A recorded set on the server's disk, frame `next` on.
    Set { recording: Arc<Recording>, session_id: String, next: usize },
}

impl FrameSource {
    /// The next request: its place in the server's frame queue is taken first, so a client
    /// is read from only when the server can hold its frame.
    async fn next(
        &mut self,
        state: &Arc<CalibrationServiceState>,
    ) -> Option<Result<(OwnedSemaphorePermit, FrameIn), Status>> {
        let permit = match state.frame_queue.clone().acquire_owned().await {
            Ok(permit) => permit,
            Err(_) => return Some(Err(shutting_down())),
        };
        let request = match self {
            FrameSource::Client(requests) => requests.next().await?.map(FrameIn::Wire),
            FrameSource::Set { recording, session_id, next } => {
                let k = *next;
                if k >= recording.frames.len() {
                    return None;
                }
                *next += 1;
                let (recording, session_id) = (recording.clone(), session_id.clone());
                state.jobs.on_cpu("reading the set", move || replay_frame(&recording, k, session_id)).await
            }
        };
        Some(request.map(|r| (permit, r)))
    }
}

type EstimateStream = Pin<Box<dyn Stream<Item = Result<pb::CalibrationEstimate, Status>> + Send>>;

/// One estimate per request, in order, until the requests end or one fails: gRPC has one
/// status per call, so an error ends the call (the session stays as it was). When the server
/// shuts down, a stream waiting for its next request ends with UNAVAILABLE.
fn answer_each(state: Arc<CalibrationServiceState>, mut source: FrameSource) -> EstimateStream {
    let (sender, receiver) = tokio::sync::mpsc::channel(1);
    tokio::spawn(async move {
        let mut shutdown = state.jobs.shutdown.clone();
        loop {
            let next = tokio::select! {
                biased;
                _ = shutdown.wait_for(|stop| *stop) => Some(Err(shutting_down())),
                _ = sender.closed() => return,
                next = source.next(&state) => next,
            };
            let Some(next) = next else { return };
            let answer = match next {
                Ok((permit, request)) => tokio::select! {
                    _ = sender.closed() => return,
                    answer = observe(&state, request, permit) => answer,
                },
                Err(status) => Err(status),
            };
            let failed = answer.is_err();
            if sender.send(answer).await.is_err() || failed {
                return;
            }
        }
    });
    Box::pin(tokio_stream::wrappers::ReceiverStream::new(receiver))
}

#[tonic::async_trait]
impl Calibration for CalibrationService {
    async fn create_session(
        &self,
        request: Request<pb::CreateSessionRequest>,
    ) -> Result<Response<pb::Session>, Status> {
        let state = self.state.clone();
        let slot = super::sessions::reserve(&state.sessions, state.limits.max_sessions)?;
        let id = format!("{:016x}", rand::random::<u64>());
        let (handle, stored) = open_session(&state, &request.into_inner(), id.clone(), None).await?;
        let message = handle.info.clone();
        let (row, robot) = (id.clone(), message.robot.clone());
        state.database.run(move |store| store.put_session(&row, &robot, &stored.encode_to_vec())).await?;
        tracing::info!(session = %id, robot = %message.robot, joints = message.joints.len(), "session created");
        slot.fill(id, Arc::new(handle))?;
        Ok(Response::new(message))
    }

    type StreamStream = EstimateStream;

    async fn stream(
        &self,
        request: Request<Streaming<pb::StreamRequest>>,
    ) -> Result<Response<Self::StreamStream>, Status> {
        Ok(Response::new(answer_each(self.state.clone(), FrameSource::Client(request.into_inner()))))
    }

    type ReplayStream = EstimateStream;

    async fn replay(&self, request: Request<pb::ReplayRequest>) -> Result<Response<Self::ReplayStream>, Status> {
        let request = request.into_inner();
        let sets = self.state.sets.clone().ok_or_else(|| {
            Status::failed_precondition("path: Replay is off: the server was started without --sets-dir")
        })?;
        let handle = find_session(&self.state.sessions, &request.session_id, "session_id")?;
        let robot = self.state.robots.get(&handle.info.robot, "robot")?;
        let format = match request.format.as_str() {
            "" | "auto" => SetFormat::Auto,
            "bodyschema" => SetFormat::Bodyschema,
            "yarp" => SetFormat::Yarp,
            other => return Err(invalid("format", format!("'{}' is not auto, bodyschema or yarp", clip(other)))),
        };
        let dir = sets.resolve(&request.path).map_err(|e| invalid("path", e))?;
        let layout = match request.layout.as_str() {
            "" => None,
            name => Some(sets.resolve(name).map_err(|e| invalid("layout", e))?),
        };
        let (profile, arm) = (robot.loaded.profile.clone(), handle.info.arm.clone());
        let recording = self
            .state
            .jobs
            .on_cpu("reading the set", move || {
                if let Some(layout) = &layout {
                    sets.open(layout, 64 << 10).map_err(|e| {
                        if e.is_missing() { Status::not_found(format!("layout: {e}")) } else { invalid("layout", e) }
                    })?;
                }
                Recording::open_as(&dir, format, layout.as_deref(), &profile, &arm, &sets)
                    .map_err(|e| set_status("path", &e))
            })
            .await?;
        let source =
            FrameSource::Set { recording: Arc::new(recording), session_id: request.session_id.clone(), next: 0 };
        Ok(Response::new(answer_each(self.state.clone(), source)))
    }

    async fn get_estimate(
        &self,
        request: Request<pb::SessionRef>,
    ) -> Result<Response<pb::CalibrationEstimate>, Status> {
        let handle = find_session(&self.state.sessions, &request.get_ref().session_id, "session_id")?;
        let estimate = lock(&handle.published)?.estimate.clone();
        Ok(Response::new(estimate))
    }

    async fn reset(&self, request: Request<pb::SessionRef>) -> Result<Response<pb::Session>, Status> {
        let handle = find_session(&self.state.sessions, &request.get_ref().session_id, "session_id")?;
        let mut session = handle.work.clone().lock_owned().await;
        let (worker, held) = (self.state.clone(), handle.clone());
        self.state
            .jobs
            .on_cpu("resetting the session", move || {
                session.calibrator.reset().map_err(internal)?;
                session.last_frame_used = false;
                session.stored_snapshot = Some(record(&worker, &held.info, &session, None)?);
                *lock(&held.published)? = published(&held.info.session_id, &session);
                Ok(())
            })
            .await?;
        Ok(Response::new(handle.info.clone()))
    }

    async fn delete_session(
        &self,
        request: Request<pb::SessionRef>,
    ) -> Result<Response<pb::DeleteSessionResponse>, Status> {
        let id = request.into_inner().session_id;
        lock(&self.state.sessions)?
            .remove(&id)
            .ok_or_else(|| Status::not_found(format!("session_id: no session '{}'", clip(&id))))?;
        let row = id.clone();
        self.state.database.run(move |store| store.delete_session(&row)).await?;
        let state = self.state.clone();
        self.state
            .jobs
            .on_cpu("freeing renderers", move || {
                lock(&state.renderers)?.release_unused();
                Ok(())
            })
            .await?;
        tracing::info!(session = %id, "session deleted");
        Ok(Response::new(pb::DeleteSessionResponse {}))
    }

    async fn list_sessions(
        &self,
        _: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let mut listed: Vec<pb::Session> = lock(&self.state.sessions)?.all().iter().map(|s| s.info.clone()).collect();
        listed.sort_by(|a, b| a.session_id.cmp(&b.session_id));
        Ok(Response::new(pb::ListSessionsResponse { sessions: listed }))
    }

    async fn history(&self, request: Request<pb::HistoryRequest>) -> Result<Response<pb::HistoryResponse>, Status> {
        let request = request.into_inner();
        let robot = self.state.robots.get(&request.robot, "robot")?;
        let from = finite("from_s", request.from_s.unwrap_or(0.0))?;
        let to = finite("to_s", request.to_s.unwrap_or(f64::MAX))?;
        let max = self.state.limits.max_history;
        let limit = request.limit.map_or(max, |l| l as usize);
        if limit > max {
            return Err(invalid("limit", format!("{limit} entries: at most {max} per call (--max-history-page)")));
        }
        let name = robot.loaded.profile.name.clone();
        let rows = self.state.database.run(move |store| store.history(&name, from, to, limit)).await?;
        let entries = rows
            .into_iter()
            .map(|(published_s, bytes)| {
                let estimate = pb::CalibrationEstimate::decode(bytes.as_slice())
                    .map_err(|e| Status::data_loss(format!("a stored estimate does not decode: {e}")))?;
                Ok(pb::HistoryEntry { published_s, estimate: Some(estimate) })
            })
            .collect::<Result<_, Status>>()?;
        Ok(Response::new(pb::HistoryResponse { entries }))
    }
}
