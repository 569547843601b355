//! The reduced validation of CI (`ReportSettings::quick`): one noise seed,
//! both Section 4 scenarios through the rotor FMU with every available
//! estimator, the robustness variants in the forward scenario, a 3 × 3
//! regime map and two readings. Checks properties of the results, not only
//! that files exist. Release mode: about a minute on 2 cores.
//!
//! `cargo test --release -p validation --test report_quick`

use std::path::Path;

use validation::{ReportSettings, Variant, generate};

/// Rows of a CSV file as string fields (quoted fields may hold commas).
fn csv(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows: Vec<Vec<String>> = text
        .lines()
        .map(|l| {
            let mut fields = vec![String::new()];
            let mut quoted = false;
            for c in l.chars() {
                match c {
                    '"' => quoted = !quoted,
                    ',' if !quoted => fields.push(String::new()),
                    _ => fields.last_mut().unwrap().push(c),
                }
            }
            fields
        })
        .collect();
    assert!(rows.len() > 1, "{}: no data rows", path.display());
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(
            r.len(),
            rows[0].len(),
            "{}: line {} has {} fields",
            path.display(),
            i + 1,
            r.len()
        );
    }
    rows
}

fn field<'a>(rows: &'a [Vec<String>], row: &'a [String], name: &str) -> &'a str {
    let i = rows[0]
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    &row[i]
}

#[test]
fn quick_report_reproduces_section_4_and_meets_the_forward_goal() {
    let out = std::env::temp_dir().join(format!("validation-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut s = ReportSettings::quick(&out);
    s.progress = false;
    let r = generate(&s).unwrap();

    // The scenarios through the FMU: forward whirl at μ = 0.2 with the first
    // contact at the resonance (Ω ≈ 160 rad/s at 0.66 s, first mode 162.45 rad/s).
    let fwd = r.scenarios.iter().find(|f| f.run_up.name == "forward").unwrap();
    assert_eq!(fwd.whirl.as_deref(), Some("forward"));
    let tc = fwd.first_contact_s.unwrap();
    assert!((0.6..0.72).contains(&tc), "first contact {tc}");
    let bwd = r.scenarios.iter().find(|f| f.run_up.name == "backward").unwrap();
    assert!(bwd.contact_samples > 0 && bwd.first_contact_s.is_some());

    // Table 2 of the stabilised estimator meets the goal in the forward
    // scenario; the paper's configuration does not, and is worse than it.
    let goal = |sc: &str, e: &str| r.goal.iter().find(|g| g.scenario == sc && g.estimator == e).unwrap();
    let st = goal("forward", "stabilised");
    assert!(st.met && st.median <= 5.0 && st.mean_5000 <= 8.0, "{st:?}");
    let pa = goal("forward", "paper");
    assert!(pa.median > st.median && !pa.met, "{pa:?}");
    // Every available estimator has a Table 2 row per scenario; an unavailable
    // one is named with a reason.
    for e in &r.estimators {
        let rows = r.table2.iter().filter(|t| t.estimator == e.name).count();
        match &e.kind {
            Some(_) => assert_eq!(rows, 2, "{}", e.name),
            None => assert!(rows == 0 && e.unavailable.as_ref().is_some_and(|w| !w.is_empty())),
        }
    }

    // A block given the FMU's model explicitly equals the nominal block bit
    // for bit, so the mismatch rows differ by the intended parameter only;
    // the direct truth integrator agrees with the FMU's truth.
    assert_eq!(r.explicit_model_check_n, vec![("forward".to_owned(), 0.0)]);
    let (_, d) = &r.truth_crosscheck_n[0];
    assert!(*d < 1e-9 * fwd.max_contact_force_n.unwrap(), "truth cross-check {d} N");
    // Robustness: every variant has a row; a 10 times larger σ_r costs accuracy.
    let rob = |v: Variant| {
        r.robustness
            .iter()
            .find(|x| x.scenario == "forward" && x.variant == v)
            .unwrap()
    };
    let nominal = rob(Variant::Nominal).figures[0].unwrap().0;
    assert!(rob(Variant::SigmaR(1e-5)).figures[0].unwrap().0 > nominal);
    for v in Variant::STUDY {
        assert!(rob(v).figures[0].is_some(), "{v:?}");
    }

    // The regime map: forward rub at μ = 0.05, backward at μ = 0.8 (k_s = 1).
    let map = csv(&out.join("tables/regime_map.csv"));
    let class = |mu: &str| {
        let row = map.iter().skip(1).find(|x| x[0] == mu && x[1] == "1").unwrap();
        field(&map, row, "whirl").to_owned()
    };
    assert_eq!(class("0.05"), "forward");
    assert_eq!(class("0.8"), "backward");
    assert!(r.map_runs_per_second > 0.0 && r.map_cells == 9);

    // Tables parse and agree with the summary; the paper's values are beside.
    let t2 = csv(&out.join("tables/table2.csv"));
    let row = t2
        .iter()
        .find(|x| x[0] == "forward" && x[1] == "stabilised" && x[2] == "median p_x")
        .unwrap();
    let v: f64 = field(&t2, row, "mean_over_seeds").parse().unwrap();
    assert!(v <= 5.0);
    assert_eq!(field(&t2, row, "paper"), "21.03");
    for name in [
        "eigenfrequencies",
        "readings",
        "scenarios",
        "runs",
        "contact_measures",
        "goal",
        "robustness",
    ] {
        csv(&out.join(format!("tables/{name}.csv")));
    }

    // REPORT.md links only to PNGs that exist, are PNGs and are small.
    let md = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    let mut pngs = 0;
    for part in md.split("](").skip(1) {
        let link = &part[..part.find(')').unwrap()];
        let bytes = std::fs::read(out.join(link)).unwrap_or_else(|e| panic!("{link}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{link}");
        assert!(bytes.len() < 200_000, "{link}: {} bytes", bytes.len());
        pngs += 1;
    }
    let available = r.estimators.iter().filter(|e| e.kind.is_some()).count();
    assert_eq!(
        pngs,
        2 * (1 + 2 * available) + 1,
        "φ per scenario, d5 and forces per estimator, the map"
    );
    assert!(md.contains("No reading gives all five") || md.contains("A reading gives all five"));
    let _ = std::fs::remove_dir_all(&out);
}
