//! The limits a client cannot exceed; each error says which one (by its flag).

#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    pub(crate) max_sessions: usize,
    pub(crate) max_particles: usize,
    pub(crate) max_image_pixels: u64,
    pub(crate) max_message_bytes: usize,
    /// particles × cameras × window, the views one frame renders.
    pub(crate) max_views_per_frame: usize,
    /// (window − 1) × window_spacing, the frames a session keeps for its window.
    pub(crate) max_window_frames: usize,
    /// Frames of one session waiting or in work.
    pub(crate) max_session_queue: usize,
    /// Entries of one History answer.
    pub(crate) max_history: usize,
    /// Attempts one reachability map holds.
    pub(crate) max_map_attempts: usize,
}
