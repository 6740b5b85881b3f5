//! The other figures: the confusion matrix ([`ConfusionFigure`]), horizontal bars
//! ([`BarFigure`], the features a model leaned on) and a plain line plot ([`LineFigure`], a spectrum
//! or an envelope).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use robodiag_io::score::ReplayTally;

use crate::figure::{FONT, FigureError, PALETTE, heat, svg_string, thin_max};

/// The confusion matrix: rows the labels, columns the verdicts (`undecided` last), counts.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfusionFigure {
    /// Label classes (rows).
    pub labels: Vec<String>,
    /// Verdict classes (columns).
    pub verdicts: Vec<String>,
    /// `counts[row][column]`.
    pub counts: Vec<Vec<u64>>,
}

impl ConfusionFigure {
    /// The matrix of a replay's tally (its [`ReplayTally::confusion_axes`]); `None` without labels.
    pub fn from_tally(tally: &ReplayTally) -> Option<Self> {
        let (labels, verdicts) = tally.confusion_axes();
        if labels.is_empty() {
            return None;
        }
        let counts = labels
            .iter()
            .map(|l| {
                verdicts
                    .iter()
                    .map(|v| tally.confusion_count(l, v))
                    .collect()
            })
            .collect();
        Some(Self {
            labels: labels.iter().map(|s| (*s).to_owned()).collect(),
            verdicts: verdicts.iter().map(|s| (*s).to_owned()).collect(),
            counts,
        })
    }

    /// The matrix as SVG: each cell shaded by its share of its row, its count written in it.
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without rows or columns, [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "confusion matrix";
        if self.labels.is_empty() || self.verdicts.is_empty() {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "class",
            });
        }
        let cell = 46u32;
        let left = 20 + 8 * self.labels.iter().map(String::len).max().unwrap_or(4) as u32;
        let top = 30 + 8 * self.verdicts.iter().map(String::len).max().unwrap_or(4) as u32;
        let (nr, nc) = (self.labels.len() as u32, self.verdicts.len() as u32);
        let width = left + nc * cell + 20;
        let height = top + nr * cell + 40;
        svg_string(NAME, width, height, |root| {
            let font = (FONT, 15).into_font();
            root.draw(&Text::new(
                "rows: label, columns: verdict (shade: share of the row)",
                (10, 8),
                font.clone(),
            ))?;
            for (c, name) in self.verdicts.iter().enumerate() {
                let x = (left + c as u32 * cell + cell / 2) as i32;
                root.draw(&Text::new(
                    name.clone(),
                    (x, top as i32 - 6),
                    TextStyle::from(font.clone().transform(FontTransform::Rotate270))
                        .pos(Pos::new(HPos::Left, VPos::Center)),
                ))?;
            }
            for (r, name) in self.labels.iter().enumerate() {
                let y = (top + r as u32 * cell + cell / 2) as i32;
                root.draw(&Text::new(
                    name.clone(),
                    (left as i32 - 8, y),
                    TextStyle::from(font.clone()).pos(Pos::new(HPos::Right, VPos::Center)),
                ))?;
                let total: u64 = self.counts[r].iter().sum();
                for (c, &n) in self.counts[r].iter().enumerate() {
                    let share = if total == 0 {
                        0.0
                    } else {
                        n as f64 / total as f64
                    };
                    let x0 = (left + c as u32 * cell) as i32;
                    let y0 = (top + r as u32 * cell) as i32;
                    let fill = if n == 0 {
                        RGBColor(245, 245, 245)
                    } else {
                        heat(0.15 + 0.85 * share)
                    };
                    root.draw(&Rectangle::new(
                        [(x0, y0), (x0 + cell as i32 - 1, y0 + cell as i32 - 1)],
                        fill.filled(),
                    ))?;
                    if n > 0 {
                        let ink = if share > 0.6 { BLACK } else { WHITE };
                        root.draw(&Text::new(
                            n.to_string(),
                            (x0 + cell as i32 / 2, y0 + cell as i32 / 2),
                            (FONT, 15)
                                .into_font()
                                .color(&ink)
                                .pos(Pos::new(HPos::Center, VPos::Center)),
                        ))?;
                    }
                }
            }
            Ok(())
        })
    }
}

/// Horizontal bars, largest first: a model's feature importances.
#[derive(Debug, Clone, PartialEq)]
pub struct BarFigure {
    /// The title.
    pub title: String,
    /// `(name, value)`, drawn top to bottom.
    pub bars: Vec<(String, f64)>,
}

impl BarFigure {
    /// The `n` largest of `values` named by `names` (`f<i>` where a name is missing), largest first.
    pub fn top(title: impl Into<String>, names: &[String], values: &[f64], n: usize) -> Self {
        let mut bars: Vec<(String, f64)> = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, &v)| (names.get(i).cloned().unwrap_or_else(|| format!("f{i}")), v))
            .collect();
        bars.sort_by(|a, b| b.1.total_cmp(&a.1));
        bars.truncate(n);
        Self {
            title: title.into(),
            bars,
        }
    }

    /// The bars as SVG (900 wide): each bar's name, its length in proportion to the largest, its value.
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without bars, [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "bars";
        if self.bars.is_empty() {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "bar",
            });
        }
        let n = self.bars.len();
        let top = self.bars.iter().map(|b| b.1).fold(0.0, f64::max);
        let top = if top > 0.0 { top } else { 1.0 };
        let left = 20 + 8 * self.bars.iter().map(|b| b.0.len()).max().unwrap_or(4) as i32;
        let (row, bar_w) = (24i32, 560.0);
        let height = 50 + row as u32 * n as u32;
        svg_string(NAME, 900, height, |root| {
            root.draw(&Text::new(
                self.title.clone(),
                (10, 10),
                (FONT, 16).into_font(),
            ))?;
            for (i, (name, v)) in self.bars.iter().enumerate() {
                let y = 42 + row * i as i32;
                root.draw(&Text::new(
                    name.clone(),
                    (left - 8, y + row / 2 - 2),
                    TextStyle::from((FONT, 15).into_font())
                        .pos(Pos::new(HPos::Right, VPos::Center)),
                ))?;
                #[allow(clippy::cast_possible_truncation)]
                let w = ((v.max(0.0) / top) * bar_w).round() as i32;
                root.draw(&Rectangle::new(
                    [(left, y + 3), (left + w.max(1), y + row - 5)],
                    PALETTE[0].filled(),
                ))?;
                root.draw(&Text::new(
                    format!("{v:.4}"),
                    (left + w + 6, y + row / 2 - 2),
                    TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center)),
                ))?;
            }
            Ok(())
        })
    }
}

/// Most points of a [`LineFigure`] (the largest of each run kept).
pub const MAX_LINE_POINTS: usize = 2000;

/// One line over x.
#[derive(Debug, Clone, PartialEq)]
pub struct LineFigure {
    /// The title.
    pub title: String,
    /// The x axis' name.
    pub x_desc: String,
    /// The y axis' name.
    pub y_desc: String,
    /// The points, thinned to [`MAX_LINE_POINTS`].
    pub points: Vec<(f64, f64)>,
}

impl LineFigure {
    /// `y[i]` at `x0 + i·dx`, thinned (the largest of each run kept).
    pub fn uniform(
        title: impl Into<String>,
        x_desc: impl Into<String>,
        y_desc: impl Into<String>,
        x0: f64,
        dx: f64,
        y: &[f64],
    ) -> Self {
        Self {
            title: title.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            points: thin_max(y, MAX_LINE_POINTS)
                .into_iter()
                .map(|(i, v)| (x0 + i as f64 * dx, v))
                .collect(),
        }
    }

    /// The line as SVG (1100 × 360).
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without points, [`FigureError::NotFinite`] for a non-finite point,
    /// [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "line";
        if self.points.is_empty() {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "point",
            });
        }
        if let Some(p) = self
            .points
            .iter()
            .find(|p| !(p.0.is_finite() && p.1.is_finite()))
        {
            return Err(FigureError::NotFinite {
                figure: NAME,
                what: "point",
                value: if p.0.is_finite() { p.1 } else { p.0 },
            });
        }
        let (x0, x1) = self
            .points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        let (y0, y1) = self
            .points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.1), b.max(p.1))
            });
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        let pad = if y1 > y0 { 0.05 * (y1 - y0) } else { 1.0 };
        svg_string(NAME, 1100, 360, |root| {
            let mut chart = ChartBuilder::on(root)
                .caption(&self.title, (FONT, 16))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_desc(self.x_desc.as_str())
                .y_desc(self.y_desc.as_str())
                .label_style((FONT, 14))
                .y_label_formatter(&|v| format!("{v:.3e}"))
                .draw()?;
            chart.draw_series(LineSeries::new(
                self.points.iter().copied(),
                PALETTE[0].stroke_width(1),
            ))?;
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_confusion_matrix_counts_what_the_tally_counted() {
        let mut t = ReplayTally::default();
        t.add(Some("inner"), false, Some("inner"));
        t.add(Some("inner"), false, Some("inner"));
        t.add(Some("outer"), false, Some("inner"));
        t.add(None, false, Some("outer"));
        let f = ConfusionFigure::from_tally(&t).unwrap();
        assert_eq!(f.labels, vec!["inner", "outer"]);
        assert_eq!(f.verdicts, vec!["inner", "outer", "undecided"]);
        assert_eq!(f.counts, vec![vec![2, 1, 0], vec![0, 0, 1]]);
        let svg = f.to_svg().unwrap();
        assert!(svg.contains("\n2\n") && svg.contains("undecided"), "{svg}");
        assert!(ConfusionFigure::from_tally(&ReplayTally::default()).is_none());
    }

    #[test]
    fn bars_keep_the_largest_first() {
        let names = vec!["a".to_owned(), "b".to_owned()];
        let f = BarFigure::top("t", &names, &[0.1, 0.5, 0.3], 2);
        assert_eq!(f.bars, vec![("b".to_owned(), 0.5), ("f2".to_owned(), 0.3)]);
        assert!(f.to_svg().unwrap().contains("\nb\n"));
        let l = LineFigure::uniform("x", "Hz", "a", 0.0, 1.0, &[1.0, f64::NAN]);
        assert!(matches!(l.to_svg(), Err(FigureError::NotFinite { .. })));
    }
}
