//! Issue 7: Table 2 (eqs. 44–45) per estimator kind over noise seeds, from
//! the `summary.json` of a harness run with one estimator block per kind
//! and seed (`cosim-harness/scenarios/paper-forward-seeds.toml`,
//! `paper-backward-seeds.toml`). For each kind: the median over the seeds
//! of each of Table 2's figures, the range of the median p_x over the
//! seeds, the change of the medians against `stabilised`, and the solver
//! fallbacks.
//!
//! ```text
//! target/release/rotorsim run cosim-harness/scenarios/paper-forward-seeds.toml --out OUT
//! cargo run --release -p ekf --example mhe_table2 -- OUT/summary.json
//! ```

use std::collections::BTreeMap;

use serde_json::Value;

const FIGURES: [&str; 8] = [
    "mean_px",
    "mean_py",
    "median_px",
    "median_py",
    "mean_px_5000",
    "mean_py_5000",
    "median_px_5000",
    "median_py_5000",
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    for path in std::env::args().skip(1) {
        let text = std::fs::read_to_string(&path).expect("summary.json");
        let json: Value = serde_json::from_str(&text).expect("JSON");
        println!("{path} ({}):", json["scenario"].as_str().unwrap_or("?"));
        let mut by_kind: BTreeMap<String, Vec<&Value>> = BTreeMap::new();
        for e in json["estimators"].as_object().expect("estimators").values() {
            by_kind
                .entry(e["kind"].as_str().unwrap().to_owned())
                .or_default()
                .push(e);
        }
        println!(
            "| kind | seeds | {} | median p_x range | diverged | solver fallbacks |",
            FIGURES.join(" | ")
        );
        let mut medians: BTreeMap<String, [f64; 8]> = BTreeMap::new();
        for (kind, blocks) in &by_kind {
            let fig: Vec<f64> = FIGURES
                .iter()
                .map(|f| median(blocks.iter().filter_map(|b| b[*f].as_f64()).collect()))
                .collect();
            let px: Vec<f64> = blocks.iter().filter_map(|b| b["median_px"].as_f64()).collect();
            let (lo, hi) = px
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
            let diverged = blocks.iter().filter(|b| b["diverged"].as_bool() == Some(true)).count();
            let fallbacks: Option<u64> = blocks.iter().map(|b| b["solver_fallbacks"].as_u64()).sum();
            println!(
                "| {kind} | {} | {} | {lo:.3}–{hi:.3} | {diverged} | {} |",
                blocks.len(),
                fig.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" | "),
                fallbacks.map_or("–".to_owned(), |f| f.to_string())
            );
            medians.insert(kind.clone(), fig.try_into().unwrap());
        }
        if let Some(base) = medians.get("stabilised") {
            for (kind, fig) in &medians {
                if kind == "stabilised" {
                    continue;
                }
                let change: Vec<String> = [2, 3, 6, 7]
                    .iter()
                    .map(|&i| format!("{} {:+.1} %", FIGURES[i], (fig[i] / base[i] - 1.0) * 100.0))
                    .collect();
                println!("{kind} vs stabilised (medians over seeds): {}", change.join(", "));
            }
        }
        println!();
    }
}
