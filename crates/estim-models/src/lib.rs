//! # estim-models
//!
//! Reference models built on estim's traits, used by the examples and tests and meant to be
//! read as templates for a user's own models:
//!
//! - [`Pendulum`] and [`PendulumSensor`]: a damped pendulum driven by white angular
//!   acceleration, observed through the bob's horizontal position $L\sin\theta$ — a nonlinear
//!   [`ProcessModel`](estim_core::ProcessModel) and
//!   [`MeasurementModel`](estim_core::MeasurementModel), so the
//!   [`KalmanFilter`](estim_core::KalmanFilter) running them is the extended Kalman filter;
//! - [`constant_velocity_2d`]: planar constant-velocity motion with white acceleration,
//!   discretized exactly (SPEC.md §2, the double integrator per axis).
#![no_std]

mod pendulum;
mod tracking;

pub use pendulum::{Pendulum, PendulumSensor};
pub use tracking::constant_velocity_2d;
