//! The statuses every service answers with, and the small checks that make them: the bottom
//! of the server, importing nothing of it.

use std::sync::Mutex;

use tonic::Status;

/// An `INVALID_ARGUMENT` that names the field at fault.
pub(crate) fn invalid(field: &str, message: impl std::fmt::Display) -> Status {
    Status::invalid_argument(format!("{field}: {message}"))
}

/// `value` when it is finite, else an `INVALID_ARGUMENT` naming `field`.
pub(crate) fn finite(field: &str, value: f64) -> Result<f64, Status> {
    if value.is_finite() { Ok(value) } else { Err(invalid(field, format!("{value} is not a finite number"))) }
}

/// An `INTERNAL` status from an error the client cannot have caused.
pub(crate) fn internal(e: impl std::fmt::Display) -> Status {
    Status::internal(e.to_string())
}

/// The status of a lock that a panic poisoned mid-update: the state may be half-written.
pub(crate) fn poisoned() -> Status {
    Status::internal("a previous request failed mid-update; restart the server")
}

/// A poisoned lock means a panic mid-update; the state may be half-written, so say so.
pub(crate) fn lock<T>(mutex: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>, Status> {
    mutex.lock().map_err(|_| poisoned())
}

/// The status of a call refused because the server is stopping.
pub(crate) fn shutting_down() -> Status {
    Status::unavailable("the server is shutting down")
}

/// A client's name cut to 64 characters for a message (an unknown name can be megabytes).
pub(crate) fn clip(name: &str) -> String {
    if name.chars().count() <= 64 {
        name.to_owned()
    } else {
        format!("{}…", name.chars().take(64).collect::<String>())
    }
}
