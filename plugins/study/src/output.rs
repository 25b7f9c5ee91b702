//! Study outputs: a table written as CSV and as markdown, and line/point charts as PNG (the
//! charts are public: `simulate --report` draws with them too).

use super::StudyError;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Rows of strings under a header: written both as `name.csv` and `name.md`.
pub(crate) struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Table {
        Table {
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }

    fn csv(&self) -> String {
        let line = |cells: &[String]| cells.join(",") + "\n";
        let mut s = line(&self.header);
        for r in &self.rows {
            s += &line(r);
        }
        s
    }

    fn markdown(&self, title: &str, intro: &str) -> String {
        let line = |cells: &[String]| format!("| {} |\n", cells.join(" | "));
        let mut s = format!("# {title}\n\n{intro}\n\n");
        s += &line(&self.header);
        s += &format!("|{}\n", "---|".repeat(self.header.len()));
        for r in &self.rows {
            s += &line(r);
        }
        s
    }

    /// Writes `dir/name.csv` and `dir/name.md`.
    pub fn write(
        &self,
        dir: &Path,
        name: &str,
        title: &str,
        intro: &str,
    ) -> Result<(), StudyError> {
        write_file(&dir.join(format!("{name}.csv")), &self.csv())?;
        write_file(
            &dir.join(format!("{name}.md")),
            &self.markdown(title, intro),
        )
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), StudyError> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|source| StudyError::Io {
            path: parent.to_path_buf(),
            source,
        })?;
    }
    std::fs::write(path, text).map_err(|source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Formats a number with `digits` decimals.
pub(crate) fn f(v: f64, digits: usize) -> String {
    format!("{v:.digits$}")
}

/// Formats a number in scientific notation.
pub(crate) fn e(v: f64) -> String {
    format!("{v:.2e}")
}

/// How a series is drawn.
#[derive(Clone, Copy, PartialEq)]
pub enum Style {
    Line,
    Points,
}

pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// A 2D chart; with `log_y` the y values are drawn as log10 (ticks labelled with the value).
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Smallest value drawn on a log axis.
const LOG_FLOOR: f64 = 1e-12;
const SIZE: (u32, u32) = (800, 500);
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];

impl Chart {
    fn y(&self, v: f64) -> f64 {
        if self.log_y {
            v.max(LOG_FLOOR).log10()
        } else {
            v
        }
    }

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for &(x, y) in pts {
            let y = self.y(y);
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        if !x0.is_finite() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let pad = |a: f64, b: f64| {
            let m = ((b - a) * 0.05).max(1e-9);
            (a - m, b + m)
        };
        let (y0, y1) = if self.log_y {
            (y0.floor(), y1.ceil().max(y0.floor() + 1.0))
        } else {
            pad(y0.min(0.0), y1)
        };
        (pad(x0, x1), (y0, y1))
    }

    /// Draws the chart into `path` (800×500 PNG).
    pub fn write(&self, path: &Path) -> Result<(), StudyError> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|source| StudyError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        self.draw(path).map_err(|message| StudyError::Plot {
            path: PathBuf::from(path),
            message,
        })
    }

    fn draw(&self, path: &Path) -> Result<(), String> {
        let root = BitMapBackend::new(path, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let ((x0, x1), (y0, y1)) = self.ranges();
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        let log = self.log_y;
        let y_fmt = move |v: &f64| {
            if log {
                format!("{:.1e}", 10f64.powf(*v))
            } else {
                format!("{v:.3}")
            }
        };
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .y_label_formatter(&y_fmt)
            .draw()
            .map_err(|e| e.to_string())?;
        for (k, s) in self.series.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            let pts: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (x, self.y(y))).collect();
            let drawn = match s.style {
                Style::Line => chart.draw_series(LineSeries::new(pts, color.stroke_width(2))),
                Style::Points => {
                    chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, color.filled())))
                }
            }
            .map_err(|e| e.to_string())?;
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_writes_csv_and_markdown() {
        let mut t = Table::new(&["a", "b"]);
        t.push(vec!["1".into(), "2".into()]);
        assert_eq!(t.csv(), "a,b\n1,2\n");
        let md = t.markdown("T", "intro");
        assert!(md.contains("| a | b |\n|---|---|\n| 1 | 2 |\n"), "{md}");
    }

    #[test]
    fn log_axis_ranges_cover_whole_decades() {
        let chart = Chart {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            log_y: true,
            series: vec![Series {
                label: "s".into(),
                points: vec![(0.0, 0.003), (5.0, 20.0)],
                style: Style::Line,
            }],
        };
        let (_, (y0, y1)) = chart.ranges();
        assert_eq!((y0, y1), (-3.0, 2.0));
    }
}
