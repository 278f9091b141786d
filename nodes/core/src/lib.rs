//! # mountnet-core
//!
//! The stage code shared by every mountnet process and offline tool:
//! message types, the yaw convention, readers (CSV, MCAP), preprocessing,
//! windows, the [`estimator::Estimator`] trait with the classical estimator,
//! the smoother and the evaluation metrics.
//!
//! Stages hold no I/O: each is a struct with a `push` method that turns one
//! input into zero or more outputs. The offline tools call them in one
//! process; the live pipeline calls the very same code from its node
//! processes.

#![warn(missing_docs)]

pub mod box_turn;
pub mod convention;
pub mod estimator;
pub mod filter;
pub mod level;
pub mod pipeline;
pub mod preprocess;
pub mod smoother;
pub mod window;
pub mod witmotion;
pub mod text;
pub mod csv_reader;
pub mod drive;
pub mod durable;
pub mod error;
pub mod eval;
pub mod manifest;
pub mod mcap_io;
pub mod message;

/// Attribution that every file derived from KITTI carries.
pub const KITTI_ATTRIBUTION: &str = "Geiger, Lenz, Stiller, Urtasun, \"Vision meets Robotics: The KITTI Dataset\", IJRR 2013. CC BY-NC-SA 3.0.";
