//! PNG plots of a run (plotters, bitmap back end): the orbit of node 5, d5
//! with the clearance, and the true against the estimated contact force.
//!
//! Text is drawn with DejaVu Sans, embedded from the `dejavu` crate (font
//! licence: Bitstream Vera / DejaVu, permissive) through plotters'
//! `ab_glyph` back end, so the plots need no system fonts.

use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::HarnessError;
use crate::estimator::Estimate;
use crate::output::OutputDir;

/// At most this many samples per trace are kept (evenly strided), so a
/// long run's plots cost bounded memory.
pub const MAX_POINTS: u64 = 50_000;

const SIZE: (u32, u32) = (1200, 800);

/// The sampled signals to plot.
#[derive(Debug, Clone, Default)]
pub struct Traces {
    t: Vec<f64>,
    y5: Vec<f64>,
    x5: Vec<f64>,
    d5: Vec<f64>,
    fc_y: Vec<f64>,
    fc_x: Vec<f64>,
    estimators: Vec<(String, Vec<Estimate>)>,
}

impl Traces {
    /// Empty traces for the named estimators.
    pub fn new(estimators: &[String]) -> Self {
        Self {
            estimators: estimators.iter().map(|n| (n.clone(), Vec::new())).collect(),
            ..Self::default()
        }
    }

    /// Adds one sample.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        t: f64,
        y5: f64,
        x5: f64,
        d5: f64,
        fc_y: f64,
        fc_x: f64,
        estimates: impl Iterator<Item = Estimate>,
    ) {
        self.t.push(t);
        self.y5.push(y5);
        self.x5.push(x5);
        self.d5.push(d5);
        self.fc_y.push(fc_y);
        self.fc_x.push(fc_x);
        for ((_, v), e) in self.estimators.iter_mut().zip(estimates) {
            v.push(e);
        }
    }
}

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" font, once
/// per process (every plot of the workspace draws its text with it).
///
/// # Errors
/// A message if the embedded font does not parse.
pub fn register_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font is invalid".to_owned())
        })
        .clone()
}

const ESTIMATE_COLOURS: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
];

/// Finite range of `values` with 5 % margins; `fallback` if there is none.
fn range(values: impl Iterator<Item = f64>, fallback: (f64, f64)) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return fallback;
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        return (lo - 1.0, hi + 1.0);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

fn err(path: &std::path::Path) -> impl Fn(String) -> HarnessError + '_ {
    move |reason| HarnessError::Plot {
        path: path.to_owned(),
        reason,
    }
}

/// Draws the four PNGs into `out` (temporary names, then renamed) and
/// returns their names. `r0` is the clearance in m.
pub fn draw(out: &mut OutputDir, tr: &Traces, r0: f64) -> Result<Vec<String>, HarnessError> {
    register_font().map_err(err(out.path()))?;
    let mut names = Vec::new();
    if tr.t.is_empty() {
        return Ok(names);
    }
    // Orbit of node 5, mm.
    {
        let name = "orbit.png";
        let path = out.partial(name);
        let e = err(&path);
        let mm = |v: &f64| v * 1e3;
        let rmax = tr
            .y5
            .iter()
            .chain(&tr.x5)
            .filter(|v| v.is_finite())
            .fold(r0 * 1e3, |m, v| m.max(v.abs() * 1e3))
            * 1.1;
        let rmax = if rmax.is_finite() && rmax > 0.0 { rmax } else { 1.0 };
        let root = BitMapBackend::new(&path, (SIZE.1, SIZE.1)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Orbit of node 5 (x5, y5) and the clearance r0", ("sans-serif", 24))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(-rmax..rmax, -rmax..rmax)
            .map_err(|x| e(x.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("x5 [mm]")
            .y_desc("y5 [mm] (+y: gravity)")
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        if r0.is_finite() {
            let circle: Vec<(f64, f64)> = (0..=360)
                .map(|i| {
                    let a = f64::from(i).to_radians();
                    (r0 * 1e3 * a.cos(), r0 * 1e3 * a.sin())
                })
                .collect();
            chart
                .draw_series(LineSeries::new(circle, BLACK.stroke_width(2)))
                .map_err(|x| e(x.to_string()))?
                .label("clearance r0")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        }
        chart
            .draw_series(LineSeries::new(
                tr.x5.iter().map(mm).zip(tr.y5.iter().map(mm)),
                BLUE.stroke_width(1),
            ))
            .map_err(|x| e(x.to_string()))?
            .label("orbit")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        root.present().map_err(|x| e(x.to_string()))?;
        drop(chart);
        drop(root);
        out.commit(name)?;
        names.push(name.to_owned());
    }
    let t_range = (tr.t[0], *tr.t.last().expect("not empty"));
    let t_range = if t_range.1 > t_range.0 {
        t_range
    } else {
        (t_range.0, t_range.0 + 1.0)
    };
    // d5 with the clearance, mm.
    let d5_est: Vec<(&str, Vec<f64>)> = tr
        .estimators
        .iter()
        .map(|(n, v)| (n.as_str(), v.iter().map(|e| e.d5 * 1e3).collect()))
        .collect();
    let truth_mm: Vec<f64> = tr.d5.iter().map(|v| v * 1e3).collect();
    let (lo, hi) = range(truth_mm.iter().copied().chain([0.0, r0 * 1e3]), (0.0, 2.0));
    time_plot(
        out,
        "d5.png",
        "Radial displacement d5 of node 5, true and estimated, and the clearance r0",
        "d5 [mm]",
        &tr.t,
        t_range,
        (lo, hi * 1.1),
        &truth_mm,
        &d5_est,
        r0.is_finite().then_some(r0 * 1e3),
        &mut names,
    )?;
    // Forces, kN.
    for (name, label, truth, pick) in [
        (
            "force_y.png",
            "F_cy",
            &tr.fc_y,
            (|e: &Estimate| e.fc_y) as fn(&Estimate) -> f64,
        ),
        (
            "force_x.png",
            "F_cx",
            &tr.fc_x,
            (|e: &Estimate| e.fc_x) as fn(&Estimate) -> f64,
        ),
    ] {
        let truth_kn: Vec<f64> = truth.iter().map(|v| v * 1e-3).collect();
        let est: Vec<(&str, Vec<f64>)> = tr
            .estimators
            .iter()
            .map(|(n, v)| (n.as_str(), v.iter().map(|e| pick(e) * 1e-3).collect()))
            .collect();
        // The range follows the truth (an estimator that diverges would
        // otherwise flatten it); estimates outside are clipped.
        let (lo, hi) = range(truth_kn.iter().copied().chain([0.0]), (-1.0, 1.0));
        let span = (hi - lo).max(1e-9);
        time_plot(
            out,
            name,
            &format!("Contact force {label} on the rotor, true and estimated (eq. 42)"),
            &format!("{label} [kN]"),
            &tr.t,
            t_range,
            (lo - 0.25 * span, hi + 0.25 * span),
            &truth_kn,
            &est,
            None,
            &mut names,
        )?;
    }
    Ok(names)
}

#[allow(clippy::too_many_arguments)]
fn time_plot(
    out: &mut OutputDir,
    name: &str,
    caption: &str,
    y_desc: &str,
    t: &[f64],
    t_range: (f64, f64),
    y_range: (f64, f64),
    truth: &[f64],
    estimates: &[(&str, Vec<f64>)],
    line: Option<f64>,
    names: &mut Vec<String>,
) -> Result<(), HarnessError> {
    let path = out.partial(name);
    let e = err(&path);
    {
        let root = BitMapBackend::new(&path, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(t_range.0..t_range.1, y_range.0..y_range.1)
            .map_err(|x| e(x.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(y_desc)
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        let clip = |v: f64| {
            if v.is_finite() {
                v.clamp(y_range.0, y_range.1)
            } else {
                y_range.1
            }
        };
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(truth.iter().map(|&v| clip(v))),
                BLUE.stroke_width(2),
            ))
            .map_err(|x| e(x.to_string()))?
            .label("true (FMU)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        for (k, (label, v)) in estimates.iter().enumerate() {
            let c = ESTIMATE_COLOURS[k % ESTIMATE_COLOURS.len()];
            chart
                .draw_series(LineSeries::new(t.iter().copied().zip(v.iter().map(|&v| clip(v))), c))
                .map_err(|x| e(x.to_string()))?
                .label(format!("estimated: {label}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        if let Some(level) = line {
            chart
                .draw_series(LineSeries::new(
                    [(t_range.0, level), (t_range.1, level)],
                    BLACK.stroke_width(2),
                ))
                .map_err(|x| e(x.to_string()))?
                .label("clearance r0")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(|x| e(x.to_string()))?;
        root.present().map_err(|x| e(x.to_string()))?;
    }
    out.commit(name)?;
    names.push(name.to_owned());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_ignore_non_finite_values_and_pad() {
        assert_eq!(range([f64::NAN, f64::INFINITY].into_iter(), (-1.0, 1.0)), (-1.0, 1.0));
        let (lo, hi) = range([0.0, 10.0, f64::NAN].into_iter(), (0.0, 1.0));
        assert_eq!((lo, hi), (-0.5, 10.5));
        assert_eq!(range([3.0, 3.0].into_iter(), (0.0, 1.0)), (2.0, 4.0));
    }

    #[test]
    fn draws_four_pngs_with_text() {
        let tmp = tempfile::tempdir().unwrap();
        let mut out = OutputDir::create(tmp.path()).unwrap();
        let mut tr = Traces::new(&["est".to_owned()]);
        for k in 0..500 {
            let t = k as f64 * 1e-3;
            let a = 30.0 * t;
            let d = 1.6e-3;
            let est = Estimate {
                fc_y: 900.0 * a.sin(),
                fc_x: 900.0 * a.cos(),
                d5: d,
                contact: true,
                k_s: 1.0,
                mu: 0.2,
            };
            tr.push(
                t,
                d * a.sin(),
                d * a.cos(),
                d,
                1000.0 * a.sin(),
                1000.0 * a.cos(),
                [est].into_iter(),
            );
        }
        let names = draw(&mut out, &tr, 1.55e-3).unwrap();
        assert_eq!(names, ["orbit.png", "d5.png", "force_y.png", "force_x.png"]);
        for n in &names {
            let bytes = std::fs::read(tmp.path().join(n)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{n}");
            assert!(bytes.len() > 10_000, "{n}: {} bytes", bytes.len());
        }
    }
}
