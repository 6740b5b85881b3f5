//! The verdict timeline of one sensor: the class and the component of every window over time (against
//! the label where the log has one), the belief and the conflict, and the alarm level.

use plotters::prelude::*;
use robodiag::AlarmLevel;

use crate::figure::{
    FONT, FigureError, LABEL, PALETTE, RIGHT, UNLABELLED, WRONG, alarm_colour, svg_string,
};

/// Most windows drawn per timeline; a longer one keeps every k-th window ([`TimelineFigure::thinned`]).
pub const MAX_TIMELINE_POINTS: usize = 1500;

/// One window's verdict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimelinePoint {
    /// Window end, s (from the sensor's first sample, or any origin the caller picks).
    pub t_s: f64,
    /// The class (index into [`TimelineFigure::classes`]); `None`: undecided.
    pub class: Option<usize>,
    /// The label's class (index into [`TimelineFigure::classes`]).
    pub label: Option<usize>,
    /// The component (index into [`TimelineFigure::components`]); `None`: undecided or no taxonomy.
    pub component: Option<usize>,
    /// The label's component.
    pub label_component: Option<usize>,
    /// Belief of the class.
    pub belief: f64,
    /// Conflict of the combination.
    pub conflict: f64,
    /// The sensor's alarm level after the window.
    pub alarm: AlarmLevel,
}

/// The figure's data.
#[derive(Debug, Clone, PartialEq)]
pub struct TimelineFigure {
    /// The title (the sensor).
    pub title: String,
    /// Class names (the bundle's and the labels').
    pub classes: Vec<String>,
    /// Component names (empty: the bundle has no taxonomy, no component panel).
    pub components: Vec<String>,
    /// The windows in time order.
    pub points: Vec<TimelinePoint>,
    /// Every how many windows one is drawn (1: all).
    pub stride: usize,
}

impl TimelineFigure {
    /// The figure with at most `max` points: every k-th window when there are more (the stride is
    /// recorded for the caption).
    pub fn thinned(mut self, max: usize) -> Self {
        if max > 0 && self.points.len() > max {
            let k = self.points.len().div_ceil(max);
            self.points = self.points.iter().step_by(k).copied().collect();
            self.stride *= k;
        }
        self
    }

    /// The figure as SVG (1100 wide): a class panel, a component panel (with a taxonomy), belief and
    /// conflict, and the alarm strip.
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without points, [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "timeline";
        if self.points.is_empty() {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "verdict",
            });
        }
        let t0 = self
            .points
            .iter()
            .map(|p| p.t_s)
            .fold(f64::INFINITY, f64::min);
        let t1 = self
            .points
            .iter()
            .map(|p| p.t_s)
            .fold(f64::NEG_INFINITY, f64::max);
        let (t0, t1) = if t1 > t0 {
            (t0, t1)
        } else {
            (t0 - 0.5, t0 + 0.5)
        };
        let pad = (t1 - t0) * 0.01;
        let x = (t0 - pad)..(t1 + pad);
        let row = 17u32;
        let class_h = 60 + row * (self.classes.len() as u32 + 1);
        let comp_h = if self.components.is_empty() {
            0
        } else {
            50 + row * (self.components.len() as u32 + 1)
        };
        let belief_h = 170;
        let alarm_h = 70;
        let height = 30 + class_h + comp_h + belief_h + alarm_h;
        let y_area = 130;
        svg_string(NAME, 1100, height, |root| {
            let root = root.titled(&self.title, (FONT, 18))?;
            let (class_area, rest) = root.split_vertically(class_h);
            let (comp_area, rest) = rest.split_vertically(comp_h);
            let (belief_area, alarm_area) = rest.split_vertically(belief_h);
            categorical(
                &class_area,
                "class (○ verdict: green right, red wrong, blue unlabelled; ▬ label)",
                &self.classes,
                x.clone(),
                y_area,
                self.points.iter().map(|p| (p.t_s, p.class, p.label)),
            )?;
            if !self.components.is_empty() {
                categorical(
                    &comp_area,
                    "component",
                    &self.components,
                    x.clone(),
                    y_area,
                    self.points
                        .iter()
                        .map(|p| (p.t_s, p.component, p.label_component)),
                )?;
            }
            let mut chart = ChartBuilder::on(&belief_area)
                .caption("belief (blue) and conflict (orange)", (FONT, 14))
                .margin_left(10)
                .margin_right(20)
                .x_label_area_size(25)
                .y_label_area_size(y_area)
                .build_cartesian_2d(x.clone(), 0.0..1.0)?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .y_labels(5)
                .label_style((FONT, 14))
                .draw()?;
            chart.draw_series(LineSeries::new(
                self.points
                    .iter()
                    .map(|p| (p.t_s, p.belief.clamp(0.0, 1.0))),
                PALETTE[0].stroke_width(2),
            ))?;
            chart.draw_series(LineSeries::new(
                self.points
                    .iter()
                    .map(|p| (p.t_s, p.conflict.clamp(0.0, 1.0))),
                PALETTE[4].stroke_width(2),
            ))?;
            let mut chart = ChartBuilder::on(&alarm_area)
                .caption(
                    "alarm level (green ok, amber warn, red error, grey stale)",
                    (FONT, 14),
                )
                .margin_left(10)
                .margin_right(20)
                .x_label_area_size(30)
                .y_label_area_size(y_area)
                .build_cartesian_2d(x.clone(), 0.0..1.0)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .y_labels(0)
                .x_desc("time (s)")
                .label_style((FONT, 14))
                .draw()?;
            // Each window's level from its end to the next window's end.
            let ends: Vec<f64> = self
                .points
                .iter()
                .skip(1)
                .map(|p| p.t_s)
                .chain(std::iter::once(t1 + pad))
                .collect();
            chart.draw_series(self.points.iter().zip(&ends).map(|(p, &end)| {
                Rectangle::new([(p.t_s, 0.0), (end, 1.0)], alarm_colour(p.alarm).filled())
            }))?;
            Ok(())
        })
    }
}

/// A categorical panel: one row per name (and `undecided` at the bottom), each window's value as a
/// circle coloured against its label, each label as a grey bar behind it.
fn categorical<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    names: &[String],
    x: std::ops::Range<f64>,
    y_area: u32,
    points: impl Iterator<Item = (f64, Option<usize>, Option<usize>)> + Clone,
) -> Result<(), plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>> {
    let n = names.len() as i32;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 14))
        .margin_left(10)
        .margin_right(20)
        .x_label_area_size(25)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x, -1..n)?;
    let label = |y: &i32| match usize::try_from(*y) {
        Ok(i) => names.get(i).cloned().unwrap_or_default(),
        Err(_) => "undecided".to_owned(),
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .y_labels(names.len() + 2)
        .y_label_formatter(&label)
        .label_style((FONT, 14))
        .draw()?;
    let row = |c: Option<usize>| c.map_or(-1, |i| i32::try_from(i).unwrap_or(-1));
    chart.draw_series(points.clone().filter_map(|(t, _, l)| {
        l.map(|l| {
            EmptyElement::at((t, row(Some(l)))) + Rectangle::new([(-5, -4), (5, 4)], LABEL.filled())
        })
    }))?;
    chart.draw_series(points.map(|(t, c, l)| {
        let colour = match l {
            None => UNLABELLED,
            Some(l) if Some(l) == c => RIGHT,
            Some(_) => WRONG,
        };
        Circle::new((t, row(c)), 3, colour.filled())
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(t: f64, class: Option<usize>) -> TimelinePoint {
        TimelinePoint {
            t_s: t,
            class,
            label: Some(0),
            component: class,
            label_component: Some(0),
            belief: 0.9,
            conflict: 0.1,
            alarm: AlarmLevel::Warn,
        }
    }

    #[test]
    fn a_timeline_draws_and_thins() {
        let f = TimelineFigure {
            title: "s".into(),
            classes: vec!["normal".into(), "inner".into()],
            components: vec!["normal".into(), "inner_race".into()],
            points: (0..5000)
                .map(|i| point(f64::from(i) * 0.1, (i % 7 != 0).then_some(i as usize % 2)))
                .collect(),
            stride: 1,
        }
        .thinned(MAX_TIMELINE_POINTS);
        assert!(f.points.len() <= MAX_TIMELINE_POINTS);
        assert_eq!(f.stride, 4);
        let svg = f.to_svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("undecided") && svg.contains("inner_race"));
        // The warn level's colour fills the alarm strip.
        assert!(svg.contains(&crate::figure::svg_colour(alarm_colour(AlarmLevel::Warn))));
        let empty = TimelineFigure {
            points: Vec::new(),
            ..f
        };
        assert!(matches!(empty.to_svg(), Err(FigureError::Empty { .. })));
    }
}
