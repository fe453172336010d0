//! # hct-cli — experiments on the simulated cell
//!
//! The library behind the `hct` program: a [`VisualSystem`] (which cameras, fixed or
//! active), [`run_trial`] (one scene, one system, one seed: the whole perception pipeline
//! frame by frame against ground truth), the metrics of the paper's section 5.2 and the
//! report writer. The binary (`src/main.rs`) parses arguments and prints the tables.

pub mod avoid;
pub mod experiment;
pub mod figure;
pub mod picture;
pub mod report;
pub mod safety;
pub mod settings;
pub mod stats;

pub use experiment::{
    run_trial, Metrics, Scheduler, SystemKind, TrialError, TrialOptions, TrialResult, VisualSystem,
};
