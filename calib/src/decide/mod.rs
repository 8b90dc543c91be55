//! Deciding what to look at and how to reach (the ASIMO whole-body interaction paper): a
//! short-term memory of proto-objects, an arbiter of the head's behaviours with an
//! inhibition-of-return search, and strategy selection with hysteresis over the arms and the
//! torso.

pub mod arbiter;
pub mod memory;
pub mod strategy;
