//! The `Calibration` service: sessions of the particle filter, fed frame by frame.

use std::pin::Pin;
use std::sync::{Arc, Mutex};

use bodyschema_calib::estimation::FilterConfig;
use bodyschema_calib::vision::EdgeOptions;
use bodyschema_model::{JointOffsets, PartSet};
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::calibration_server::Calibration;
use prost::Message;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use super::convert::{finite, image, invalid, positions};
use super::state::{ServerState, Session, lock};
use super::store::{Published, SessionProgress};
use crate::recording::{FrameRecord, Recording, SetFormat};
use bodyschema_calib::estimation::{Calibrator, CalibratorSettings};

#[derive(Debug, Clone)]
pub(crate) struct CalibrationService {
    pub(crate) state: Arc<ServerState>,
}

fn internal(e: impl std::fmt::Display) -> Status {
    Status::internal(e.to_string())
}

/// The filter settings with every default filled in, checked against the server's limits.
fn settings(
    given: Option<&pb::FilterParameters>,
    max_particles: usize,
) -> Result<(pb::FilterParameters, CalibratorSettings), Status> {
    let given = given.cloned().unwrap_or_default();
    let defaults = FilterConfig::default();
    let base = CalibratorSettings::default();
    let filled = pb::FilterParameters {
        particles: Some(given.particles.unwrap_or(defaults.particles as u32)),
        seed: Some(given.seed.unwrap_or(1)),
        lambda: Some(given.lambda.unwrap_or(defaults.lambda)),
        window: Some(given.window.unwrap_or(base.window as u32)),
        window_spacing: Some(given.window_spacing.unwrap_or(base.window_spacing as u32)),
        truncate_px: Some(given.truncate_px.unwrap_or(base.truncate_px)),
        prior_std_deg: Some(given.prior_std_deg.unwrap_or(defaults.initial_spread_deg)),
        canny_low: Some(given.canny_low.unwrap_or(base.edges.canny_low)),
        canny_high: Some(given.canny_high.unwrap_or(base.edges.canny_high)),
    };
    let particles = filled.particles.unwrap_or_default() as usize;
    if !(2..=max_particles).contains(&particles) {
        return Err(invalid(
            "filter.particles",
            format!("{particles} is not in 2..={max_particles} (the server's --max-particles)"),
        ));
    }
    let positive = |field: &str, v: Option<f64>| -> Result<f64, Status> {
        let v = finite(field, v.unwrap_or_default())?;
        if v > 0.0 { Ok(v) } else { Err(invalid(field, format!("{v} is not positive"))) }
    };
    let window = filled.window.unwrap_or_default() as usize;
    if !(1..=16).contains(&window) {
        return Err(invalid("filter.window", format!("{window} is not in 1..=16")));
    }
    let window_spacing = filled.window_spacing.unwrap_or_default() as usize;
    if window_spacing == 0 {
        return Err(invalid("filter.window_spacing", "must be at least 1"));
    }
    let edges = EdgeOptions {
        canny_low: filled.canny_low.unwrap_or_default(),
        canny_high: filled.canny_high.unwrap_or_default(),
        ..base.edges
    }
    .checked()
    .map_err(|e| invalid("filter.canny_low", e.to_string()))?;
    let settings = CalibratorSettings {
        // One cycle per frame, as `bodyschema calibrate` runs by default: the same frames and
        // seed give the same estimate here and there.
        filter: FilterConfig {
            particles,
            seed: filled.seed.unwrap_or_default(),
            lambda: positive("filter.lambda", filled.lambda)?,
            initial_spread_deg: positive("filter.prior_std_deg", filled.prior_std_deg)?,
            cycles: 1,
            ..defaults
        },
        window,
        window_spacing,
        truncate_px: positive("filter.truncate_px", filled.truncate_px)?,
        // The same coarse-to-fine distance cap as `bodyschema calibrate`'s.
        truncate_start_px: base.truncate_start_px,
        coarse_frames: base.coarse_frames,
        edges,
        // The same online refinement as `bodyschema calibrate`'s, over the same kept frames.
        keep_every: 1,
        keep_at_most: base.keep_at_most,
        filter_downscale: base.filter_downscale,
        online: base.online,
    };
    Ok((filled, settings))
}

fn session_message(session: &Session) -> pb::Session {
    pb::Session {
        session_id: session.id.clone(),
        robot: session.robot.clone(),
        joints: session.calibrator.offsets().names().to_vec(),
        cameras: session.cameras.clone(),
        filter: Some(session.filter),
        arm: session.arm.clone(),
    }
}

/// Every frame goes through the filter, used or skipped.
fn frames_seen(session: &Session) -> u64 {
    let filter = session.calibrator.filter();
    (filter.frames_used() + filter.frames_skipped()) as u64
}

/// The session's published estimate: the online refinement's once it has run, the
/// filter's before; the filter's also as `filter_offsets`.
fn estimate_message(session: &Session) -> pb::CalibrationEstimate {
    let calibrator = &session.calibrator;
    let filter = calibrator.estimate();
    let online = calibrator.online_estimate();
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
    let filter_offsets = filter.map(|e| joint_offsets(&e.offsets, &e.std)).unwrap_or_default();
    let (kind, offsets, chamfer_px) = match (online, filter) {
        (Some(o), _) => (pb::EstimateKind::Refined, joint_offsets(&o.offsets, &o.spread), o.chamfer_px),
        (None, Some(f)) => (pb::EstimateKind::Filter, filter_offsets.clone(), f.chamfer_px),
        (None, None) => (pb::EstimateKind::Filter, Vec::new(), 0.0),
    };
    pb::CalibrationEstimate {
        session_id: session.id.clone(),
        timestamp_s: session.last_timestamp_s,
        frames: frames_seen(session),
        frames_used: calibrator.filter().frames_used() as u64,
        last_frame_used: session.last_frame_used,
        offsets,
        confidence: filter.map_or(0.0, |e| e.confidence),
        chamfer_px,
        kind: kind as i32,
        filter_offsets,
        refine_generations: online.map_or(0, |o| o.generations as u64),
    }
}

impl CalibrationService {
    /// One frame of a stream: checked and decoded, then scored on the GPU in turn.
    async fn observe(state: Arc<ServerState>, request: pb::StreamRequest) -> Result<pb::CalibrationEstimate, Status> {
        let session = state.session(&request.session_id, "session_id")?;
        let frame = request.frame.ok_or_else(|| invalid("frame", "missing"))?;
        let timestamp = finite("frame.timestamp_s", frame.timestamp_s)?;
        let _turn = state.gpu_jobs.acquire().await.map_err(|_| Status::unavailable("the server is shutting down"))?;
        let worker = state.clone();
        tokio::task::spawn_blocking(move || {
            let mut session = lock(&session)?;
            let robot = worker.robot(&session.robot, "robot")?;
            let q = positions(&robot.loaded, frame.encoders.as_ref(), "frame.encoders")?;
            for (k, given) in frame.images.iter().enumerate() {
                if !session.cameras.contains(&given.camera) {
                    return Err(invalid(
                        &format!("frame.images[{k}].camera"),
                        format!("'{}' is not a camera of this session ({})", given.camera, session.cameras.join(", ")),
                    ));
                }
            }
            let mut images = Vec::with_capacity(session.cameras.len());
            for camera in session.calibrator.cameras() {
                let (k, given) = frame
                    .images
                    .iter()
                    .enumerate()
                    .find(|(_, i)| i.camera == camera.name)
                    .ok_or_else(|| invalid("frame.images", format!("no image for camera '{}'", camera.name)))?;
                images.push(image(
                    given.image.as_ref(),
                    camera,
                    worker.limits.max_image_pixels,
                    &format!("frame.images[{k}].image"),
                )?);
            }
            let frame = session.calibrator.frame_edges(&images).map_err(|e| invalid("frame.images", e))?;
            let outcome = session.calibrator.observe(q, frame).map_err(internal)?;
            session.last_frame_used = outcome.used;
            session.last_timestamp_s = timestamp;
            let estimate = estimate_message(&session);
            record(&worker, &session, (!estimate.offsets.is_empty()).then_some(&estimate))?;
            Ok(estimate)
        })
        .await
        .map_err(|e| Status::internal(format!("the frame's worker failed: {e}")))?
    }
}

/// A session from its creation request, with the request as it is stored (robot, joints,
/// cameras and filter settings resolved, so a restart rebuilds the same session).
pub(crate) async fn open_session(
    state: &Arc<ServerState>,
    request: &pb::CreateSessionRequest,
    id: String,
) -> Result<(Session, pb::CreateSessionRequest), Status> {
    let entry = state.robot(&request.robot, "robot")?;
    let (robot, profile) = (&entry.loaded.robot, &entry.loaded.profile);
    let arm = profile.arm(&request.arm).map_err(|e| Status::not_found(format!("arm: {e}")))?;
    let joints: Vec<String> = if request.joints.is_empty() { arm.joints.clone() } else { request.joints.clone() };
    let offsets = JointOffsets::new(robot, &joints).map_err(|e| invalid("joints", e))?;
    let cameras = if request.cameras.is_empty() {
        profile.cameras.clone()
    } else {
        request
            .cameras
            .iter()
            .enumerate()
            .map(|(k, name)| profile.camera(name).cloned().map_err(|e| Status::not_found(format!("cameras[{k}]: {e}"))))
            .collect::<Result<_, _>>()?
    };
    if cameras.is_empty() {
        return Err(invalid("cameras", "the robot profile has no cameras"));
    }
    let (filter, settings) = settings(request.filter.as_ref(), state.limits.max_particles)?;
    let parts = PartSet::below(robot, &cameras, &arm.render_from)
        .map_err(internal)?
        .within_triangle_budget(profile.scoring_triangles());
    let stored = pb::CreateSessionRequest {
        robot: profile.name.clone(),
        joints: joints.clone(),
        cameras: cameras.iter().map(|c| c.name.clone()).collect(),
        filter: Some(filter),
        arm: arm.name.clone(),
    };
    let _turn = state.gpu_jobs.acquire().await.map_err(|_| Status::unavailable("the server is shutting down"))?;
    let worker = state.clone();
    let key = (profile.name.clone(), arm.name.clone(), stored.cameras.clone(), settings.window);
    let calibrator = tokio::task::spawn_blocking(move || -> Result<Calibrator, Status> {
        let shared = lock(&worker.renderers)?.get(&key).cloned();
        let renderer = match shared {
            Some(renderer) => renderer,
            None => {
                let renderer =
                    Calibrator::renderers_for(worker.gpu.clone(), &parts, &cameras, &settings).map_err(internal)?;
                lock(&worker.renderers)?.entry(key).or_insert(renderer).clone()
            }
        };
        Calibrator::with_renderers(worker.gpu.clone(), renderer, parts, cameras, offsets, settings).map_err(internal)
    })
    .await
    .map_err(|e| Status::internal(format!("creating the session failed: {e}")))??;
    let session = Session {
        id,
        robot: profile.name.clone(),
        arm: stored.arm.clone(),
        cameras: stored.cameras.clone(),
        filter,
        calibrator,
        last_frame_used: false,
        last_timestamp_s: 0.0,
    };
    Ok((session, stored))
}

/// Saves the session's filter state and counters, and `published` when it is an estimate.
fn record(state: &ServerState, session: &Session, published: Option<&pb::CalibrationEstimate>) -> Result<(), Status> {
    let progress = SessionProgress {
        // The whole calibrator: the filter, the online refinement and the frames they score.
        filter_snapshot: Some(session.calibrator.to_json().map_err(internal)?),
        last_frame_used: session.last_frame_used,
        last_timestamp_s: session.last_timestamp_s,
    };
    let bytes = published.map(|e| e.encode_to_vec());
    let published = published.zip(bytes.as_deref()).map(|(e, estimate)| Published {
        frames: e.frames,
        frames_used: e.frames_used,
        estimate,
    });
    lock(&state.store)?
        .record_frame(&session.id, &session.robot, &progress, published)
        .map_err(|e| Status::internal(format!("cannot store the frame's estimate: {e:#}")))
}

/// A recorded frame as a client would stream it (raw images, encoder ports).
fn replay_frame(recording: &Recording, record: &FrameRecord) -> Result<pb::Frame, Status> {
    let ports = record
        .encoders
        .iter()
        .map(|(port, values)| pb::PortReading { port: port.clone(), values_deg: values.clone() })
        .collect();
    let mut images = Vec::with_capacity(recording.manifest.cameras.len());
    for camera in &recording.manifest.cameras {
        let image =
            recording.image(record, camera).map_err(|e| Status::data_loss(format!("frame {}: {e:#}", record.index)))?;
        images.push(pb::CameraImage {
            camera: camera.name.clone(),
            image: Some(pb::Image {
                encoding: pb::image::Encoding::Raw8 as i32,
                width: image.width,
                height: image.height,
                channels: image.channels,
                data: image.data,
            }),
        });
    }
    Ok(pb::Frame {
        timestamp_s: record.timestamp,
        encoders: Some(pb::Encoders { ports, joints_deg: Default::default() }),
        images,
    })
}

type EstimateStream = Pin<Box<dyn Stream<Item = Result<pb::CalibrationEstimate, Status>> + Send>>;

/// One estimate per request, in order, until the requests end or one fails: gRPC has one
/// status per call, so an error ends the call (the session stays as it was).
fn answer_each(
    state: Arc<ServerState>,
    mut requests: impl Stream<Item = Result<pb::StreamRequest, Status>> + Send + Unpin + 'static,
) -> EstimateStream {
    let (sender, receiver) = tokio::sync::mpsc::channel(2);
    tokio::spawn(async move {
        while let Some(message) = requests.next().await {
            let answer = match message {
                Ok(request) => CalibrationService::observe(state.clone(), request).await,
                Err(status) => Err(status),
            };
            let failed = answer.is_err();
            if sender.send(answer).await.is_err() || failed {
                break;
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
        if lock(&state.sessions)?.len() >= state.limits.max_sessions {
            return Err(Status::resource_exhausted(format!(
                "the server holds its --max-sessions {} sessions: delete one first",
                state.limits.max_sessions
            )));
        }
        let id = format!("{:016x}", rand::random::<u64>());
        let (session, stored) = open_session(&state, &request.into_inner(), id.clone()).await?;
        let message = session_message(&session);
        lock(&state.store)?
            .put_session(&id, &message.robot, &stored.encode_to_vec())
            .map_err(|e| Status::internal(format!("cannot store the session: {e:#}")))?;
        tracing::info!(session = %id, robot = %message.robot, joints = message.joints.len(), "session created");
        lock(&state.sessions)?.insert(id, Arc::new(Mutex::new(session)));
        Ok(Response::new(message))
    }

    type StreamStream = EstimateStream;

    async fn stream(
        &self,
        request: Request<Streaming<pb::StreamRequest>>,
    ) -> Result<Response<Self::StreamStream>, Status> {
        Ok(Response::new(answer_each(self.state.clone(), request.into_inner())))
    }

    type ReplayStream = EstimateStream;

    async fn replay(&self, request: Request<pb::ReplayRequest>) -> Result<Response<Self::ReplayStream>, Status> {
        let request = request.into_inner();
        let session = self.state.session(&request.session_id, "session_id")?;
        let (robot_name, arm) = {
            let session = lock(&session)?;
            (session.robot.clone(), session.arm.clone())
        };
        let robot = self.state.robot(&robot_name, "robot")?;
        let format = match request.format.as_str() {
            "" | "auto" => SetFormat::Auto,
            "bodyschema" => SetFormat::Bodyschema,
            "yarp" => SetFormat::Yarp,
            other => return Err(invalid("format", format!("'{other}' is not auto, bodyschema or yarp"))),
        };
        let dir = std::path::PathBuf::from(&request.path);
        let layout = (!request.layout.is_empty()).then(|| std::path::PathBuf::from(&request.layout));
        let profile = robot.loaded.profile.clone();
        let recording =
            tokio::task::spawn_blocking(move || Recording::open_as(&dir, format, layout.as_deref(), &profile, &arm))
                .await
                .map_err(|e| Status::internal(format!("reading the set failed: {e}")))?
                .map_err(|e| Status::not_found(format!("path: {e:#}")))?;
        let id = request.session_id;
        let frames = recording.frames.len();
        let requests = tokio_stream::iter(0..frames).map(move |k| {
            let frame = replay_frame(&recording, &recording.frames[k])?;
            Ok(pb::StreamRequest { session_id: id.clone(), frame: Some(frame) })
        });
        Ok(Response::new(answer_each(self.state.clone(), requests)))
    }

    async fn get_estimate(
        &self,
        request: Request<pb::SessionRef>,
    ) -> Result<Response<pb::CalibrationEstimate>, Status> {
        let session = self.state.session(&request.get_ref().session_id, "session_id")?;
        let session = lock(&session)?;
        Ok(Response::new(estimate_message(&session)))
    }

    async fn reset(&self, request: Request<pb::SessionRef>) -> Result<Response<pb::Session>, Status> {
        let session = self.state.session(&request.get_ref().session_id, "session_id")?;
        let mut session = lock(&session)?;
        session.calibrator.reset().map_err(internal)?;
        session.last_frame_used = false;
        record(&self.state, &session, None)?;
        Ok(Response::new(session_message(&session)))
    }

    async fn delete_session(
        &self,
        request: Request<pb::SessionRef>,
    ) -> Result<Response<pb::DeleteSessionResponse>, Status> {
        let id = &request.get_ref().session_id;
        lock(&self.state.sessions)?
            .remove(id)
            .ok_or_else(|| Status::not_found(format!("session_id: no session '{id}'")))?;
        lock(&self.state.store)?.delete_session(id).map_err(|e| Status::internal(format!("{e:#}")))?;
        tracing::info!(session = %id, "session deleted");
        Ok(Response::new(pb::DeleteSessionResponse {}))
    }

    async fn list_sessions(
        &self,
        _: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let sessions: Vec<_> = lock(&self.state.sessions)?.values().cloned().collect();
        let mut listed = Vec::with_capacity(sessions.len());
        for session in sessions {
            listed.push(session_message(&*lock(&session)?));
        }
        listed.sort_by(|a, b| a.session_id.cmp(&b.session_id));
        Ok(Response::new(pb::ListSessionsResponse { sessions: listed }))
    }

    async fn history(&self, request: Request<pb::HistoryRequest>) -> Result<Response<pb::HistoryResponse>, Status> {
        let request = request.into_inner();
        let robot = self.state.robot(&request.robot, "robot")?;
        let from = finite("from_s", request.from_s.unwrap_or(0.0))?;
        let to = finite("to_s", request.to_s.unwrap_or(f64::MAX))?;
        let limit = request.limit.unwrap_or(10_000) as usize;
        let rows = lock(&self.state.store)?
            .history(&robot.loaded.profile.name, from, to, limit)
            .map_err(|e| Status::internal(format!("{e:#}")))?;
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
