//! Row inspection as plain functions (no DDS): the `row_inspector` node and the offline
//! `row_eval` run the same code.
//!
//! - [`plan`]: the arm's reach window from the URDF's kinematics, the stops along a row that
//!   cover it end to end, the overview views at each stop;
//! - [`map`]: the berry map in `odom`, one id per berry however many stops saw it;
//! - [`report`]: the grower's row report (CSV, JSON and HTML with figures and images).

pub mod inspector;
pub mod map;
pub mod plan;
pub mod report;

pub use inspector::{
    Detected, Event, InspectFailure, InspectorConfig, Reading, RowJob, RowOutcome, RowRobot,
    inspect_row,
};
pub use map::{BerryMap, BerryState, InspectionRecord, MappedBerry, Sighting};
pub use mobile_base::Pose2;
pub use plan::{
    FruitBand, PlanConfig, Reach, ReachSets, ReachWindow, Row, Stop, StopPlan, overview_targets,
    plan_stops,
};
pub use report::{Annotation, BerryReport, RowReport, StopReport, Summary, annotate};

#[derive(Debug, thiserror::Error)]
pub enum RowError {
    /// The goal cannot be planned (zero length, outside the aisle, not along the base).
    #[error("bad row goal: {0}")]
    BadGoal(String),
    #[error("unreachable: {0}")]
    Unreachable(String),
    #[error("report: {0}")]
    Report(String),
    #[error("writing {0}: {1}")]
    Io(String, #[source] std::io::Error),
    #[error("robot description: {0}")]
    Description(#[from] robot_description::Error),
    /// Writing the report failed (JSON, PNG, a plot, the font); the error is the source.
    #[error("report: {what}: {source}")]
    ReportCall {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// `RowError::ReportCall` of `what`, for `map_err`.
pub(crate) fn report_failed<E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
) -> impl FnOnce(E) -> RowError {
    move |e| RowError::ReportCall {
        what: what.into(),
        source: Box::new(e),
    }
}
