//! The live calibration sessions, with the `--max-sessions` check and the insert made one
//! step: a slot is reserved under the table's lock before the (slow) session is built, and
//! given back if building fails or the call is cancelled.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tonic::Status;

use super::state::{SessionHandle, lock};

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
