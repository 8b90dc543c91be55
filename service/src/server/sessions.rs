//! The live calibration sessions: what each one is, and their table, with the
//! `--max-sessions` check and the insert made one step: a slot is reserved under the table's
//! lock before the (slow) session is built, and given back if building fails or the call is
//! cancelled.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bodyschema_calib::estimation::Calibrator;

use crate::live_view::CalibrationView;
use bodyschema_model::JointOffsets;
use bodyschema_proto::v1 as pb;
use tokio::sync::Semaphore;
use tonic::Status;

use super::status::{clip, invalid, lock};

/// What a calibration session works on: taken (asynchronously) for a whole frame.
#[derive(Debug)]
pub(crate) struct Session {
    pub(crate) calibrator: Calibrator,
    /// Frames seen and used are the filter's own counts; these are not in the filter.
    pub(crate) last_frame_used: bool,
    pub(crate) last_timestamp_s: f64,
    /// The filter as last stored: what a frame whose saving fails goes back to.
    pub(crate) stored_snapshot: Option<String>,
    /// `serve --viewer`: the session as the viewer shows it.
    pub(crate) view: Option<CalibrationView>,
}

/// What the session last published: read without waiting for a frame in work.
#[derive(Debug, Clone)]
pub(crate) struct Published {
    pub(crate) estimate: pb::CalibrationEstimate,
    /// The estimate's offsets (radians or metres), empty before the first.
    pub(crate) offsets: Vec<f64>,
}

/// One calibration session: what never changes, what it last published, and its work.
#[derive(Debug)]
pub(crate) struct SessionHandle {
    pub(crate) info: pb::Session,
    pub(crate) joints: JointOffsets,
    pub(crate) published: Mutex<Published>,
    pub(crate) work: Arc<tokio::sync::Mutex<Session>>,
    /// Frames of this session waiting or in work (the server's `--max-session-queue`).
    pub(crate) queue: Arc<Semaphore>,
}

/// The sessions by id, and the slots reserved for sessions being built.
#[derive(Debug, Default)]
pub(crate) struct SessionTable {
    sessions: HashMap<String, Arc<SessionHandle>>,
    reserved: usize,
}

/// A reserved place in the table; dropping it unused gives the place back.
#[derive(Debug)]
pub(crate) struct SessionSlot<'a> {
    table: &'a Mutex<SessionTable>,
    used: bool,
}

impl SessionTable {
    /// The session `id`.
    pub(crate) fn get(&self, id: &str) -> Option<Arc<SessionHandle>> {
        self.sessions.get(id).cloned()
    }

    /// Every session, in no order.
    pub(crate) fn all(&self) -> Vec<Arc<SessionHandle>> {
        self.sessions.values().cloned().collect()
    }

    /// Removes the session `id`.
    pub(crate) fn remove(&mut self, id: &str) -> Option<Arc<SessionHandle>> {
        self.sessions.remove(id)
    }

    /// Sessions held and being built.
    pub(crate) fn count(&self) -> usize {
        self.sessions.len() + self.reserved
    }
}

/// The session `id` of `table`; `field` names the request's field.
pub(crate) fn find_session(table: &Mutex<SessionTable>, id: &str, field: &str) -> Result<Arc<SessionHandle>, Status> {
    if id.is_empty() {
        return Err(invalid(field, "empty session id"));
    }
    lock(table)?.get(id).ok_or_else(|| Status::not_found(format!("{field}: no session '{}'", clip(id))))
}

/// Reserves a place for one more session, or refuses when `max` are held or being built.
pub(crate) fn reserve(table: &Mutex<SessionTable>, max: usize) -> Result<SessionSlot<'_>, Status> {
    let mut held = lock(table)?;
    if held.count() >= max {
        return Err(Status::resource_exhausted(format!(
            "the server holds its --max-sessions {max} sessions: delete one first"
        )));
    }
    held.reserved += 1;
    Ok(SessionSlot { table, used: false })
}

impl SessionSlot<'_> {
    /// Puts the built session in its reserved place.
    pub(crate) fn fill(mut self, id: String, session: Arc<SessionHandle>) -> Result<(), Status> {
        let mut held = lock(self.table)?;
        held.reserved -= 1;
        held.sessions.insert(id, session);
        self.used = true;
        Ok(())
    }
}

impl Drop for SessionSlot<'_> {
    fn drop(&mut self) {
        if !self.used
            && let Ok(mut held) = self.table.lock()
        {
            held.reserved -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reserved_slots_count_against_the_limit_and_come_back_when_dropped() {
        let table = Mutex::new(SessionTable::default());
        let first = reserve(&table, 2).expect("first");
        let second = reserve(&table, 2).expect("second");
        assert_eq!(reserve(&table, 2).expect_err("full").code(), tonic::Code::ResourceExhausted);
        drop(second);
        let third = reserve(&table, 2).expect("a place came back");
        drop((first, third));
        assert_eq!(table.lock().expect("lock").count(), 0);
    }
}
