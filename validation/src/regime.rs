//! Whirl-regime map over (μ, k_s): which whirl and which kind of rub the
//! run-up of eq. (43) ends in, on a grid, in parallel (rayon).

use std::time::Instant;

use rayon::prelude::*;
use rotor_model::{ModelError, Rotor, RotorConfig, TruthIntegrator, TruthSettings, WhirlSummary};
use serde::Serialize;

use crate::{RunSummary, summarize_run_up};

/// Grid and run settings of the map.
#[derive(Debug, Clone, Serialize)]
pub struct RegimeSettings {
    /// Friction coefficients (linear grid on [0.05, 0.8] by default).
    pub mu: Vec<f64>,
    /// Stiffness prefactors (log grid on [0.1, 10] by default).
    pub k_s: Vec<f64>,
    /// Run length in s (default 5, eq. 43's scenario).
    pub duration: f64,
    /// Sampling of the whirl angle in s (default 1e-4).
    pub sample: f64,
}

impl RegimeSettings {
    /// An n_mu × n_ks grid over the ranges.
    pub fn grid(n_mu: usize, n_ks: usize) -> Self {
        let lin = |a: f64, b: f64, n: usize| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    if n == 1 {
                        a
                    } else {
                        a + (b - a) * i as f64 / (n - 1) as f64
                    }
                })
                .collect()
        };
        Self {
            mu: lin(0.05, 0.8, n_mu),
            k_s: lin(0.1f64.log10(), 10f64.log10(), n_ks)
                .into_iter()
                .map(|x| 10f64.powf(x))
                .collect(),
            duration: 5.0,
            sample: 1e-4,
        }
    }
}

/// One grid point.
#[derive(Debug, Clone, Serialize)]
pub struct RegimeCell {
    /// Friction coefficient.
    pub mu: f64,
    /// Stiffness prefactor.
    pub k_s: f64,
    /// The run's summary.
    pub run: RunSummary,
}

impl RegimeCell {
    /// The whirl summary of the last second, if the run stayed finite.
    pub fn whirl(&self) -> Option<WhirlSummary> {
        self.run.whirl
    }
}

/// The map and its cost.
#[derive(Debug, Clone, Serialize)]
pub struct RegimeMap {
    /// Cells, μ-major.
    pub cells: Vec<RegimeCell>,
    /// Wall time in s.
    pub wall_time_s: f64,
    /// Threads used.
    pub threads: usize,
    /// Runs per second of wall time.
    pub runs_per_second: f64,
}

/// Runs the map on the rayon pool.
pub fn run_regime_map(base: &RotorConfig, truth: &TruthSettings, s: &RegimeSettings) -> Result<RegimeMap, ModelError> {
    run_regime_map_with(base, truth, s, &|| {})
}

/// [`run_regime_map`] calling `tick` after each cell (a progress bar).
pub fn run_regime_map_with(
    base: &RotorConfig,
    truth: &TruthSettings,
    s: &RegimeSettings,
    tick: &(dyn Fn() + Sync),
) -> Result<RegimeMap, ModelError> {
    let points: Vec<(f64, f64)> = s.mu.iter().flat_map(|&m| s.k_s.iter().map(move |&k| (m, k))).collect();
    let start = Instant::now();
    // μ and k_s enter only the contact force, not the linear part: one
    // set-up (discretisation, block diagonalisation; ≈ 10 ms, 9 % of a 5 s
    // run-up) serves every cell, each running its own copy
    // (`shared_set_up_is_the_fresh_run_bit_for_bit`)
    let base_sim = TruthIntegrator::new(&Rotor::new(base.clone())?, truth.clone())?;
    let cells = points
        .par_iter()
        .map(|&(mu, k_s)| {
            let mut sim = base_sim.clone();
            sim.set_contact_parameters(0, k_s, mu)?;
            let run = summarize_run_up(sim, s.duration, s.sample);
            tick();
            Ok(RegimeCell { mu, k_s, run })
        })
        .collect::<Result<Vec<_>, ModelError>>()?;
    let wall = start.elapsed().as_secs_f64();
    Ok(RegimeMap {
        runs_per_second: cells.len() as f64 / wall,
        cells,
        wall_time_s: wall,
        threads: rayon::current_num_threads(),
    })
}
