//! The renderers the sessions share, one per robot, arm, camera list and window, within a
//! byte budget (`--max-renderer-bytes`). A renderer no session uses is kept for the next
//! session that needs it, at most one of them, and freed first (least recently used) when a
//! new one needs the room; when the renderers in use fill the budget, a new session with
//! another key is refused.

use std::collections::HashMap;
use std::sync::Arc;

use bodyschema_calib::estimation::{Calibrator, CalibratorRenderers, CalibratorSettings};
use bodyschema_model::Camera;
use tonic::Status;

/// What a renderer is made for: the robot, the arm, the cameras (in order) and the window length.
pub(crate) type RendererKey = (String, String, Vec<String>, usize);

/// Bytes of GPU (on lavapipe: host) memory a renderer allocates per pixel of its atlas: the
/// packed part/depth target and the depth buffer (4 + 4), and either host scoring's two
/// readbacks of the views' rectangles (4 + 4) or the compute pass's copy of the tiles (4).
/// Counted in full, so the budget bounds what the renderers can come to hold. Measured on
/// lavapipe (AMD EPYC): the online refinement's two renderers (40.2 M atlas pixels) added
/// 481 MB to the peak RSS of `calibrate` on the bundled seed-1 set (907 MB with
/// `--online-frames 24`, 426 MB with 0), 12.0 bytes a pixel: the readbacks' pages are
/// touched only as far as a submission's rectangles reach. The 6 counted before that left
/// the second readback (and the depth buffer's full size) out.
const BYTES_PER_ATLAS_PIXEL: u64 = 16;

/// The memory the renderers of a session with `cameras` and `settings` are counted at.
pub(crate) fn calibrator_renderer_bytes(cameras: &[Camera], settings: &CalibratorSettings) -> u64 {
    Calibrator::atlas_pixels(cameras, settings) * BYTES_PER_ATLAS_PIXEL
}

#[derive(Debug)]
struct Entry {
    renderers: CalibratorRenderers,
    bytes: u64,
    last_used: u64,
}

/// The shared renderers and their budget.
#[derive(Debug)]
pub(crate) struct RendererCache {
    entries: HashMap<RendererKey, Entry>,
    budget: u64,
    clock: u64,
}

impl RendererCache {
    /// An empty cache of `budget` bytes.
    pub(crate) fn new(budget: u64) -> RendererCache {
        RendererCache { entries: HashMap::new(), budget, clock: 0 }
    }

    /// The renderer for `key` when there is one (marked as just used).
    pub(crate) fn get(&mut self, key: &RendererKey) -> Option<CalibratorRenderers> {
        self.clock += 1;
        let entry = self.entries.get_mut(key)?;
        entry.last_used = self.clock;
        Some(entry.renderers.clone())
    }

    fn in_use(entry: &Entry) -> bool {
        Arc::strong_count(&entry.renderers.filter) > 1
    }

    /// Frees unused renderers, least recently used first, until `more` bytes fit the budget
    /// and at most `keep_unused` unused ones are left; refuses when they do not fit even then.
    fn make_room(&mut self, more: u64, keep_unused: usize) -> Result<(), Status> {
        loop {
            let total: u64 = self.entries.values().map(|e| e.bytes).sum();
            let unused = self.entries.values().filter(|e| !Self::in_use(e)).count();
            if total + more <= self.budget && unused <= keep_unused {
                return Ok(());
            }
            let oldest = self
                .entries
                .iter()
                .filter(|(_, e)| !Self::in_use(e))
                .min_by_key(|(_, e)| e.last_used)
                .map(|(k, _)| k.clone());
            match oldest {
                Some(key) => {
                    tracing::info!(cameras = ?key.2, window = key.3, "renderer freed");
                    self.entries.remove(&key);
                }
                None if total + more <= self.budget => return Ok(()),
                None => {
                    return Err(Status::resource_exhausted(format!(
                        "the renderers of the live sessions use {total} of the server's --max-renderer-bytes {}; a \
                         session with other cameras or another window needs {more} more: delete a session, or use \
                         the cameras and window of one",
                        self.budget
                    )));
                }
            }
        }
    }

    /// Checks that a renderer of `bytes` would fit (freeing unused ones as needed).
    pub(crate) fn reserve(&mut self, bytes: u64) -> Result<(), Status> {
        self.make_room(bytes, usize::MAX)
    }

    /// Adds a renderer made for `key`; when one was added meanwhile, that one is returned.
    pub(crate) fn insert(
        &mut self,
        key: RendererKey,
        renderers: CalibratorRenderers,
        bytes: u64,
    ) -> CalibratorRenderers {
        self.clock += 1;
        let clock = self.clock;
        let entry = self.entries.entry(key).or_insert(Entry { renderers, bytes, last_used: clock });
        entry.renderers.clone()
    }

    /// Frees the renderers no session uses but the most recently used one (after a session ends).
    pub(crate) fn release_unused(&mut self) {
        // Cannot fail: only unused renderers are freed, and 0 more bytes always fit once they are.
        let _ = self.make_room(0, 1);
    }

    /// Bytes counted for the renderers held.
    pub(crate) fn bytes(&self) -> u64 {
        self.entries.values().map(|e| e.bytes).sum()
    }
}
