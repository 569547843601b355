//! The eigenfrequency table of the reading study (Section 4's 23.71 [1/s]).

#[test]
fn eigenfrequency_table_next_to_section_4() {
    let rows = validation::eigenfrequency_table().unwrap();
    assert_eq!(rows.len(), 4);
    // E = 190 GPa, printed k_b: 25.86 Hz; E = 190 GPa, k_b = 1e8: 23.68 Hz
    assert!((rows[0].modes_hz[0] - 25.855).abs() < 0.01, "{:?}", rows[0]);
    assert!((rows[1].modes_hz[0] - 23.68).abs() < 0.01, "{:?}", rows[1]);
    assert!(rows[1].diff_hz_vs_paper.abs() < 0.002);
    // as printed: 16.42 rad/s
    assert!((rows[2].modes_rad_s[0] - 16.42).abs() < 0.01, "{:?}", rows[2]);
    for r in &rows {
        assert!(r.modes_rad_s[1] > r.modes_rad_s[0]);
    }
}

/// The 32 readings are distinct and list their departures from the print.
#[test]
fn reading_grid_covers_every_factor() {
    let g = validation::reading_grid();
    assert_eq!(g.len(), 32);
    let printed: Vec<_> = g.iter().filter(|r| r.departures().is_empty()).collect();
    assert_eq!(
        printed.len(),
        4,
        "E as printed, k_b as printed, literal slip: rest/sag × 2 steps"
    );
}
