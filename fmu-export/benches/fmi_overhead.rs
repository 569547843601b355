//! FMI overhead of the RotorContact FMU, called in-process through its C
//! API exactly as a master calls the packed shared library (issue 8):
//!
//! - `fmi_overhead/fmu_10us`: 100 communication steps of 10 µs (one truth
//!   sub-step each), each followed by `fmi2GetReal` of every real output;
//! - `fmi_overhead/direct_10us`: the same 100 sub-steps on
//!   `rotor_model::TruthIntegrator` with the outputs read directly (node
//!   motion, contact force, whirl angle).
//!
//! - `fmi_overhead/direct_all_outputs_10us`: the same, computing every
//!   output the FMU computes (all three node motions, Ω, φ, …) as the FMU's
//!   `write_outputs` does.
//!
//! (fmu − direct) / 100 is the FMI cost per communication step beyond the
//! model's own work; (fmu − direct_all_outputs) / 100 the cost of the FMI
//! layer alone, beyond computing the same outputs. All start at t = 0.7 s,
//! in contact.
//!
//! `fmu_paper_5s/fmu_1ms` is the FMU alone over the paper's 5 s at the
//! 1 ms communication step, with the outputs read at every step.
//!
//! `cargo bench -p fmu-export --bench fmi_overhead`

#![allow(unsafe_code)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Duration;

use common::Fmu;
use criterion::{Criterion, criterion_group, criterion_main};
use fmu_export::Var;
use fmu_export::capi::*;
use fmu_export::fmi2::model_description::Causality;
use fmu_export::fmi2::sys::*;
use rotor_model::{Rotor, TruthIntegrator, TruthSettings, presets};

const START: f64 = 0.7;
const H: f64 = 1e-5;
const BATCH: usize = 100;

fn real_outputs() -> Vec<u32> {
    Var::ALL
        .into_iter()
        .filter(|v| v.spec().causality == Causality::Output && *v != Var::contact)
        .map(|v| v.vr())
        .collect()
}

fn overhead(c: &mut Criterion) {
    let mut g = c.benchmark_group("fmi_overhead");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30);

    let fmu = Fmu::new("bench");
    fmu.init(0.0, None);
    let steps = (START / 1e-3).round() as usize;
    fmu.run(0.0, 1e-3, 0, steps);
    let vr = real_outputs();
    let mut out = vec![0.0; vr.len()];
    let mut k = 0usize;
    g.bench_function("fmu_10us", |b| {
        b.iter(|| {
            for _ in 0..BATCH {
                let t = START + k as f64 * H;
                let next = START + (k + 1) as f64 * H;
                let s = unsafe { fmi2DoStep(fmu.c, t, next - t, 1) };
                assert_eq!(s, fmi2Status::fmi2OK);
                let s = unsafe { fmi2GetReal(fmu.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
                assert_eq!(s, fmi2Status::fmi2OK);
                k += 1;
            }
            black_box(out[0])
        })
    });

    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut sim = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
    sim.advance_to(START);
    let node = rotor.config().contacts[0].node;
    let mut j = 0usize;
    g.bench_function("direct_10us", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for _ in 0..BATCH {
                sim.advance_to(START + (j + 1) as f64 * H);
                let m = sim.node_motion(node);
                let f = sim.contact_forces()[0];
                acc += m.y + m.x + f.fy + f.fx + sim.whirl_angle();
                j += 1;
            }
            black_box(acc)
        })
    });

    // The same sub-steps, computing every output the FMU computes (three
    // node motions, the contact force, Ω, φ, φ*) into a buffer, as
    // `RotorSim::write_outputs` does: (fmu − this) / 100 is the cost of the
    // FMI layer alone (state machine, argument checks, the variable store,
    // the step's snapshot and finiteness check, the handle registry).
    let mut sim = TruthIntegrator::new(&rotor, TruthSettings::default()).unwrap();
    sim.advance_to(START);
    let mut j = 0usize;
    let mut buf = [0.0; 16];
    g.bench_function("direct_all_outputs_10us", |b| {
        b.iter(|| {
            for _ in 0..BATCH {
                sim.advance_to(START + (j + 1) as f64 * H);
                let [s1, s2, m] = [2, 8, node].map(|n| sim.node_motion(n));
                let f = sim.contact_forces()[0];
                buf = [
                    s1.y,
                    s1.x,
                    s2.y,
                    s2.x,
                    m.y,
                    m.x,
                    m.vy,
                    m.vx,
                    f.radial,
                    f.fy,
                    f.fx,
                    f.normal,
                    sim.omega(),
                    sim.phi(),
                    sim.whirl_angle(),
                    f64::from(u8::from(f.in_contact)),
                ];
                black_box(&buf);
                j += 1;
            }
            black_box(buf[0])
        })
    });
    g.finish();
}

fn paper_run(c: &mut Criterion) {
    let mut g = c.benchmark_group("fmu_paper_5s");
    g.warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10);
    let vr = real_outputs();
    let mut out = vec![0.0; vr.len()];
    g.bench_function("fmu_1ms", |b| {
        b.iter(|| {
            let fmu = Fmu::new("paper");
            fmu.init(0.0, Some(5.0));
            for n in 0..5000 {
                let (t, next) = (n as f64 * 1e-3, (n + 1) as f64 * 1e-3);
                let s = unsafe { fmi2DoStep(fmu.c, t, next - t, 1) };
                assert_eq!(s, fmi2Status::fmi2OK);
                let s = unsafe { fmi2GetReal(fmu.c, vr.as_ptr(), vr.len(), out.as_mut_ptr()) };
                assert_eq!(s, fmi2Status::fmi2OK);
            }
            black_box(out[0])
        })
    });
    g.finish();
}

criterion_group!(benches, overhead, paper_run);
criterion_main!(benches);
