#![doc = include_str!("../README.md")]

pub mod filter;
pub mod gaze;
pub mod lwpr;
pub mod model;
pub mod reach;
pub mod scoring;
pub mod servo;
pub mod sim;
pub mod vision;
