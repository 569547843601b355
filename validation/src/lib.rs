#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod cosim;
mod error;
pub mod figures;
mod readings;
mod regime;
mod report;
mod study;

pub use cosim::{
    Block, ContactMeasures, ESTIMATORS, EstimatorChoice, ResolvedEstimator, ResultsTable, RunResult, RunUp,
    SAMPLE_TIME, SECTION_4, SIGMA_R, contact_measures, resolve_estimators, run, scenario,
};
pub use error::ValidationError;
pub use readings::{
    EigenRow, PaperCriteria, Reading, ReadingOutcome, eigenfrequency_table, reading_grid, run_reading, score,
};
pub use regime::{RegimeCell, RegimeMap, RegimeSettings, run_regime_map, run_regime_map_with};
pub use report::{GoalRow, ReportSettings, ReportSummary, RobustRow, Table2Row, generate};
pub use study::{
    BlockResult, PAPER_TABLE_2, ScenarioFacts, Study, StudySettings, Variant, mean_sd, paper_figures, run_study,
    table2_figures,
};

/// Runs the paper's run-up (eq. 43) for `duration` seconds with the truth
/// integrator and returns the whirl of the last second, the first contact
/// time and the largest contact force of the last second.
pub fn run_up_summary(
    rotor: &rotor_model::Rotor,
    settings: rotor_model::TruthSettings,
    duration: f64,
    sample: f64,
) -> Result<RunSummary, rotor_model::ModelError> {
    Ok(summarize_run_up(
        rotor_model::TruthIntegrator::new(rotor, settings)?,
        duration,
        sample,
    ))
}

/// [`run_up_summary`] of an integrator already set up (the regime map
/// sets up once and runs a copy per cell).
pub fn summarize_run_up(mut sim: rotor_model::TruthIntegrator, duration: f64, sample: f64) -> RunSummary {
    let window_start = (duration - 1.0).max(0.0);
    let mut window = rotor_model::WhirlWindow::new(window_start, 1.0);
    let mut max_force: f64 = 0.0;
    let mut max_radial: f64 = 0.0;
    let n = (duration / sample).round() as u64;
    for i in 1..=n {
        sim.advance_to(i as f64 * sample);
        let f = sim.contact_forces().first().copied().unwrap_or_default();
        // A displacement beyond BLOW_UP_RADIUS is a numerical blow-up of the
        // held contact force (the literal slip form chatters), not physics.
        if !sim.is_finite() || f.radial > BLOW_UP_RADIUS {
            return RunSummary {
                whirl: None,
                first_contact: sim.first_contact_time(),
                max_force_last_second: f64::INFINITY,
                max_radial_last_second: f64::INFINITY,
                blew_up_at: Some(sim.time()),
            };
        }
        window.push(sim.time(), sim.whirl_angle(), f.in_contact);
        if sim.time() >= window_start {
            max_force = max_force.max(f.fy.hypot(f.fx));
            max_radial = max_radial.max(f.radial);
        }
    }
    RunSummary {
        whirl: window.summary(),
        first_contact: sim.first_contact_time(),
        max_force_last_second: max_force,
        max_radial_last_second: max_radial,
        blew_up_at: None,
    }
}

/// Radial displacement (m) beyond which a run counts as blown up: 1 m is
/// 650 times the paper's clearance and twice the shaft's diameter.
pub const BLOW_UP_RADIUS: f64 = 1.0;

/// What a run-up gives.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// Whirl over the last second (`None` if the run blew up).
    pub whirl: Option<rotor_model::WhirlSummary>,
    /// First contact time in s.
    pub first_contact: Option<f64>,
    /// Largest |F_c| over the last second in N.
    pub max_force_last_second: f64,
    /// Largest d5 over the last second in m.
    pub max_radial_last_second: f64,
    /// Time at which the state stopped being finite, if it did.
    pub blew_up_at: Option<f64>,
}
