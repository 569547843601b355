//! Offline use: measurement CSV in, estimates out. The offline run equals
//! stepping the estimator directly, bit for bit; gaps are bridged by
//! predictions; bad files are rejected with the line number.

use ekf::scenario::truth_run;
use ekf::{
    ContactForceEstimator, EkfError, EstimatorSettings, StepStatus, StructuredFaer, estimates_to_csv,
    parse_measurements,
};
use rotor_model::{Rotor, TruthSettings, presets};

fn setup() -> (Rotor, EstimatorSettings, String, Vec<Vec<f64>>) {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let settings = EstimatorSettings::stabilised();
    // 0.7 s: through the first contact at 0.663 s.
    let run = truth_run(&rotor, TruthSettings::default(), &[2, 8], 1e-6, 1e-3, 0.7, 5).unwrap();
    let mut csv = String::from("time,y2,x2,y8,x8\n");
    for (k, z) in run.measurements.iter().enumerate() {
        let t = (k + 1) as f64 * 1e-3;
        csv.push_str(&format!("{t},{},{},{},{}\n", z[0], z[1], z[2], z[3]));
    }
    (rotor, settings, csv, run.measurements)
}

#[test]
fn offline_run_equals_direct_stepping() {
    let (rotor, settings, csv, zs) = setup();
    let mut offline = ContactForceEstimator::new(&rotor, settings.clone(), StructuredFaer::default()).unwrap();
    let records = parse_measurements(&csv, offline.channels()).unwrap();
    assert_eq!(records.len(), 700);
    let out = offline.run_offline(&records).unwrap();
    let mut direct = ContactForceEstimator::new(&rotor, settings, StructuredFaer::default()).unwrap();
    for (z, r) in zs.iter().zip(&out) {
        let status = direct.step(z).unwrap();
        assert_eq!(status, r.status);
        assert_eq!(direct.contact_estimates(), r.contacts);
    }
    assert_eq!(offline.filter().state(), direct.filter().state());
    assert!(
        out.iter().any(|r| r.contacts[0].in_contact),
        "the run reaches the contact"
    );
    let text = estimates_to_csv(&out);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time,status,nis,d5,contact5,ks5,mu5,Fy5,Fx5"));
    assert_eq!(lines.count(), 700);
}

#[test]
fn a_gap_is_bridged_by_a_prediction() {
    let (rotor, settings, csv, zs) = setup();
    // Drop the sample at t = 0.005 s (line 6 of the file).
    let with_gap: String = csv
        .lines()
        .enumerate()
        .filter(|(i, _)| *i != 5)
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    let mut offline = ContactForceEstimator::new(&rotor, settings.clone(), StructuredFaer::default()).unwrap();
    let records = parse_measurements(&with_gap, offline.channels()).unwrap();
    let out = offline.run_offline(&records[..10]).unwrap();
    let mut direct = ContactForceEstimator::new(&rotor, settings, StructuredFaer::default()).unwrap();
    for (k, z) in zs.iter().enumerate().take(11) {
        if k == 4 {
            assert_eq!(direct.predict().unwrap(), StepStatus::Predicted);
        } else {
            direct.step(z).unwrap();
        }
    }
    assert_eq!(offline.filter().state(), direct.filter().state());
    assert_eq!(out.len(), 10);
    assert!((out[4].time - 0.006).abs() < 1e-12);
    assert_eq!(offline.filter().stats().predictions, 11);
    assert_eq!(offline.filter().stats().updates, 10);
}

#[test]
fn times_off_the_grid_or_in_the_past_are_rejected_with_the_line() {
    let rotor = Rotor::new(presets::paper()).unwrap();
    let mut est =
        ContactForceEstimator::new(&rotor, EstimatorSettings::stabilised(), StructuredFaer::default()).unwrap();
    let text = "time,y2,x2,y8,x8\n0.001,0,0,0,0\n0.0025,0,0,0,0\n";
    let records = parse_measurements(text, est.channels()).unwrap();
    match est.run_offline(&records) {
        Err(EkfError::Csv { line: 3, reason }) => assert!(reason.contains("sampling grid"), "{reason}"),
        other => panic!("{other:?}"),
    }
    let text = "time,y2,x2,y8,x8\n0.001,0,0,0,0\n";
    let records = parse_measurements(text, est.channels()).unwrap();
    match est.run_offline(&records) {
        // The estimator is already at t = 1 ms from the first call.
        Err(EkfError::Csv { line: 2, reason }) => assert!(reason.contains("not after"), "{reason}"),
        other => panic!("{other:?}"),
    }
    let missing = "time,y2,x2,y8\n0.002,0,0,0\n";
    assert!(matches!(
        parse_measurements(missing, est.channels()),
        Err(EkfError::Csv { line: 1, .. })
    ));
}
