//! Fountain: a Position Based Fluids musical fountain as a long-running robotics node.
//!
//! The core ([`sim`]) is pure and deterministic: the same scene and seed give
//! bit-identical particles at any thread count. Everything else turns its
//! [`Frame`](frame::Frame)s into something other programs read.
//!
//! ```
//! use fountain::sim::{World, SceneParams, params::Block};
//!
//! let mut scene = SceneParams::default();
//! scene.basin.max = [1.0, 1.0, 1.0];
//! scene.fluid.blocks.push(Block { min: [0.0; 3], max: [0.5, 0.5, 0.5] });
//! let mut world = World::new(scene).unwrap();
//! assert_eq!(world.len(), 125);
//! let d = world.step();
//! assert_eq!(d.step, 0);
//! assert!(d.mean_density > 0.0);
//! ```
#![warn(missing_docs)]

pub mod bench;
pub mod config;
pub mod frame;
pub mod limits;
pub mod msgs;
pub mod music;
pub mod node;
pub mod offline;
pub mod physics;
pub mod plot;
pub mod plot_font;
pub mod render;
pub mod ros_args;
pub mod sim;
pub mod trade;
pub mod transport;
pub mod validation;

// The README's library example is a doc test too.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
