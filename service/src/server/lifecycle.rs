//! What the server does once: it locks its data folder, loads its robot and the stored maps,
//! resumes the stored sessions (moving aside what does not load), and stops on SIGINT or
//! SIGTERM within [`SHUTDOWN_GRACE`] and a little.

use std::fs::File;
use std::path::Path;
use std::sync::{Arc, RwLock};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use bodyschema_calib::learn::maps::LearnedMaps;
use bodyschema_calib::reach::ReachSetup;
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_model::HandGeometry;
use bodyschema_proto::v1 as pb;
use prost::Message;

use super::calibration::CalibrationServiceState;
use super::robots::{ArmEntry, ArmLearning, ArmReach, RobotEntry};
use super::status::lock;
use super::store::{Store, StoredSession};
use crate::robot_args::RobotArgs;

/// How long calls in flight may go on after the signal (idle streams end at once).
pub(crate) const SHUTDOWN_GRACE: Duration = Duration::from_secs(4);

/// Locks `DIR/bodyschema.lock` for as long as the returned file is open: a second server on
/// the same folder is refused, since both would overwrite each other's maps and sessions.
pub(crate) fn lock_data_dir(dir: &Path) -> Result<File> {
    let path = dir.join("bodyschema.lock");
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => bail!(
            "another bodyschema server is using --data-dir {} (it holds {}): stop it, or give this one another folder",
            dir.display(),
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => bail!("cannot lock {}: {e}", path.display()),
    }
    use std::io::Write as _;
    file.set_len(0)?;
    writeln!(file, "{}", std::process::id())?;
    Ok(file)
}

/// The stored map of an arm when it loads, else (moved to the quarantine table, logged) none.
fn stored_map(store: &mut Store, robot: &str, arm: &str) -> Result<Option<ReachabilityMap>> {
    let Some((json, revision)) = store.map(robot, arm)? else { return Ok(None) };
    let problem = match ReachabilityMap::from_json(&json) {
        Ok(map) if map.arm != arm => format!("the map is for the {} arm", map.arm),
        Ok(map) => {
            tracing::info!(arm, revision, attempts = map.attempts().len(), "map restored");
            return Ok(Some(map));
        }
        Err(e) => e.to_string(),
    };
    tracing::error!(arm, revision, "the stored map does not load, moved to the quarantine table: {problem}");
    store.quarantine_map(robot, arm, &problem)?;
    Ok(None)
}

/// The stored learnt reaching maps of an arm when they load and fit the arm's learnt joints,
/// else (moved to the quarantine table, logged) none.
fn stored_learned_maps(store: &mut Store, robot: &str, arm: &str, joints: usize) -> Result<Option<LearnedMaps>> {
    let Some((json, revision)) = store.learned_maps(robot, arm)? else { return Ok(None) };
    let problem = match LearnedMaps::from_json(&json) {
        Ok(maps) if maps.arm != arm => format!("the maps are for the {} arm", maps.arm),
        Ok(maps) if maps.joints() != joints => {
            format!("the maps have {} joints, the arm's learnt joints are {joints}", maps.joints())
        }
        Ok(maps) => {
            tracing::info!(arm, revision, fixations = maps.forward_map().updates(), "learnt reaching maps restored");
            return Ok(Some(maps));
        }
        Err(e) => e.to_string(),
    };
    tracing::error!(arm, revision, "the stored learnt maps do not load, moved to the quarantine table: {problem}");
    store.quarantine_learned_maps(robot, arm, &problem)?;
    Ok(None)
}

/// The arm's learnt reaching maps: the stored ones when they load, else empty ones; none
/// (logged) for an arm with too few joints.
fn arm_learning(store: &mut Store, robot: &str, setup: &ReachSetup) -> Result<Option<ArmLearning>> {
    let (fresh, joints) = match LearnedMaps::for_arm(setup) {
        Ok(made) => made,
        Err(e) => {
            tracing::warn!(arm = %setup.arm_name, "Reaching is off for this arm: {e}");
            return Ok(None);
        }
    };
    let maps = stored_learned_maps(store, robot, &setup.arm_name, joints.len())?.unwrap_or(fresh);
    Ok(Some(ArmLearning::new(joints, maps)))
}

/// The robot and its arms' maps: the stored map of an arm when it loads, else an empty map
/// over the arm's gaze box.
pub(crate) fn robot_entry(args: &RobotArgs, store: &mut Store) -> Result<RobotEntry> {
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
                let map = match stored_map(store, &loaded.profile.name, &arm.name)? {
                    Some(map) => map,
                    None => ReachabilityMap::new(&arm.name, setup.lower, setup.upper)?,
                };
                let learned = arm_learning(store, &loaded.profile.name, &setup)?;
                Some(ArmReach { body, model: setup.arm.clone(), map: RwLock::new(map), learned })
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

/// Rebuilds one stored session in its reserved place.
async fn resume_session(state: &Arc<CalibrationServiceState>, row: StoredSession) -> Result<(), String> {
    let request = pb::CreateSessionRequest::decode(row.request.as_slice())
        .map_err(|e| format!("its creation request does not decode: {e}"))?;
    let slot =
        super::sessions::reserve(&state.sessions, state.limits.max_sessions).map_err(|e| e.message().to_owned())?;
    let (handle, _) = super::calibration::open_session(state, &request, row.id.clone(), Some(row.progress))
        .await
        .map_err(|e| e.message().to_owned())?;
    let frames = lock(&handle.published).map(|p| p.estimate.frames).unwrap_or_default();
    slot.fill(row.id.clone(), Arc::new(handle)).map_err(|e| e.message().to_owned())?;
    tracing::info!(session = %row.id, frames, "session resumed");
    Ok(())
}

/// Rebuilds the stored sessions, most recently used first, each with its particle cloud where
/// it was. At most `--max-sessions` come back (the others stay stored for a later start);
/// one that cannot come back (its robot is no longer served, its state does not load or no
/// longer fits the limits) is moved to the quarantine table and named in the log.
pub(crate) async fn resume_sessions(state: &Arc<CalibrationServiceState>) -> Result<()> {
    let stored = state.database.run(|store| store.sessions()).await.map_err(|e| anyhow::anyhow!("{}", e.message()))?;
    let max = state.limits.max_sessions;
    for (k, row) in stored.into_iter().enumerate() {
        let id = row.id.clone();
        if k >= max {
            tracing::warn!(session = %id, "not resumed: over --max-sessions {max}; it stays stored");
            continue;
        }
        if let Err(reason) = resume_session(state, row).await {
            tracing::error!(session = %id, "the stored session does not load, moved to the quarantine table: {reason}");
            let key = id.clone();
            state
                .database
                .run(move |store| store.quarantine_session(&key, &reason))
                .await
                .map_err(|e| anyhow::anyhow!("{}", e.message()))?;
        }
    }
    Ok(())
}

/// Waits for SIGINT or SIGTERM.
pub(crate) async fn shutdown_signal() {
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
    tracing::info!("shutting down: idle streams end now, calls in flight have {SHUTDOWN_GRACE:?}");
}
