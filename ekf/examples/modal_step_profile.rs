//! Profile target of the estimator step in contact (issue 8): runs the
//! forward-whirl record untimed to sample 700, then repeats the steps
//! 700..1000 `REPEAT` times (restarting from a saved estimator), for a
//! profiler (`perf record`, `valgrind --tool=callgrind`).
//!
//! ```text
//! cargo build --release -p ekf --example modal_step_profile
//! perf record -g target/release/examples/modal_step_profile <paper|stabilised> <physical|modal> [repeat]
//! valgrind --tool=callgrind --toggle-collect='*contact_steps*' \
//!     target/release/examples/modal_step_profile paper modal 1
//! ```
//!
//! Under callgrind the instruction count of the 300 steps is exact and
//! independent of the machine's load (valgrind has no AVX-512, so the
//! `pulp` kernels run their AVX2 versions).

use ekf::scenario::truth_run;
use ekf::{Backend, ContactForceEstimator, Coordinates, EstimatorSettings, ModalBackend, StructuredFaer};
use rotor_model::{Rotor, TruthSettings, presets};

fn run<B: Backend + Default>(
    rotor: &Rotor,
    settings: EstimatorSettings,
    repeat: usize,
) -> Result<(), Box<dyn std::error::Error>> {
    let run = truth_run(rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 1.0, 1)?;
    let mut steps = 0usize;
    let start = std::time::Instant::now();
    let mut timed = std::time::Duration::ZERO;
    for _ in 0..repeat {
        let mut est = ContactForceEstimator::new(rotor, settings.clone(), B::default())?;
        for z in &run.measurements[..700] {
            est.step(z)?;
        }
        let t0 = std::time::Instant::now();
        steps += contact_steps(&mut est, &run.measurements[700..])?;
        timed += t0.elapsed();
    }
    println!(
        "{} steps in contact: {:.2} µs per step (wall {:.2} s in all)",
        steps,
        timed.as_secs_f64() / steps as f64 * 1e6,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The timed steps, a function of its own for
/// `valgrind --tool=callgrind --toggle-collect=*contact_steps*`.
#[inline(never)]
fn contact_steps<B: Backend>(est: &mut ContactForceEstimator<B>, zs: &[Vec<f64>]) -> Result<usize, ekf::EkfError> {
    for z in zs {
        std::hint::black_box(est.step(z)?);
    }
    Ok(zs.len())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut settings = match args.first().map(String::as_str) {
        Some("stabilised") => EstimatorSettings::stabilised(),
        _ => EstimatorSettings::paper(),
    };
    let modal = args.get(1).map(String::as_str) != Some("physical");
    let repeat = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(5);
    let rotor = Rotor::new(presets::paper())?;
    if modal {
        settings.coordinates = Coordinates::Modal;
        run::<ModalBackend>(&rotor, settings, repeat)
    } else {
        run::<StructuredFaer>(&rotor, settings, repeat)
    }
}
