//! Thin adapters between the node's [`Frame`](crate::frame::Frame)s and inputs and the
//! outside world.

pub mod bag;
pub mod iox2;
pub mod iox2_notes;
pub mod mcap;
pub mod notes;
pub mod replay;
pub mod ros2;
pub mod ros2_inputs;
pub mod ros2_notes;
pub mod web;
