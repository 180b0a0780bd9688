//! The figures, drawn with plotters into a PNG (for the page and the README) and an SVG (to zoom
//! and to print) each. Every figure is a function of [`Data`] alone; colours are fixed per
//! algorithm, strategy and space so that the figures of one report agree.

use crate::data::{ChoiceRow, Data, ErrorRow};
use crate::runs::Runs;
use crate::stats::quartiles;
use crate::ReportError;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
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

/// Tableau's 20 colours: the 10 strong ones first, then their light pairs, so that a figure of
/// up to 20 strategies gives each its own colour.
const PALETTE: [RGBColor; 20] = [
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
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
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
        // 0.15 needs one more digit than its decade.
        let d = if ((*y * 10f64.powi(d as i32)).fract()).abs() > 1e-6 {
            d + 1
        } else {
            d
        };
        format!("{y:.d$}")
    }
}

/// Neighbouring tick labels are at least this many label heights apart, so that none overlap.
const LABEL_GAP: f64 = 1.8;

/// The ticks of a log axis from `lo` to `hi` drawn over `pixels`: the finest of 1..9, 1-2-5,
/// 1-3 and 1 per decade (then one decade in 2, 3...) whose labels stay `LABEL_GAP` label
/// heights apart.
fn log_ticks(lo: f64, hi: f64, pixels: f64, font: u32) -> Vec<f64> {
    let span = (hi / lo).log10();
    if span.is_nan() || span <= 0.0 || pixels <= 0.0 {
        return vec![lo];
    }
    let gap = LABEL_GAP * f64::from(font);
    let sets: [&[f64]; 4] = [
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 3.0],
        &[1.0],
    ];
    let ticks_of = |mantissas: &[f64], every: i32| -> Vec<f64> {
        let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (d0..=d1)
            .filter(|d| d.rem_euclid(every) == 0)
            .flat_map(|d| mantissas.iter().map(move |m| m * 10f64.powi(d)))
            .filter(|t| *t >= lo * (1.0 - 1e-9) && *t <= hi * (1.0 + 1e-9))
            .collect()
    };
    let fits = |ticks: &[f64]| {
        ticks
            .windows(2)
            .all(|w| (w[1] / w[0]).log10() / span * pixels >= gap)
    };
    for set in sets {
        let t = ticks_of(set, 1);
        if t.len() >= 2 && fits(&t) {
            return t;
        }
    }
    (2..=12)
        .map(|every| ticks_of(&[1.0], every))
        .find(|t| fits(t))
        .unwrap_or_else(|| vec![lo])
}

/// The ticks of a linear axis from 0 to `max` drawn over `pixels`, `gap` pixels apart at
/// least: multiples of the smallest 1, 2 or 5 times a power of ten that keeps them so.
fn nice_ticks(max: f64, pixels: f64, gap: f64) -> Vec<f64> {
    if max.is_nan() || max <= 0.0 || pixels.is_nan() || pixels <= 0.0 {
        return vec![0.0];
    }
    let mut p = 10f64.powi(max.log10().floor() as i32 - 3);
    let step = loop {
        if let Some(s) = [1.0, 2.0, 5.0]
            .iter()
            .map(|m| m * p)
            .find(|s| s / max * pixels >= gap)
        {
            break s;
        }
        p *= 10.0;
    };
    (0..)
        .map(|k| f64::from(k) * step)
        .take_while(|t| *t <= max * (1.0 + 1e-9))
        .collect()
}

/// The ticks of a horizontal linear axis from 0 to `max` over `pixels`: labels of `max`'s
/// digits a label's width and a half apart.
fn linear_ticks(max: f64, pixels: f64, font: u32) -> Vec<f64> {
    // A digit of DejaVu Sans is about 0.64 of the font size wide.
    let label = 0.64 * f64::from(font) * format!("{max:.0}").len() as f64;
    nice_ticks(max, pixels, 1.5 * label)
}

/// The labels of ticks `step` apart, with the digits that tell them apart (0.005 apart: 3).
fn tick_label(step: f64) -> impl Fn(&f64) -> String {
    let digits = if step > 0.0 {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        0
    };
    move |y: &f64| format!("{y:.digits$}")
}

/// An axis with the ticks this module chooses ([`log_ticks`], [`linear_ticks`]) rather than
/// plotters' own, labelled by the mesh's formatter. (plotters' `with_key_points` gives an axis
/// that the mesh cannot label with a formatter.)
struct Ticked<R: Ranged> {
    inner: R,
    ticks: Vec<R::ValueType>,
}

impl<R: Ranged> Ranged for Ticked<R>
where
    R::ValueType: Clone,
{
    type FormatOption = DefaultFormatting;
    type ValueType = R::ValueType;

    fn map(&self, value: &Self::ValueType, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, _hint: Hint) -> Vec<Self::ValueType> {
        self.ticks.clone()
    }

    fn range(&self) -> std::ops::Range<Self::ValueType> {
        self.inner.range()
    }

    fn axis_pixel_range(&self, limit: (i32, i32)) -> std::ops::Range<i32> {
        self.inner.axis_pixel_range(limit)
    }
}

/// A linear axis from 0 to `max` over `pixels`, ticked by [`linear_ticks`].
fn linear_axis(max: f64, pixels: f64, font: u32) -> Ticked<RangedCoordf64> {
    Ticked {
        inner: (0.0..max).into(),
        ticks: linear_ticks(max, pixels, font),
    }
}

/// A vertical linear axis from 0 to `max` over `pixels`, its labels `LABEL_GAP` label heights
/// apart, and their labels' formatter.
fn vertical_axis(
    max: f64,
    pixels: f64,
    font: u32,
) -> (Ticked<RangedCoordf64>, impl Fn(&f64) -> String) {
    let ticks = nice_ticks(max, pixels, LABEL_GAP * f64::from(font));
    let step = ticks.get(1).copied().unwrap_or(max);
    (
        Ticked {
            inner: (0.0..max).into(),
            ticks,
        },
        tick_label(step),
    )
}

/// A log axis from `lo` to `hi` over `pixels`, ticked by [`log_ticks`].
fn log_axis(lo: f64, hi: f64, pixels: f64, font: u32) -> Ticked<LogCoord<f64>> {
    Ticked {
        inner: (lo..hi).log_scale().into(),
        ticks: log_ticks(lo, hi, pixels, font),
    }
}

/// A curve: an algorithm's quartiles over runs at each evaluation.
struct Curve {
    name: String,
    color: RGBColor,
    /// (iteration, first quartile, median, third quartile)
    points: Vec<(f64, f64, f64, f64)>,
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
                    let (q1, m, q3) = quartiles(&v);
                    (it as f64, q1, m, q3)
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

/// Pixels of a chart's plotting area inside `area` (margins, caption and label areas off).
fn plot_pixels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    font: u32,
    x_labels: u32,
    y_labels: u32,
) -> (f64, f64) {
    let (w, h) = area.dim_in_pixel();
    let caption = 1.5 * f64::from(font + 4);
    (
        (f64::from(w) - f64::from(y_labels) - 2.0 * f64::from(MARGIN)).max(1.0),
        (f64::from(h) - f64::from(x_labels) - caption - 2.0 * f64::from(MARGIN)).max(1.0),
    )
}

/// A chart's margin, in pixels.
const MARGIN: u32 = 8;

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
        .flat_map(|c| c.points.iter().flat_map(|p| [p.1, p.2, p.3]));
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
    let (x_area, y_area) = (36, 60);
    let (w, h) = plot_pixels(area, font, x_area, y_area);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, font + 4))
        .margin(MARGIN)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(linear_axis(x_max, w, font), log_axis(lo, hi, h, font))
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
        let mut band: Vec<(f64, f64)> = c.points.iter().map(|p| (p.0, p.3.clamp(lo, hi))).collect();
        band.extend(c.points.iter().rev().map(|p| (p.0, p.1.clamp(lo, hi))));
        chart
            .draw_series(std::iter::once(Polygon::new(band, col.mix(0.15).filled())))
            .map_err(debug_message)?;
    }
    // Lines over every band.
    for c in curves {
        chart
            .draw_series(LineSeries::new(
                c.points.iter().map(|p| (p.0, p.2.clamp(lo, hi))),
                c.color.stroke_width(2),
            ))
            .map_err(debug_message)?;
    }
    Ok(())
}

/// Legend items of curves: each algorithm with its final median and interquartile range.
fn curve_items(curves: &[Curve]) -> Vec<(String, RGBColor)> {
    curves
        .iter()
        .map(|c| {
            let (q1, m, q3) = c
                .points
                .last()
                .map_or((f64::NAN, f64::NAN, f64::NAN), |p| (p.1, p.2, p.3));
            (format!("{} {m:.3} [{q1:.3}, {q3:.3}]", c.name), c.color)
        })
        .collect()
}

/// The unit of every error axis.
const UNIT: &str = "normalised distance";

/// What the unit is, for the captions.
const UNITS_TEXT: &str = "Errors are Euclidean distances in the outcome space's coordinates, each normalised to [0, 1] by the space's bounds (a normalised distance of 0.01 is 1 % of the space's extent along one axis), so that spaces of positions, sounds and their pairs compare; an unreached goal counts d_thres = 5.";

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
    let y_desc = format!("{what} ({UNIT})");
    save_both!(out, stem, (1000, 560), |root: &DrawingArea<_, Shift>| {
        let main = with_legend(root, &curve_items(&all), false)?;
        draw_curves(
            &main,
            &format!("Mean {what} over the goals, all spaces"),
            &all,
            &y_desc,
            15,
        )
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
                draw_curves(area, s, cs, &y_desc, 12)?;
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
                "Mean {what} over the testbench goals against iterations, log scale: {how}. {UNITS_TEXT} One line per algorithm: the median over {runs}, the band between the first and third quartiles (25 % and 75 %: they lie between errors runs had, so the band never reaches below zero on the log axis as a mean minus a standard deviation can); the legend gives the final median [quartiles]. The tables above give means ± standard deviations, as the paper does. As {paper}."
            ),
        },
        Figure {
            stem: per_stem,
            title: format!("Evaluation ({kind}) per outcome space"),
            caption: format!("The same, one panel per outcome space (the paper's figure 8 for coverage), medians and quartiles over {runs}: an algorithm stuck at 5 never reached a goal of that space; the final values per space are in the tables above."),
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

/// Shares of categories per bin as stacked bars (each bin's bar sums to 100 %), the first of
/// `categories` on top and the last at the bottom, as the legend lists them from the top:
/// readable with many categories, where lines cross and hide each other.
fn draw_stacked<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    categories: &[(String, RGBColor)],
    fracs: &[Vec<f64>],
    width: f64,
) -> Result<(), String> {
    let bins = fracs.first().map_or(0, Vec::len);
    let x_max = (bins as f64 * width).max(1.0);
    let font = 12;
    let (x_area, y_area) = (34, 50);
    let (w, _) = plot_pixels(area, font, x_area, y_area);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 16))
        .margin(MARGIN)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(linear_axis(x_max, w, font), 0.0..100.0)
        .map_err(debug_message)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("iteration")
        .y_desc("% of choices")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, font))
        .axis_desc_style((FONT, font))
        .draw()
        .map_err(debug_message)?;
    let mut below = vec![0.0; bins];
    for ((_, col), f) in categories.iter().zip(fracs).rev() {
        let col = *col;
        chart
            .draw_series(
                f.iter()
                    .enumerate()
                    .filter(|(_, v)| **v > 0.0)
                    .map(|(b, v)| {
                        let x0 = b as f64 * width;
                        let y0 = below[b] * 100.0;
                        Rectangle::new([(x0, y0), (x0 + width, y0 + v * 100.0)], col.filled())
                    }),
            )
            .map_err(debug_message)?;
        for (b, v) in below.iter_mut().zip(f) {
            *b += v;
        }
    }
    Ok(())
}

/// Why an algorithm has no panel in a figure, for its caption: "No panel for A: why; B: why."
fn absent_note(data: &Data, shown: &[&String], why: impl Fn(&str) -> String) -> String {
    let absent: Vec<String> = data
        .algorithms
        .iter()
        .filter(|a| !shown.contains(a))
        .map(|a| format!("{a}: {}", why(a)))
        .collect();
    if absent.is_empty() {
        String::new()
    } else {
        format!(" No panel for {}.", absent.join("; "))
    }
}

/// Why an algorithm made no choices at all.
const NO_CHOICES: &str =
    "it chose no goal and strategy (a learner that does not explore, as the Teachers baseline, whose memory is its teachers' demonstrations)";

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

/// Strategy and task (space) choices over time: a panel per algorithm; no task panel for an
/// algorithm that draws its goal spaces at random (its shares are chance, not a curriculum).
pub fn choices_over_time(out: &Path, data: &Data, runs: &Runs) -> Result<Vec<Figure>, ReportError> {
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
    let bins = CHOICE_BINS.min(max_it).max(1);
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
        let shown: Vec<&String> = algs
            .iter()
            .map(|(_, a)| *a)
            .filter(|a| stem == "strategies" || !runs.draws_spaces_at_random(a))
            .collect();
        if shown.is_empty() {
            continue;
        }
        let names: Vec<String> = cats.iter().map(|c| c.0.clone()).collect();
        let panels: Vec<FractionPanel> = shown
            .iter()
            .map(|a| {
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
        let (r, c) = grid(shown.len());
        // Room for the legend's every entry, 24 pixels each.
        let height = (380 * r as u32).max(60 + 24 * used.len() as u32);
        let size = (520 * c as u32 + LEGEND, height);
        save_both!(out, stem, size, |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &used, true)?;
            for (area, (a, cs, f)) in main.split_evenly((r, c)).iter().zip(&panels) {
                draw_stacked(area, a, cs, f, width)?;
            }
            Ok::<(), String>(())
        });
        // An absent algorithm made no choices, or (tasks) draws its spaces at random.
        let note = absent_note(data, &shown, |a| {
            if data.choices.iter().any(|c| c.algorithm == a) {
                "it draws its goal space uniformly at random (its algorithm's choice = \"random\"), so its shares would be chance, not a curriculum".into()
            } else {
                NO_CHOICES.into()
            }
        });
        figures.push(Figure {
            stem: stem.into(),
            title: title.into(),
            caption: match stem {
                "strategies" => format!(
                    "Share of each strategy among the episodes' choices, in {bins} bins of {width:.0} iterations, over every run of each algorithm, stacked to 100 % in the legend's order, its first entry on top (the paper's figures 10 and 17, there as lines): autonomous action and procedure exploration, and the mimicry of each teacher.{note}"
                ),
                _ => format!(
                    "Share of each outcome space among the goals the learners chose, in {bins} bins of {width:.0} iterations, stacked to 100 % in the legend's order, its first entry on top (the paper's figure 9): the curriculum an interest map builds.{note}"
                ),
            },
        });
    }
    Ok(figures)
}

/// Bins of iterations in the figures of choices over time.
const CHOICE_BINS: usize = 20;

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
    let shown: Vec<&String> = algs.iter().map(|(_, a)| *a).collect();
    let note = absent_note(data, &shown, |_| NO_CHOICES.into());
    Ok(vec![Figure {
        stem: "choices".into(),
        title: "Choices of strategy and goal space".into(),
        caption: format!("Episodes per run that chose each (goal space, strategy) pair over the whole learning (the paper's figures 11 and 14): which teacher a learner asked for which task.{note}"),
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
    let note = absent_note(data, &algs, |a| {
        if data.choices.iter().any(|c| c.algorithm == a) {
            "its memory holds no procedure for a complex space (hierarchy.csv: none), so its final inverse model reaches them by actions alone".into()
        } else {
            NO_CHOICES.into()
        }
    });
    Ok(vec![Figure {
        stem: "hierarchy".into(),
        title: "Discovered task hierarchy".into(),
        caption: format!(
            "For each complex outcome space, the share of each procedural space (first subgoal's space down, second's across) that the final inverse model's procedure search chooses for the space's testbench goals, summed over the runs: the paper's measure of the hierarchy (its section 5.1.1 and figure 5). The title gives the share of the goals M then reaches through a procedure rather than by an action. The red square is the ground truth: {}.{note}",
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
    let shown: Vec<&String> = algs.iter().map(|(_, a)| *a).collect();
    let note = absent_note(data, &shown, |_| {
        "action_sizes.csv has no row of it (its final inverse model reached no goal)".into()
    });
    Ok(vec![Figure {
        stem: "action_sizes".into(),
        title: "Action sizes per outcome space".into(),
        caption: format!(
            "Number of primitives of the action the final inverse model chooses for the testbench goals of each space, as a share of the space's goals reached, over every run (the paper's figure 6; the last bar counts {max_size} primitives or more). A learner that understood the hierarchy uses 1 to 2 primitives for omega0, 2 for omega1 and omega2, 4 for omega3 and omega4.{note}"
        ),
    }])
}

/// A line of the interest figure: a strategy, its colour, and its mean interest over runs at
/// each evaluation.
type InterestLine = (String, RGBColor, Vec<(f64, f64)>);

/// A panel of the interest figure: its title and its lines.
type InterestPanel = (String, Vec<InterestLine>);

fn draw_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    lines: &[InterestLine],
    x_max: f64,
    y_max: f64,
    y_desc: &str,
) -> Result<(), String> {
    let font = 11;
    let (x_area, y_area) = (32, 60);
    let (w, h) = plot_pixels(area, font, x_area, y_area);
    let (y_axis, y_label) = vertical_axis(y_max, h, font);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 13))
        .margin(MARGIN)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(linear_axis(x_max, w, font), y_axis)
        .map_err(debug_message)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .x_desc("iteration")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&y_label)
        .label_style((FONT, font))
        .axis_desc_style((FONT, font))
        .draw()
        .map_err(debug_message)?;
    for (_, col, points) in lines {
        chart
            .draw_series(LineSeries::new(points.iter().copied(), col.stroke_width(2)))
            .map_err(debug_message)?;
    }
    Ok(())
}

/// The interest map over time (from the records' `/interest_map`): a row of panels per
/// algorithm that chooses by interest, a panel per outcome space, a line per strategy: the
/// mean over the space's regions of the strategy's interest, averaged over the runs.
pub fn interest_map(out: &Path, data: &Data, runs: &Runs) -> Result<Vec<Figure>, ReportError> {
    let algs: Vec<&String> = data
        .algorithms
        .iter()
        .filter(|a| {
            !runs.draws_spaces_at_random(a)
                && data.choices.iter().any(|c| &c.algorithm == *a)
                && runs.interest.iter().any(|r| &r.algorithm == *a)
        })
        .collect();
    let spaces: Vec<&String> = data
        .spaces
        .iter()
        .filter(|s| runs.interest.iter().any(|r| &r.space == *s))
        .collect();
    if algs.is_empty() || spaces.is_empty() {
        return Ok(Vec::new());
    }
    // The strategies' colours of the strategies figure, then any never chosen.
    let mut names = strategies(data);
    for r in &runs.interest {
        if !names.contains(&r.strategy) {
            names.push(r.strategy.clone());
        }
    }
    let colour_of = |st: &str| color(names.iter().position(|n| n == st).unwrap_or(0));
    let x_max = runs
        .interest
        .iter()
        .map(|r| r.iteration as f64)
        .fold(1.0, f64::max);
    let mut rows: Vec<(Vec<InterestPanel>, f64)> = Vec::new();
    for a in &algs {
        let mut panels = Vec::new();
        let mut y_max = 0.0f64;
        for sp in &spaces {
            // strategy -> iteration -> values over runs
            let mut by: BTreeMap<&str, BTreeMap<usize, Vec<f64>>> = BTreeMap::new();
            for r in runs
                .interest
                .iter()
                .filter(|r| &r.algorithm == *a && &r.space == *sp)
            {
                by.entry(&r.strategy)
                    .or_default()
                    .entry(r.iteration)
                    .or_default()
                    .push(r.interest);
            }
            let mut lines: Vec<InterestLine> = by
                .into_iter()
                .map(|(st, its)| {
                    let points: Vec<(f64, f64)> = its
                        .into_iter()
                        .map(|(it, v)| (it as f64, v.iter().sum::<f64>() / v.len() as f64))
                        .collect();
                    (st.to_string(), colour_of(st), points)
                })
                // A strategy with no interest in the space all along draws nothing.
                .filter(|(_, _, p)| p.iter().any(|(_, v)| *v > 0.0))
                .collect();
            lines.sort_by_key(|l| names.iter().position(|n| *n == l.0));
            for (_, _, p) in &lines {
                y_max = p.iter().map(|x| x.1).fold(y_max, f64::max);
            }
            panels.push((format!("{a}: {sp}"), lines));
        }
        rows.push((panels, (y_max * 1.1).max(1e-6)));
    }
    let used: Vec<(String, RGBColor)> = names
        .iter()
        .filter(|n| {
            rows.iter()
                .any(|(ps, _)| ps.iter().any(|(_, ls)| ls.iter().any(|l| &l.0 == *n)))
        })
        .map(|n| (n.clone(), colour_of(n)))
        .collect();
    let (r, c) = (algs.len(), spaces.len());
    let height = (260 * r as u32).max(60 + 24 * used.len() as u32);
    save_both!(
        out,
        "interest_map",
        (300 * c as u32 + LEGEND, height),
        |root: &DrawingArea<_, Shift>| {
            let main = with_legend(root, &used, false)?;
            let cells = main.split_evenly((r, c));
            for (k, area) in cells.iter().enumerate() {
                let (panels, y_max) = &rows[k / c];
                let (title, lines) = &panels[k % c];
                draw_lines(area, title, lines, x_max, *y_max, "mean interest")?;
            }
            Ok::<(), String>(())
        }
    );
    let note = absent_note(data, &algs, |a| {
        if !data.choices.iter().any(|c| c.algorithm == a) {
            NO_CHOICES.into()
        } else if runs.draws_spaces_at_random(a) {
            "it chooses its goals and strategies at random, so its interest map steers nothing"
                .into()
        } else {
            "its runs' records hold no /interest_map (made with --no-record, or before it was recorded)".into()
        }
    });
    Ok(vec![Figure {
        stem: "interest_map".into(),
        title: "Interest map over time".into(),
        caption: format!(
            "The interest map the learner chooses its goals and strategies by (the paper's section 3.3: interest is the derivative of competence in a region, for a strategy), as the runs' records (run.mcap, channel /interest_map) hold it at every evaluation: per outcome space, the mean over its regions of each strategy's interest, averaged over the runs; a row per algorithm, on one scale along the row. The roulette wheel draws a (region, strategy) pair in proportion to its interest, so a space split into many regions weighs its mean that many times. Strategies with no interest in a space all along draw no line.{note}"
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
    fn log_ticks_keep_their_labels_apart() {
        // A narrow range in a small panel (issue 18: omega3's execution panel): no two labels
        // closer than LABEL_GAP label heights.
        for (lo, hi, pixels) in [
            (0.08, 0.9, 250.0),
            (0.05, 5.75, 250.0),
            (1e-4, 5.75, 120.0),
            (0.01, 0.1, 480.0),
            (0.2, 2.0, 60.0),
        ] {
            let t = log_ticks(lo, hi, pixels, 12);
            assert!(!t.is_empty());
            let span = (hi / lo).log10();
            for w in t.windows(2) {
                let gap = (w[1] / w[0]).log10() / span * pixels;
                assert!(
                    gap >= LABEL_GAP * 12.0 - 1e-9,
                    "{lo}..{hi} over {pixels}: {t:?}"
                );
            }
            assert!(
                t.iter().all(|x| *x >= lo * 0.999 && *x <= hi * 1.001),
                "{t:?}"
            );
        }
        // Room enough: the 1-2-5 ticks or finer.
        assert!(log_ticks(0.01, 1.0, 600.0, 12).len() >= 7);
    }

    #[test]
    fn vertical_ticks_have_distinct_labels() {
        for (max, pixels) in [
            (0.0275, 170.0),
            (0.0275, 40.0),
            (1.3, 300.0),
            (120.0, 200.0),
        ] {
            let (axis, label) = vertical_axis(max, pixels, 11);
            let labels: Vec<String> = axis.ticks.iter().map(&label).collect();
            assert!(labels.len() >= 2, "{labels:?}");
            let mut unique = labels.clone();
            unique.dedup();
            assert_eq!(unique, labels, "{max} over {pixels}");
        }
    }

    #[test]
    fn linear_ticks_keep_their_labels_apart() {
        for (max, pixels) in [
            (10_000.0, 380.0),
            (25_000.0, 160.0),
            (300.0, 400.0),
            (1.0, 50.0),
        ] {
            let t = linear_ticks(max, pixels, 12);
            assert!(t.len() >= 2, "{max} over {pixels}: {t:?}");
            let label = 0.64 * 12.0 * format!("{max:.0}").len() as f64;
            let gap = (t[1] - t[0]) / max * pixels;
            assert!(gap >= 1.5 * label, "{max} over {pixels}: {t:?}");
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
