//! Which reading of Table 1 reproduces the paper's Section 4?
//!
//! The factors (`issues show 6`, `docs/reading.md`): the unit of E, the
//! bearing stiffness k_b, whether the run starts from rest or from the
//! static sag, the slip-velocity form and the truth integrator's step. Each
//! reading runs the run-up of eq. (43) at μ = 0.2 and μ = 0.5 (k_s = 1) and
//! is scored against the paper's qualitative results:
//!
//! 1. forward whirl at μ = 0.2 over the last second;
//! 2. backward whirl at μ = 0.5 over the last second;
//! 3. both remain in contact to 5 s (a whirl in the last second, in both);
//! 4. the first contact comes from the resonance peak: not at rest, and at a
//!    speed within ±30 % of the first natural frequency;
//! 5. the backward whirl's contact force is more than four times the
//!    forward one (largest |F_c| over the last second).

use rotor_model::{InitialCondition, ModelError, Rotor, SlipVelocity, Table1Reading, TruthSettings, Whirl, presets};
use serde::Serialize;

use crate::{RunSummary, run_up_summary};

/// One reading of Table 1 and of the model details.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reading {
    /// Unit of E.
    pub e: Table1Reading,
    /// Bearing stiffness in N/m (printed: 10 × 10⁸).
    pub bearing_stiffness: f64,
    /// Start from the static gravity sag instead of rest.
    pub from_sag: bool,
    /// Slip-velocity form.
    pub slip: SlipVelocity,
    /// Truth step in s.
    pub step: f64,
}

impl Reading {
    /// The reading the project adopts: `rotor_model::presets::paper()` (E =
    /// 190 GPa, printed k_b, from rest, geometric slip, 10 µs), the FMU's.
    pub fn adopted() -> Self {
        Self {
            e: Table1Reading::Steel,
            bearing_stiffness: 1e9,
            from_sag: false,
            slip: SlipVelocity::Geometric,
            step: 1e-5,
        }
    }

    /// The rotor of this reading with the given friction coefficient.
    pub fn rotor(&self, mu: f64) -> Result<Rotor, ModelError> {
        let mut cfg = presets::paper_with(self.e);
        for b in &mut cfg.bearings {
            b.stiffness = self.bearing_stiffness;
        }
        cfg.contacts[0].friction = mu;
        cfg.contacts[0].stiffness_factor = 1.0;
        cfg.contacts[0].slip_velocity = self.slip;
        Rotor::new(cfg)
    }

    /// The truth settings of this reading.
    pub fn truth(&self) -> TruthSettings {
        TruthSettings {
            step: self.step,
            initial: if self.from_sag {
                InitialCondition::StaticSag
            } else {
                InitialCondition::Rest
            },
            ..Default::default()
        }
    }

    /// Departures from the printed text: E = 190 GPa, k_b ≠ 10⁹, and the
    /// geometric slip velocity (the printed eq. 8 is the literal form).
    pub fn departures(&self) -> Vec<&'static str> {
        let mut d = Vec::new();
        if self.e == Table1Reading::Steel {
            d.push("E = 190 GPa");
        }
        if self.bearing_stiffness != 1e9 {
            d.push("k_b = 1e8 N/m");
        }
        if self.slip == SlipVelocity::Geometric {
            d.push("geometric slip velocity");
        }
        d
    }

    /// A short label.
    pub fn label(&self) -> String {
        format!(
            "E {} · k_b {:.0e} · {} · {} slip · h {} µs",
            match self.e {
                Table1Reading::Steel => "190 GPa",
                Table1Reading::AsPrinted => "1.9 GPa",
            },
            self.bearing_stiffness,
            if self.from_sag { "from sag" } else { "from rest" },
            match self.slip {
                SlipVelocity::Geometric => "geometric",
                SlipVelocity::Literal => "literal",
            },
            self.step * 1e6
        )
    }
}

/// Every combination of the factors: 2 × 2 × 2 × 2 × 2 = 32 readings.
pub fn reading_grid() -> Vec<Reading> {
    let mut v = Vec::new();
    for e in [Table1Reading::Steel, Table1Reading::AsPrinted] {
        for bearing_stiffness in [1e9, 1e8] {
            for from_sag in [false, true] {
                for slip in [SlipVelocity::Geometric, SlipVelocity::Literal] {
                    for step in [1e-5, 5e-6] {
                        v.push(Reading {
                            e,
                            bearing_stiffness,
                            from_sag,
                            slip,
                            step,
                        });
                    }
                }
            }
        }
    }
    v
}

/// The two runs of one reading.
#[derive(Debug, Clone, Serialize)]
pub struct ReadingOutcome {
    /// The reading.
    pub reading: Reading,
    /// First undamped mode in Hz.
    pub first_mode_hz: f64,
    /// μ = 0.2.
    pub forward: RunSummary,
    /// μ = 0.5.
    pub backward: RunSummary,
}

/// Runs one reading (two 5 s run-ups, sampled every 0.1 ms).
pub fn run_reading(reading: Reading) -> Result<ReadingOutcome, ModelError> {
    let fwd = reading.rotor(0.2)?;
    let first_mode_hz = fwd.natural_frequencies()?[0] / (2.0 * std::f64::consts::PI);
    let forward = run_up_summary(&fwd, reading.truth(), 5.0, 1e-4)?;
    let backward = run_up_summary(&reading.rotor(0.5)?, reading.truth(), 5.0, 1e-4)?;
    Ok(ReadingOutcome {
        reading,
        first_mode_hz,
        forward,
        backward,
    })
}

/// The paper's five qualitative results, checked on one outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PaperCriteria {
    /// Forward whirl at μ = 0.2.
    pub forward_at_0_2: bool,
    /// Backward whirl at μ = 0.5.
    pub backward_at_0_5: bool,
    /// Both still rub in the last second.
    pub both_remain: bool,
    /// First contact from the resonance peak (both runs).
    pub contact_from_resonance: bool,
    /// Backward force more than four times the forward one.
    pub backward_force_over_4x: bool,
}

impl PaperCriteria {
    /// How many of the five hold.
    pub fn count(&self) -> usize {
        [
            self.forward_at_0_2,
            self.backward_at_0_5,
            self.both_remain,
            self.contact_from_resonance,
            self.backward_force_over_4x,
        ]
        .iter()
        .filter(|&&b| b)
        .count()
    }
}

/// Scores an outcome against the paper (module docs).
pub fn score(o: &ReadingOutcome) -> PaperCriteria {
    let whirl = |s: &RunSummary| s.whirl.map(|w| w.whirl);
    let first_mode = o.first_mode_hz * 2.0 * std::f64::consts::PI;
    let speed = rotor_model::SpeedProfile::default();
    let from_resonance = |s: &RunSummary| match s.first_contact {
        Some(t) if t > 0.05 => {
            let w = speed.omega(t);
            (0.7 * first_mode..=1.3 * first_mode).contains(&w)
        }
        _ => false,
    };
    let finite = o.forward.blew_up_at.is_none() && o.backward.blew_up_at.is_none();
    PaperCriteria {
        forward_at_0_2: whirl(&o.forward) == Some(Whirl::Forward),
        backward_at_0_5: whirl(&o.backward) == Some(Whirl::Backward),
        both_remain: matches!(whirl(&o.forward), Some(Whirl::Forward | Whirl::Backward))
            && matches!(whirl(&o.backward), Some(Whirl::Forward | Whirl::Backward)),
        contact_from_resonance: from_resonance(&o.forward) && from_resonance(&o.backward),
        backward_force_over_4x: finite
            && o.forward.max_force_last_second > 0.0
            && o.backward.max_force_last_second > 4.0 * o.forward.max_force_last_second,
    }
}

/// One row of the eigenfrequency comparison with Section 4's "23.71 [1/s]".
#[derive(Debug, Clone, Serialize)]
pub struct EigenRow {
    /// Which reading.
    pub label: String,
    /// First two distinct undamped modes in rad/s.
    pub modes_rad_s: [f64; 2],
    /// The same in Hz.
    pub modes_hz: [f64; 2],
    /// Relative difference of the first mode in Hz from 23.71.
    pub diff_hz_vs_paper: f64,
}

/// The first modes for both readings of E and both of k_b.
pub fn eigenfrequency_table() -> Result<Vec<EigenRow>, ModelError> {
    let mut rows = Vec::new();
    for e in [Table1Reading::Steel, Table1Reading::AsPrinted] {
        for kb in [1e9, 1e8] {
            let r = Reading {
                e,
                bearing_stiffness: kb,
                from_sag: false,
                slip: SlipVelocity::Geometric,
                step: 1e-5,
            };
            let w = r.rotor(0.2)?.natural_frequencies()?;
            // modes come in pairs (two planes)
            let modes = [w[0], w[2]];
            let hz = modes.map(|x| x / (2.0 * std::f64::consts::PI));
            rows.push(EigenRow {
                label: format!(
                    "E = {}, k_b = {kb:.0e} N/m",
                    if e == Table1Reading::Steel {
                        "190 GPa"
                    } else {
                        "1.9 GPa (printed)"
                    }
                ),
                modes_rad_s: modes,
                modes_hz: hz,
                diff_hz_vs_paper: hz[0] / 23.71 - 1.0,
            });
        }
    }
    Ok(rows)
}
