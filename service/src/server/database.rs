//! The server's one database connection, shared by the services that store: each call's work
//! runs on a blocking thread, one at a time.

use std::sync::{Mutex, MutexGuard};

use tonic::Status;

use super::status::lock;
use super::store::Store;

#[derive(Debug)]
pub(crate) struct Database {
    /// Taken only on blocking threads.
    store: Mutex<Store>,
}

impl Database {
    pub(crate) fn new(store: Store) -> Database {
        Database { store: Mutex::new(store) }
    }

    /// The store, for work already on a blocking thread.
    pub(crate) fn lock(&self) -> Result<MutexGuard<'_, Store>, Status> {
        lock(&self.store)
    }

    /// Database work on a blocking thread (short; no permit).
    pub(crate) async fn run<T: Send + 'static>(
        self: &std::sync::Arc<Self>,
        job: impl FnOnce(&mut Store) -> anyhow::Result<T> + Send + 'static,
    ) -> Result<T, Status> {
        let database = self.clone();
        tokio::task::spawn_blocking(move || {
            let mut store = database.lock()?;
            job(&mut store).map_err(|e| {
                tracing::error!("the database: {e:#}");
                Status::internal("the server could not read or write its database (see its log)")
            })
        })
        .await
        .map_err(|e| Status::internal(format!("the database worker failed: {e}")))?
    }
}
