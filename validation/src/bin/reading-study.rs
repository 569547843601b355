//! Section 4 reading study: the eigenfrequency table next to "23.71 [1/s]",
//! and the 32 readings of Table 1 (E, k_b, rest or sag, slip form, step)
//! scored against the paper's five qualitative results, plus a μ scan of
//! the adopted reading. Prints Markdown.
//!
//! `cargo run --release -p validation --bin reading-study`

use rayon::prelude::*;
use rotor_model::{TruthSettings, presets};
use validation::{RegimeSettings, RunSummary, eigenfrequency_table, reading_grid, run_reading, run_regime_map, score};

fn whirl(s: &RunSummary) -> String {
    match (s.whirl, s.blew_up_at) {
        (_, Some(t)) => format!("blew up at {t:.3} s"),
        (Some(w), None) => format!(
            "{} / {:?}, {:.0} rad/s, contact {:.2}",
            w.whirl.as_str(),
            w.rub,
            w.rate,
            w.contact_fraction
        ),
        (None, None) => "—".into(),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("## First modes next to Section 4's 23.71 [1/s]\n");
    println!("| reading | mode 1 (rad/s) | mode 1 (Hz) | mode 2 (Hz) | vs 23.71 Hz |\n|---|---|---|---|---|");
    for r in eigenfrequency_table()? {
        println!(
            "| {} | {:.2} | {:.2} | {:.2} | {:+.1} % |",
            r.label,
            r.modes_rad_s[0],
            r.modes_hz[0],
            r.modes_hz[1],
            100.0 * r.diff_hz_vs_paper
        );
    }
    let start = std::time::Instant::now();
    let outcomes: Vec<_> = reading_grid()
        .into_par_iter()
        .map(run_reading)
        .collect::<Result<_, _>>()?;
    println!(
        "\n## Readings scored against the paper ({:.0} s)\n",
        start.elapsed().as_secs_f64()
    );
    println!(
        "| reading | score | μ = 0.2 | max |F| (kN) | μ = 0.5 | max |F| (kN) | max d5 at μ = 0.5 (mm) |\n|---|---|---|---|---|---|---|"
    );
    for o in &outcomes {
        let s = score(o);
        println!(
            "| {} | {}/5 | {} | {:.0} | {} | {:.0} | {:.1} |",
            o.reading.label(),
            s.count(),
            whirl(&o.forward),
            o.forward.max_force_last_second / 1e3,
            whirl(&o.backward),
            o.backward.max_force_last_second / 1e3,
            o.backward.max_radial_last_second * 1e3
        );
    }
    let mut scan = RegimeSettings::grid(16, 1);
    scan.k_s = vec![1.0];
    let map = run_regime_map(&presets::paper(), &TruthSettings::default(), &scan)?;
    println!(
        "\n## μ scan of the adopted reading (k_s = 1)\n\n| μ | whirl over the last second | max |F| (kN) | max d5 (mm) |\n|---|---|---|---|"
    );
    for c in &map.cells {
        println!(
            "| {:.2} | {} | {:.0} | {:.2} |",
            c.mu,
            whirl(&c.run),
            c.run.max_force_last_second / 1e3,
            c.run.max_radial_last_second * 1e3
        );
    }
    println!(
        "\n{} run-ups in {:.1} s on {} threads ({:.2} per second).",
        map.cells.len(),
        map.wall_time_s,
        map.threads,
        map.runs_per_second
    );
    Ok(())
}
