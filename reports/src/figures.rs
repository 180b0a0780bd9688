//! The figures, drawn with plotters into a PNG (for the page and the README) and an SVG (to zoom
//! and to print) each. Every figure is a function of [`Data`] alone; colours are fixed per
//! algorithm, strategy and space so that the figures of one report agree.

use crate::data::{ChoiceRow, Data, ErrorRow};
use crate::stats::mean_std;
use crate::ReportError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// One figure of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name without extension: `{stem}.png` and `{stem}.svg` are written.
    pub stem: String,
    pub title: String,
    pub caption: String,
}

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

const FONT: &str = "sans-serif";

/// The ground truth of the paper's task hierarchy (its figure 2): the procedural space that
/// solves each complex space.
pub const GROUND_TRUTH: [(&str, &str, &str); 5] = [
    ("omega1", "omega0", "omega0"),
    ("omega2", "omega0", "omega0"),
    ("omega3", "omega1", "omega2"),
    ("omega4", "omega1", "omega2"),
    ("omega5", "omega4", "omega0"),
];

/// A drawing error (plotters') as the message of a [`ReportError::Draw`], in its Debug form.
fn debug_message<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Draws a figure into both files with the same drawing code.
macro_rules! save_both {
    ($out:expr, $stem:expr, $size:expr, $draw:expr) => {{
        let out: &Path = $out;
        let stem: &str = $stem;
        let png = out.join(format!("{stem}.png"));
        let svg = out.join(format!("{stem}.svg"));
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            root.fill(&WHITE)
                .map_err(debug_message)
                .and_then(|()| ($draw)(&root))
                .and_then(|()| root.present().map_err(debug_message))
                .map_err(|message| ReportError::Draw {
                    file: png.clone(),
                    message,
                })?;
        }
        {
            let root = SVGBackend::new(&svg, $size).into_drawing_area();
            root.fill(&WHITE)
                .map_err(debug_message)
                .and_then(|()| ($draw)(&root))
                .and_then(|()| root.present().map_err(debug_message))
                .map_err(|message| ReportError::Draw {
                    file: svg.clone(),
                    message,
                })?;
        }
    }};
}

/// (rows, columns) of a grid of n panels.
fn grid(n: usize) -> (usize, usize) {
    match n {
        0 | 1 => (1, 1),
        2 | 3 => (1, n),
        4 => (2, 2),
        _ => (n.div_ceil(3), 3),
    }
}

/// Width in pixels of the legend strip on a figure's right.
const LEGEND: u32 = 250;

/// Splits off a legend strip on the right of `root`, draws `items` in it (a line sample, or a
/// square for bars) and returns the area left for the panels: one legend for every panel, since
/// colours are the same in all of them.
fn with_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    items: &[(String, RGBColor)],
    bars: bool,
) -> Result<DrawingArea<DB, Shift>, String> {
    let (w, _) = root.dim_in_pixel();
    let (main, strip) = root.split_horizontally(w.saturating_sub(LEGEND));
    for (k, (name, col)) in items.iter().enumerate() {
        let y = 40 + 24 * k as i32;
        if bars {
            strip
                .draw(&Rectangle::new([(8, y - 6), (22, y + 6)], col.filled()))
                .map_err(debug_message)?;
        } else {
            strip
                .draw(&PathElement::new(
                    vec![(4, y), (26, y)],
                    col.stroke_width(3),
                ))
                .map_err(debug_message)?;
        }
        strip
            .draw(&Text::new(name.clone(), (34, y - 7), (FONT, 14)))
            .map_err(debug_message)?;
    }
    Ok(main)
}

/// Tick labels of a log axis: 5, 1, 0.1, 0.05, 0.002.
fn log_label(y: &f64) -> String {
    if *y >= 1.0 {
        format!("{y:.0}")
    } else {
        let d = (-y.log10()).ceil().clamp(0.0, 9.0) as usize;
        format!("{y:.d$}")
    }
}

/// A curve: an algorithm's mean and standard deviation over runs at each evaluation.
struct Curve {
    name: String,
    color: RGBColor,
    /// (iteration, mean, std)
    points: Vec<(f64, f64, f64)>,
}

fn curves(rows: &[ErrorRow], algorithms: &[String], space: &str) -> Vec<Curve> {
    algorithms
        .iter()
        .enumerate()
        .filter_map(|(i, a)| {
            let mut by_it: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
            for r in rows
                .iter()
                .filter(|r| &r.algorithm == a && r.space == space)
            {
                by_it.entry(r.iteration).or_default().push(r.error);
            }
            if by_it.is_empty() {
                return None;
            }
            let points = by_it
                .into_iter()
                .map(|(it, v)| {
                    let (m, s) = mean_std(&v);
                    (it as f64, m, s)
                })
                .collect();
            Some(Curve {
                name: a.clone(),
                color: color(i),
                points,
            })
        })
        .collect()
}

fn draw_curves<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    curves: &[Curve],
    y_desc: &str,
    font: u32,
) -> Result<(), String> {
    let x_max = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(1.0, f64::max);
    let values = curves
        .iter()
        .flat_map(|c| c.points.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2, p.1]));
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values {
        if v > 0.0 {
            lo = lo.min(v);
        }
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        lo = 1e-3;
    }
    let lo = (lo * 0.8).max(1e-4);
    let hi = (hi * 1.15).max(lo * 10.0);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, font + 4))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, (lo..hi).log_scale())
        .map_err(debug_message)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("iteration")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&log_label)
        .label_style((FONT, font))
        .axis_desc_style((FONT, font))
        .draw()
        .map_err(debug_message)?;
    for c in curves {
        let col = c.color;
        let mut band: Vec<(f64, f64)> = c
            .points
            .iter()
            .map(|p| (p.0, (p.1 + p.2).clamp(lo, hi)))
            .collect();
        band.extend(
            c.points
                .iter()
                .rev()
                .map(|p| (p.0, (p.1 - p.2).clamp(lo, hi))),
        );
        chart
            .draw_series(std::iter::once(Polygon::new(band, col.mix(0.10).filled())))
            .map_err(debug_message)?;
    }
    // Lines over every band.
    for c in curves {
        chart
            .draw_series(LineSeries::new(
                c.points.iter().map(|p| (p.0, p.1.clamp(lo, hi))),
                c.color.stroke_width(2),
            ))
            .map_err(debug_message)?;
    }
    Ok(())
}

/// Legend items of curves: each algorithm with its final mean ± std.
fn curve_items(curves: &[Curve]) -> Vec<(String, RGBColor)> {
    curves
        .iter()
        .map(|c| {
            let (m, s) = c.points.last().map_or((f64::NAN, 0.0), |p| (p.1, p.2));
            (format!("{} ({m:.3} ± {s:.3})", c.name), c.color)
        })
        .collect()
}

/// Evaluation over iterations, all goals (one figure) and per space (one panel each).
pub fn evaluation(
    out: &Path,
    data: &Data,
    rows: &[ErrorRow],
    kind: &str,
) -> Result<Vec<Figure>, ReportError> {
    if rows.is_empty() {
        return Ok(Vec::new());
    }
    let (stem, what) = match kind {
        "coverage" => ("evaluation", "coverage error"),
        _ => ("execution", "execution error"),
    };
    let all = curves(rows, &data.algorithms, "all");
    save_both!(out, stem, (1000, 560), |root: &DrawingArea<_, Shift>| {
        let main = with_legend(root, &curve_items(&all), false)?;
        draw_curves(&main, &format!("Mean {what}, all goals"), &all, what, 15)
    });
    let spaces: Vec<&String> = data
        .spaces
        .iter()
        .filter(|s| rows.iter().any(|r| &r.space == *s))
        .collect();
    let (r, c) = grid(spaces.len());
    let per_stem = format!("{stem}_per_space");
    let per: Vec<(String, Vec<Curve>)> = spaces
        .iter()
        .map(|s| ((*s).clone(), curves(rows, &data.algorithms, s)))
        .collect();
    let items: Vec<(String, RGBColor)> = all.iter().map(|c| (c.name.clone(), c.color)).collect();
    save_both!(
        out,
        &per_stem,
        (480 * c as u32 + LEGEND, 360 * r as u32),
        |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &items, false)?;
            for (area, (s, cs)) in main.split_evenly((r, c)).iter().zip(&per) {
                draw_curves(area, s, cs, what, 12)?;
            }
            Ok::<(), String>(())
        }
    );
    let runs = runs_per_algorithm(rows);
    let (how, paper) = match kind {
        "coverage" => (
            "the paper's evaluation: the distance from each testbench goal to the nearest outcome of its space in the learner's memory (5 when the space holds nothing)",
            "the paper's figure 7 (simulation) or 12 (physical setup)",
        ),
        _ => (
            "the inverse model's action for each goal of a sample of the testbench, executed from the reset state, and the distance it actually reached (5 when it reached nothing)",
            "not in the paper: what a user of the learned skills gets",
        ),
    };
    Ok(vec![
        Figure {
            stem: stem.into(),
            title: format!("Evaluation ({kind}) over iterations"),
            caption: format!(
                "Mean {what} over the testbench against iterations, log scale: {how}. One line per algorithm, mean over {runs} with ± one standard deviation shaded (clipped at the axis); the legend gives the final mean ± std. As {paper}."
            ),
        },
        Figure {
            stem: per_stem,
            title: format!("Evaluation ({kind}) per outcome space"),
            caption: "The same, one panel per outcome space (the paper's figure 8 for coverage): an algorithm stuck at 5 never reached a goal of that space; the final values per space are in the tables above.".to_string(),
        },
    ])
}

fn runs_per_algorithm(rows: &[ErrorRow]) -> String {
    let mut runs: BTreeMap<&str, std::collections::BTreeSet<usize>> = BTreeMap::new();
    for r in rows {
        runs.entry(&r.algorithm).or_default().insert(r.run);
    }
    let counts: std::collections::BTreeSet<usize> = runs.values().map(|s| s.len()).collect();
    match counts.len() {
        1 => {
            let n = counts.iter().next().copied().unwrap_or(0);
            if n == 1 {
                "1 run".into()
            } else {
                format!("{n} runs")
            }
        }
        _ => "the runs of each algorithm".into(),
    }
}

/// Fractions per bin of iterations of each category (strategy or space) among an algorithm's
/// choices: `fracs[category][bin]`.
fn fractions(
    choices: &[&ChoiceRow],
    key: fn(&ChoiceRow) -> &str,
    categories: &[String],
    bins: usize,
    max_it: usize,
) -> Vec<Vec<f64>> {
    let width = (max_it / bins).max(1);
    let mut counts = vec![vec![0.0; bins]; categories.len()];
    let mut totals = vec![0.0; bins];
    for c in choices {
        let b = (c.iteration / width).min(bins - 1);
        if let Some(k) = categories.iter().position(|x| x == key(c)) {
            counts[k][b] += 1.0;
            totals[b] += 1.0;
        }
    }
    for row in counts.iter_mut() {
        for (v, t) in row.iter_mut().zip(&totals) {
            *v = if *t > 0.0 { *v / t } else { 0.0 };
        }
    }
    counts
}

fn draw_fractions<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    categories: &[(String, RGBColor)],
    fracs: &[Vec<f64>],
    width: f64,
) -> Result<(), String> {
    let bins = fracs.first().map_or(0, Vec::len);
    let x_max = (bins as f64 * width).max(1.0);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(46)
        .build_cartesian_2d(0.0..x_max, 0.0..100.0)
        .map_err(debug_message)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("iteration")
        .y_desc("% of choices")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 12))
        .draw()
        .map_err(debug_message)?;
    for ((_, col), f) in categories.iter().zip(fracs) {
        chart
            .draw_series(LineSeries::new(
                f.iter()
                    .enumerate()
                    .map(|(b, v)| ((b as f64 + 0.5) * width, v * 100.0)),
                col.stroke_width(2),
            ))
            .map_err(debug_message)?;
    }
    Ok(())
}

/// Every strategy in the data: autonomous ones first, then teachers by name.
fn strategies(data: &Data) -> Vec<String> {
    let mut s: Vec<String> = Vec::new();
    for c in &data.choices {
        if !s.contains(&c.strategy) {
            s.push(c.strategy.clone());
        }
    }
    s.sort_by_key(|x| (!x.starts_with("autonomous"), x.clone()));
    s
}

fn learning_algorithms(data: &Data) -> Vec<(usize, &String)> {
    data.algorithms
        .iter()
        .enumerate()
        .filter(|(_, a)| data.choices.iter().any(|c| &c.algorithm == *a))
        .collect()
}

/// An algorithm, the categories it chose with their colours, and their shares per bin.
type FractionPanel = (String, Vec<(String, RGBColor)>, Vec<Vec<f64>>);

/// Strategy and task (space) choices over time: a panel per algorithm.
pub fn choices_over_time(out: &Path, data: &Data) -> Result<Vec<Figure>, ReportError> {
    let algs = learning_algorithms(data);
    if algs.is_empty() {
        return Ok(Vec::new());
    }
    let max_it = data
        .choices
        .iter()
        .map(|c| c.iteration + 1)
        .max()
        .unwrap_or(1);
    let bins = 20.min(max_it).max(1);
    let width = (max_it / bins).max(1) as f64;
    let strategies = strategies(data);
    let strat_colors: Vec<(String, RGBColor)> = strategies
        .iter()
        .enumerate()
        .map(|(i, s)| (s.clone(), color(i)))
        .collect();
    let space_colors: Vec<(String, RGBColor)> = data
        .spaces
        .iter()
        .enumerate()
        .map(|(i, s)| (s.clone(), color(i)))
        .collect();
    let (r, c) = grid(algs.len());
    let size = (520 * c as u32 + LEGEND, 380 * r as u32);
    let mut figures = Vec::new();
    for (stem, title, cats, key) in [
        (
            "strategies",
            "Strategy choices over time",
            &strat_colors,
            (|c: &ChoiceRow| c.strategy.as_str()) as fn(&ChoiceRow) -> &str,
        ),
        (
            "tasks",
            "Task (outcome space) choices over time",
            &space_colors,
            (|c: &ChoiceRow| c.space.as_str()) as fn(&ChoiceRow) -> &str,
        ),
    ] {
        let names: Vec<String> = cats.iter().map(|c| c.0.clone()).collect();
        let panels: Vec<FractionPanel> = algs
            .iter()
            .map(|(_, a)| {
                let rows: Vec<&ChoiceRow> =
                    data.choices.iter().filter(|c| &c.algorithm == *a).collect();
                let f = fractions(&rows, key, &names, bins, max_it);
                // Only the categories this algorithm used.
                let (used_c, used_f): (Vec<_>, Vec<_>) = cats
                    .iter()
                    .cloned()
                    .zip(f)
                    .filter(|(_, f)| f.iter().any(|v| *v > 0.0))
                    .unzip();
                ((*a).clone(), used_c, used_f)
            })
            .collect();
        let used: Vec<(String, RGBColor)> = cats
            .iter()
            .filter(|(n, _)| panels.iter().any(|p| p.1.iter().any(|c| &c.0 == n)))
            .cloned()
            .collect();
        save_both!(out, stem, size, |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &used, false)?;
            for (area, (a, cs, f)) in main.split_evenly((r, c)).iter().zip(&panels) {
                draw_fractions(area, a, cs, f, width)?;
            }
            Ok::<(), String>(())
        });
        figures.push(Figure {
            stem: stem.into(),
            title: title.into(),
            caption: match stem {
                "strategies" => format!(
                    "Share of each strategy among the episodes' choices, in {bins} bins of {width:.0} iterations, over every run of each algorithm (the paper's figures 10 and 17): autonomous action and procedure exploration, and the mimicry of each teacher."
                ),
                _ => format!(
                    "Share of each outcome space among the goals the learners chose, in {bins} bins of {width:.0} iterations (the paper's figure 9): the curriculum an interest map builds."
                ),
            },
        });
    }
    Ok(figures)
}

fn draw_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    groups: &[String],
    series: &[Series],
    y_desc: &str,
    x_desc: &str,
) -> Result<(), String> {
    let n = groups.len().max(1);
    let y_max = series
        .iter()
        .flat_map(|s| s.2.iter().copied())
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(52)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..y_max)
        .map_err(debug_message)?;
    let label = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < groups.len() {
            groups[i as usize].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .disable_x_mesh()
        .x_labels(n + 1)
        .x_label_formatter(&label)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 12))
        .draw()
        .map_err(debug_message)?;
    let k = series.len().max(1) as f64;
    let w = 0.8 / k;
    for (j, (_, col, values)) in series.iter().enumerate() {
        let col = *col;
        chart
            .draw_series(values.iter().enumerate().map(|(i, v)| {
                let x0 = i as f64 - 0.4 + j as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w * 0.95, *v)], col.filled())
            }))
            .map_err(debug_message)?;
    }
    Ok(())
}

type Series = (String, RGBColor, Vec<f64>);

/// Every series name of a figure's panels, once, with its colour.
fn series_items(panels: &[(String, Vec<Series>)]) -> Vec<(String, RGBColor)> {
    let mut items: Vec<(String, RGBColor)> = Vec::new();
    for (_, series) in panels {
        for (n, c, _) in series {
            if !items.iter().any(|i| &i.0 == n) {
                items.push((n.clone(), *c));
            }
        }
    }
    items
}

/// Histograms of the (space, strategy) choices of each algorithm.
pub fn choice_histograms(out: &Path, data: &Data) -> Result<Vec<Figure>, ReportError> {
    let algs = learning_algorithms(data);
    if algs.is_empty() {
        return Ok(Vec::new());
    }
    let strategies = strategies(data);
    let panels: Vec<(String, Vec<Series>)> = algs
        .iter()
        .map(|(_, a)| {
            let rows: Vec<&ChoiceRow> =
                data.choices.iter().filter(|c| &c.algorithm == *a).collect();
            let runs = rows
                .iter()
                .map(|c| c.run)
                .collect::<std::collections::BTreeSet<_>>()
                .len()
                .max(1) as f64;
            let series = strategies
                .iter()
                .enumerate()
                .filter_map(|(i, st)| {
                    let v: Vec<f64> = data
                        .spaces
                        .iter()
                        .map(|sp| {
                            rows.iter()
                                .filter(|c| &c.strategy == st && &c.space == sp)
                                .count() as f64
                                / runs
                        })
                        .collect();
                    v.iter()
                        .any(|x| *x > 0.0)
                        .then(|| (st.clone(), color(i), v))
                })
                .collect();
            ((*a).clone(), series)
        })
        .collect();
    let (r, c) = grid(algs.len());
    let items = series_items(&panels);
    save_both!(
        out,
        "choices",
        (560 * c as u32 + LEGEND, 380 * r as u32),
        |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &items, true)?;
            for (area, (a, series)) in main.split_evenly((r, c)).iter().zip(&panels) {
                draw_bars(
                    area,
                    a,
                    &data.spaces,
                    series,
                    "episodes per run",
                    "goal space",
                )?;
            }
            Ok::<(), String>(())
        }
    );
    Ok(vec![Figure {
        stem: "choices".into(),
        title: "Choices of strategy and goal space".into(),
        caption: "Episodes per run that chose each (goal space, strategy) pair over the whole learning (the paper's figures 11 and 14): which teacher a learner asked for which task.".into(),
    }])
}

/// Share of each procedural space among the goals of `space` for which the final inverse
/// model's procedure search finds a procedure (hierarchy.csv): (first, second) -> share.
fn procedural_shares(data: &Data, algorithm: &str, space: &str) -> BTreeMap<(String, String), f64> {
    let mut shares: BTreeMap<(String, String), f64> = BTreeMap::new();
    for r in data
        .hierarchy
        .iter()
        .filter(|r| r.algorithm == algorithm && r.space == space)
    {
        if let Some((a, b)) = r.route.split_once(',') {
            *shares.entry((a.to_string(), b.to_string())).or_default() += r.count as f64;
        }
    }
    let total: f64 = shares.values().sum();
    if total > 0.0 {
        for v in shares.values_mut() {
            *v /= total;
        }
    }
    shares
}

/// Share of the goals of `space` the final inverse model reaches through a procedure rather than
/// by an action (routes.csv), if that file has rows for them.
fn through_procedure(data: &Data, algorithm: &str, space: &str) -> Option<f64> {
    let (mut total, mut procedure) = (0.0, 0.0);
    for r in data
        .routes
        .iter()
        .filter(|r| r.algorithm == algorithm && r.space == space)
    {
        total += r.count as f64;
        if r.route.contains(',') {
            procedure += r.count as f64;
        }
    }
    (total > 0.0).then(|| procedure / total)
}

/// White to dark blue; the square root spreads the small shares most cells hold.
fn heat(v: f64) -> RGBColor {
    let v = v.clamp(0.0, 1.0).sqrt();
    let lerp = |a: f64, b: f64| (a + (b - a) * v).round() as u8;
    RGBColor(lerp(255.0, 8.0), lerp(255.0, 48.0), lerp(255.0, 107.0))
}

#[allow(clippy::too_many_arguments)]
fn draw_heatmap<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    spaces: &[String],
    shares: &BTreeMap<(String, String), f64>,
    truth: Option<(&str, &str)>,
) -> Result<(), String> {
    let n = spaces.len().max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 14))
        .margin(6)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..(n - 0.5), -0.5..(n - 0.5))
        .map_err(debug_message)?;
    let label = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < spaces.len() {
            spaces[i as usize].clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .disable_mesh()
        .x_labels(spaces.len() + 1)
        .y_labels(spaces.len() + 1)
        .x_label_formatter(&label)
        .y_label_formatter(&label)
        .x_desc("second subgoal's space")
        .y_desc("first subgoal's space")
        .label_style((FONT, 11))
        .axis_desc_style((FONT, 11))
        .draw()
        .map_err(debug_message)?;
    for (i, a) in spaces.iter().enumerate() {
        for (j, b) in spaces.iter().enumerate() {
            let v = shares.get(&(a.clone(), b.clone())).copied().unwrap_or(0.0);
            let (x, y) = (j as f64, i as f64);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                    heat(v).filled(),
                )))
                .map_err(debug_message)?;
            if v >= 0.01 {
                let text_color = if v > 0.35 { WHITE } else { BLACK };
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{:.0}%", v * 100.0),
                        (x - 0.3, y + 0.15),
                        (FONT, 12).into_font().color(&text_color),
                    )))
                    .map_err(debug_message)?;
            }
        }
    }
    if let Some((a, b)) = truth {
        if let (Some(i), Some(j)) = (
            spaces.iter().position(|s| s == a),
            spaces.iter().position(|s| s == b),
        ) {
            let (x, y) = (j as f64, i as f64);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.47, y - 0.47), (x + 0.47, y + 0.47)],
                    RGBColor(220, 20, 20).stroke_width(3),
                )))
                .map_err(debug_message)?;
        }
    }
    Ok(())
}

/// A panel's title, its shares per procedural space and the ground truth.
type HeatPanel<'a> = (String, BTreeMap<(String, String), f64>, (&'a str, &'a str));

/// The discovered hierarchy: for each algorithm whose memory holds procedures and each complex
/// space, the share of each procedural space M's procedure search chooses for its goals.
pub fn hierarchy(out: &Path, data: &Data) -> Result<Vec<Figure>, ReportError> {
    let complex: Vec<&(&str, &str, &str)> = GROUND_TRUTH
        .iter()
        .filter(|g| data.spaces.iter().any(|s| s == g.0))
        .collect();
    let algs: Vec<&String> = data
        .algorithms
        .iter()
        .filter(|a| {
            data.hierarchy
                .iter()
                .any(|r| &r.algorithm == *a && r.route.contains(','))
        })
        .collect();
    if algs.is_empty() || complex.is_empty() {
        return Ok(Vec::new());
    }
    let panels: Vec<HeatPanel> = algs
        .iter()
        .flat_map(|a| {
            complex.iter().map(move |g| {
                let title = match through_procedure(data, a, g.0) {
                    Some(p) => format!("{a}: {} (M via a procedure {:.0}%)", g.0, p * 100.0),
                    None => format!("{a}: {}", g.0),
                };
                (title, procedural_shares(data, a, g.0), (g.1, g.2))
            })
        })
        .collect();
    let (r, c) = (algs.len(), complex.len());
    save_both!(
        out,
        "hierarchy",
        (330 * c as u32, 320 * r as u32),
        |root: &DrawingArea<_, Shift>| {
            for (area, (t, shares, truth)) in root.split_evenly((r, c)).iter().zip(&panels) {
                draw_heatmap(area, t, &data.spaces, shares, Some(*truth))?;
            }
            Ok::<(), String>(())
        }
    );
    Ok(vec![Figure {
        stem: "hierarchy".into(),
        title: "Discovered task hierarchy".into(),
        caption: format!(
            "For each complex outcome space, the share of each procedural space (first subgoal's space down, second's across) that the final inverse model's procedure search chooses for the space's testbench goals, summed over the runs: the paper's measure of the hierarchy (its section 5.1.1 and figure 5). The title gives the share of the goals M then reaches through a procedure rather than by an action. The red square is the ground truth: {}.",
            complex
                .iter()
                .map(|g| format!("{} → ({}, {})", g.0, g.1, g.2))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }])
}

/// Action sizes shown one by one; longer ones share the last bar.
const SIZES_SHOWN: usize = 16;

/// Action sizes the final inverse model uses per space, a panel per algorithm.
pub fn action_sizes(out: &Path, data: &Data) -> Result<Vec<Figure>, ReportError> {
    let algs: Vec<(usize, &String)> = data
        .algorithms
        .iter()
        .enumerate()
        .filter(|(_, a)| data.sizes.iter().any(|r| &r.algorithm == *a))
        .collect();
    if algs.is_empty() {
        return Ok(Vec::new());
    }
    let longest = data.sizes.iter().map(|r| r.size).max().unwrap_or(1);
    let max_size = longest.min(SIZES_SHOWN);
    let groups: Vec<String> = (1..=max_size)
        .map(|s| {
            if s == SIZES_SHOWN && longest > SIZES_SHOWN {
                format!("{s}+")
            } else {
                s.to_string()
            }
        })
        .collect();
    let panels: Vec<(String, Vec<Series>)> = algs
        .iter()
        .map(|(_, a)| {
            let series = data
                .spaces
                .iter()
                .enumerate()
                .filter_map(|(i, sp)| {
                    let rows: Vec<_> = data
                        .sizes
                        .iter()
                        .filter(|r| &r.algorithm == *a && &r.space == sp)
                        .collect();
                    let total: f64 = rows.iter().map(|r| r.count as f64).sum();
                    (total > 0.0).then(|| {
                        let v = (1..=max_size)
                            .map(|n| {
                                rows.iter()
                                    .filter(|r| r.size == n || (n == SIZES_SHOWN && r.size > n))
                                    .map(|r| r.count as f64)
                                    .sum::<f64>()
                                    / total
                                    * 100.0
                            })
                            .collect();
                        (sp.clone(), color(i), v)
                    })
                })
                .collect();
            ((*a).clone(), series)
        })
        .collect();
    let (r, c) = grid(algs.len());
    let items = series_items(&panels);
    save_both!(
        out,
        "action_sizes",
        (560 * c as u32 + LEGEND, 380 * r as u32),
        |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &items, true)?;
            for (area, (a, series)) in main.split_evenly((r, c)).iter().zip(&panels) {
                draw_bars(
                    area,
                    a,
                    &groups,
                    series,
                    "% of the space's goals",
                    "primitives in the action",
                )?;
            }
            Ok::<(), String>(())
        }
    );
    Ok(vec![Figure {
        stem: "action_sizes".into(),
        title: "Action sizes per outcome space".into(),
        caption: format!(
            "Number of primitives of the action the final inverse model chooses for the testbench goals of each space, as a share of the space's goals reached, over every run (the paper's figure 6; the last bar counts {max_size} primitives or more). A learner that understood the hierarchy uses 1 to 2 primitives for omega0, 2 for omega1 and omega2, 4 for omega3 and omega4."
        ),
    }])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_hold_their_panels() {
        for n in 1..12 {
            let (r, c) = grid(n);
            assert!(r * c >= n, "{n}");
        }
    }

    #[test]
    fn fractions_sum_to_one_per_bin() {
        let rows: Vec<ChoiceRow> = (0..100)
            .map(|i| ChoiceRow {
                algorithm: "A".into(),
                run: 0,
                iteration: i,
                space: if i % 4 == 0 { "omega1" } else { "omega0" }.into(),
                strategy: "s".into(),
                unanswered: String::new(),
            })
            .collect();
        let refs: Vec<&ChoiceRow> = rows.iter().collect();
        let cats = vec!["omega0".to_string(), "omega1".to_string()];
        let f = fractions(&refs, |c| c.space.as_str(), &cats, 5, 100);
        for (a, b) in f[0].iter().zip(&f[1]) {
            assert!((a + b - 1.0).abs() < 1e-12);
            assert!((b - 0.25).abs() < 1e-12);
        }
    }
}
