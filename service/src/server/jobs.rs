//! Where the server's work runs: every piece of CPU or GPU work on a blocking thread, at most
//! so many at once, each holding its permit until the work ends, also when the request that
//! asked for it is cancelled; and the signal that the server is stopping.

use std::sync::Arc;

use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::Status;

use super::status::shutting_down;

#[derive(Debug)]
pub(crate) struct Jobs {
    /// GPU jobs run one frame at a time each, first come first served, at most this many at
    /// once: a client streaming fast queues behind the others rather than ahead of them.
    gpu: Arc<Semaphore>,
    /// CPU jobs (decoding, kinematics, maps) run at once.
    cpu: Arc<Semaphore>,
    /// Becomes true when the server starts shutting down.
    pub(crate) shutdown: tokio::sync::watch::Receiver<bool>,
}

/// Runs `job` on a blocking thread holding `permit` until it returns.
async fn blocking<T: Send + 'static>(
    permit: OwnedSemaphorePermit,
    what: &'static str,
    job: impl FnOnce() -> Result<T, Status> + Send + 'static,
) -> Result<T, Status> {
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        job()
    })
    .await
    .map_err(|e| {
        tracing::error!("{what} failed: {e}");
        Status::internal(format!("{what} failed (see the server's log)"))
    })?
}

impl Jobs {
    pub(crate) fn new(gpu_jobs: usize, cpu_jobs: usize, shutdown: tokio::sync::watch::Receiver<bool>) -> Jobs {
        Jobs { gpu: Arc::new(Semaphore::new(gpu_jobs)), cpu: Arc::new(Semaphore::new(cpu_jobs)), shutdown }
    }

    /// CPU work, at most `--cpu-jobs` at once, off the async workers.
    pub(crate) async fn on_cpu<T: Send + 'static>(
        &self,
        what: &'static str,
        job: impl FnOnce() -> Result<T, Status> + Send + 'static,
    ) -> Result<T, Status> {
        let permit = self.cpu.clone().acquire_owned().await.map_err(|_| shutting_down())?;
        blocking(permit, what, job).await
    }

    /// GPU work, at most `--gpu-jobs` at once in arrival order, off the async workers.
    pub(crate) async fn on_gpu<T: Send + 'static>(
        &self,
        what: &'static str,
        job: impl FnOnce() -> Result<T, Status> + Send + 'static,
    ) -> Result<T, Status> {
        let permit = self.gpu.clone().acquire_owned().await.map_err(|_| shutting_down())?;
        blocking(permit, what, job).await
    }
}
