//! Figures 3–6 of the paper and the whirl-regime map, as PNG (plotters,
//! bitmap back end, DejaVu Sans embedded through `ab_glyph` as in
//! `cosim_harness::plots`, so no system fonts are needed).
//!
//! - Figure 3a / 5a: φ = ∫Ω dt and φ* (the orbit angle of node 5,
//!   unwrapped) against time (truth; one per scenario).
//! - Figure 3b / 5b: d5 true and estimated with the clearance r0, around
//!   the first contact (one per scenario and estimator).
//! - Figure 4 / 6: F_cy (a) and F_cx (b), true and estimated, over the run
//!   and over the last 100 ms with contact (one per scenario and estimator).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::ValidationError;
use crate::cosim::ResultsTable;
use crate::regime::RegimeMap;

const TRUTH: RGBColor = RGBColor(31, 119, 180);
const ESTIMATE: RGBColor = RGBColor(214, 39, 40);
const CLEARANCE: RGBColor = RGBColor(90, 90, 90);

/// One line of a panel.
struct Series<'a> {
    label: &'a str,
    colour: RGBColor,
    width: u32,
    points: Vec<(f64, f64)>,
}

/// Finite range with 5 % margins.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + lo.abs()) {
        return (lo - 1.0, hi + 1.0);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

fn panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    series: &[Series],
) -> Result<(), String> {
    let in_x = |p: &&(f64, f64)| p.0 >= x_range.0 && p.0 <= x_range.1;
    let y_range = range(series.iter().flat_map(|s| s.points.iter().filter(in_x).map(|p| p.1)));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| e.to_string())?;
    for s in series {
        let (colour, width) = (s.colour, s.width);
        chart
            .draw_series(LineSeries::new(
                s.points
                    .iter()
                    .copied()
                    .filter(|p| p.0 >= x_range.0 && p.0 <= x_range.1),
                colour.stroke_width(width),
            ))
            .map_err(|e| e.to_string())?
            .label(s.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(width.max(2))));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws into an RGB buffer of `size` and writes it to `path` as PNG: with
/// a palette when the picture has at most 256 colours (plots do; a third of
/// the size of RGB), else as RGB.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<(), ValidationError> {
    cosim_harness::plots::register_font().map_err(err(path))?;
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw(&root).map_err(err(path))?;
        root.present().map_err(|x| err(path)(x.to_string()))?;
    }
    write_png(path, size, &buf)
}

/// Writes an RGB buffer as PNG (indexed if it has at most 256 colours).
pub fn write_png(path: &Path, size: (u32, u32), rgb: &[u8]) -> Result<(), ValidationError> {
    let mut palette: Vec<[u8; 3]> = Vec::new();
    let mut lookup = std::collections::HashMap::new();
    let mut indices = Vec::with_capacity(rgb.len() / 3);
    for px in rgb.chunks_exact(3) {
        let c = [px[0], px[1], px[2]];
        let i = *lookup.entry(c).or_insert_with(|| {
            palette.push(c);
            palette.len() - 1
        });
        if palette.len() > 256 {
            break;
        }
        indices.push(i as u8);
    }
    let file = std::fs::File::create(path).map_err(ValidationError::io(path))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    enc.set_compression(png::Compression::Best);
    let data: &[u8] = if palette.len() <= 256 {
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(palette.concat());
        &indices
    } else {
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        rgb
    };
    let e = |x: png::EncodingError| err(path)(x.to_string());
    let mut w = enc.write_header().map_err(e)?;
    w.write_image_data(data).map_err(e)?;
    w.finish().map_err(e)?;
    Ok(())
}

fn err(path: &Path) -> impl Fn(String) -> ValidationError + '_ {
    move |reason| ValidationError::Plot {
        path: path.to_owned(),
        reason,
    }
}

fn xy(t: &[f64], v: &[f64], scale: f64) -> Vec<(f64, f64)> {
    t.iter().zip(v).map(|(&t, &v)| (t, v * scale)).collect()
}

/// Figure 3a / 5a: φ and φ* against time, into `path`.
pub fn phase_figure(table: &ResultsTable, title: &str, path: &Path) -> Result<(), ValidationError> {
    let t = table.column("time")?;
    let phi = table.column("rotor.phi")?;
    let phis = table.column("rotor.phi_whirl")?;
    render(path, (900, 500), |root| {
        root.fill(&WHITE).map_err(|x| x.to_string())?;
        let x = (t[0], *t.last().unwrap_or(&1.0));
        panel(
            root,
            title,
            "t (s)",
            "angle (rad)",
            x,
            &[
                Series {
                    label: "φ = ∫Ω dt (shaft)",
                    colour: TRUTH,
                    width: 4,
                    points: xy(t, phi, 1.0),
                },
                Series {
                    label: "φ* (orbit of node 5)",
                    colour: ESTIMATE,
                    width: 2,
                    points: xy(t, phis, 1.0),
                },
            ],
        )?;
        Ok(())
    })
}

/// Figure 3b / 5b: d5 true and estimated with r0 over `window` (s), into `path`.
pub fn d5_figure(
    table: &ResultsTable,
    estimator: &str,
    clearance: f64,
    window: (f64, f64),
    title: &str,
    path: &Path,
) -> Result<(), ValidationError> {
    let t = table.column("time")?;
    let d5 = table.column("rotor.d5")?;
    let d5e = table.column(&format!("{estimator}.d5"))?;
    render(path, (900, 500), |root| {
        root.fill(&WHITE).map_err(|x| x.to_string())?;
        panel(
            root,
            title,
            "t (s)",
            "d5 (mm)",
            window,
            &[
                Series {
                    label: "d5 true (FMU)",
                    colour: TRUTH,
                    width: 4,
                    points: xy(t, d5, 1e3),
                },
                Series {
                    label: "d5 estimated",
                    colour: ESTIMATE,
                    width: 2,
                    points: xy(t, d5e, 1e3),
                },
                Series {
                    label: "clearance r0",
                    colour: CLEARANCE,
                    width: 2,
                    points: vec![(window.0, clearance * 1e3), (window.1, clearance * 1e3)],
                },
            ],
        )?;
        Ok(())
    })
}

/// Figure 4 / 6: F_cy and F_cx true and estimated, over the run (left) and
/// over `zoom` (right), into `path`.
pub fn force_figure(
    table: &ResultsTable,
    estimator: &str,
    zoom: (f64, f64),
    title: &str,
    path: &Path,
) -> Result<(), ValidationError> {
    let t = table.column("time")?;
    let cols = [
        (table.column("rotor.Fc_y")?, table.column(&format!("{estimator}.Fc_y"))?),
        (table.column("rotor.Fc_x")?, table.column(&format!("{estimator}.Fc_x"))?),
    ];
    render(path, (1000, 660), |root| {
        root.fill(&WHITE).map_err(|x| x.to_string())?;
        let (top, body) = root.split_vertically(36);
        top.draw(&Text::new(title, (10, 8), ("sans-serif", 22)))
            .map_err(|x| x.to_string())?;
        let areas = body.split_evenly((2, 2));
        let full = (t[0], *t.last().unwrap_or(&1.0));
        for (row, c) in ["y", "x"].iter().enumerate() {
            let (truth, est) = cols[row];
            for (col, (x, what)) in [(full, "whole run"), (zoom, "last 100 ms with contact")]
                .iter()
                .enumerate()
            {
                panel(
                    &areas[row * 2 + col],
                    &format!("({}) F_c{c}, {what}", if row == 0 { 'a' } else { 'b' }),
                    "t (s)",
                    &format!("F_c{c} (kN)"),
                    *x,
                    &[
                        Series {
                            label: "true (FMU)",
                            colour: TRUTH,
                            width: if col == 0 { 1 } else { 4 },
                            points: xy(t, truth, 1e-3),
                        },
                        Series {
                            label: "estimated",
                            colour: ESTIMATE,
                            width: if col == 0 { 1 } else { 2 },
                            points: xy(t, est, 1e-3),
                        },
                    ],
                )?;
            }
        }
        Ok(())
    })
}

/// A regime class of a map cell, with its colour.
pub fn regime_class(cell: &crate::RegimeCell) -> (&'static str, RGBColor) {
    use rotor_model::{Rub, Whirl};
    match (cell.run.blew_up_at, cell.run.whirl) {
        (Some(_), _) | (None, None) => ("blew up", RGBColor(0, 0, 0)),
        (None, Some(w)) => match (w.whirl, w.rub) {
            (Whirl::None, _) | (_, Rub::None) => ("no rub in the last second", RGBColor(220, 220, 220)),
            (Whirl::Forward, Rub::Partial) => ("forward, partial rub", RGBColor(158, 202, 225)),
            (Whirl::Forward, Rub::FullAnnular) => ("forward, full annular rub", RGBColor(33, 102, 172)),
            (Whirl::Backward, Rub::Partial) => ("backward, partial rub", RGBColor(252, 174, 145)),
            (Whirl::Backward, Rub::FullAnnular) => ("backward, full annular rub", RGBColor(178, 24, 43)),
        },
    }
}

/// The regime classes in legend order.
pub const REGIME_CLASSES: [&str; 6] = [
    "no rub in the last second",
    "forward, partial rub",
    "forward, full annular rub",
    "backward, partial rub",
    "backward, full annular rub",
    "blew up",
];

/// The whirl-regime map as a coloured grid over (μ, k_s), into `path`.
pub fn regime_figure(map: &RegimeMap, mu: &[f64], k_s: &[f64], path: &Path) -> Result<(), ValidationError> {
    render(path, (1000, 700), |root| {
        root.fill(&WHITE).map_err(|x| x.to_string())?;
        let (plot, legend) = root.split_horizontally(720);
        let (nm, nk) = (mu.len(), k_s.len());
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                format!("Whirl regime over the last second ({nm} × {nk} run-ups of eq. 43)"),
                ("sans-serif", 20),
            )
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f64..nm as f64 - 0.5, -0.5f64..nk as f64 - 0.5)
            .map_err(|x| x.to_string())?;
        let mu_l = mu.to_vec();
        let ks_l = k_s.to_vec();
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nm.min(12))
            .y_labels(nk.min(12))
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                mu_l.get(i).map_or(String::new(), |m| format!("{m:.2}"))
            })
            .y_label_formatter(&|y| {
                let i = y.floor() as usize;
                ks_l.get(i).map_or(String::new(), |k| format!("{k:.2}"))
            })
            .x_desc("μ (labels at cell centres)")
            .y_desc("k_s (log grid)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|x| x.to_string())?;
        for c in &map.cells {
            let i = mu.iter().position(|&m| m == c.mu).unwrap_or(0) as f64;
            let j = k_s.iter().position(|&k| k == c.k_s).unwrap_or(0) as f64;
            let (_, colour) = regime_class(c);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(i - 0.5, j - 0.5), (i + 0.5, j + 0.5)],
                    colour.filled(),
                )))
                .map_err(|x| x.to_string())?;
        }
        // Section 4's two points.
        for (m, label) in [(0.2, "μ = 0.2"), (0.5, "μ = 0.5")] {
            let fi = frac_index(mu, m);
            let fj = frac_index(k_s, 1.0);
            chart
                .draw_series(std::iter::once(Circle::new((fi, fj), 6, BLACK.stroke_width(2))))
                .map_err(|x| x.to_string())?;
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    (fi + 0.15, fj + 0.15),
                    ("sans-serif", 14),
                )))
                .map_err(|x| x.to_string())?;
        }
        for (k, name) in REGIME_CLASSES.iter().enumerate() {
            let y = 60 + 34 * k as i32;
            let colour = match *name {
                "no rub in the last second" => RGBColor(220, 220, 220),
                "forward, partial rub" => RGBColor(158, 202, 225),
                "forward, full annular rub" => RGBColor(33, 102, 172),
                "backward, partial rub" => RGBColor(252, 174, 145),
                "backward, full annular rub" => RGBColor(178, 24, 43),
                _ => RGBColor(0, 0, 0),
            };
            legend
                .draw(&Rectangle::new([(10, y), (34, y + 22)], colour.filled()))
                .map_err(|x| x.to_string())?;
            legend
                .draw(&Text::new(*name, (42, y + 3), ("sans-serif", 14)))
                .map_err(|x| x.to_string())?;
        }
        legend
            .draw(&Text::new(
                "○ Section 4's scenarios (k_s = 1)",
                (10, 60 + 34 * 6),
                ("sans-serif", 14),
            ))
            .map_err(|x| x.to_string())?;
        Ok(())
    })
}

/// Position of `v` on the cell axis of `grid` (cell centres at i),
/// interpolated (log-linearly if the grid is geometric).
fn frac_index(grid: &[f64], v: f64) -> f64 {
    if grid.len() < 2 {
        return 0.0;
    }
    let geometric = grid[0] > 0.0 && (grid[2.min(grid.len() - 1)] / grid[1] - grid[1] / grid[0]).abs() < 1e-9;
    let f = |x: f64| if geometric { x.ln() } else { x };
    let (a, b) = (f(grid[0]), f(grid[grid.len() - 1]));
    (f(v) - a) / (b - a) * (grid.len() - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_axis_positions() {
        let lin = [0.0, 0.5, 1.0];
        assert!((frac_index(&lin, 0.25) - 0.5).abs() < 1e-12);
        let geo = [0.1, 1.0, 10.0];
        assert!((frac_index(&geo, 1.0) - 1.0).abs() < 1e-12);
        assert!((frac_index(&geo, 10f64.sqrt()) - 1.5).abs() < 1e-12);
    }
}
