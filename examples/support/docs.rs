//! Generated sections of docs/benchmarks.md, shared by the harnesses: the
//! text between `<!-- BEGIN generated: NAME -->` and
//! `<!-- END generated: NAME -->` is replaced, so tables are never typed in.

use std::path::Path;

/// `text` with the body of section `name` replaced by `body`.
pub fn replace_section(text: &str, name: &str, body: &str) -> String {
    let (begin, end) = (
        format!("<!-- BEGIN generated: {name} -->\n"),
        format!("<!-- END generated: {name} -->"),
    );
    let a = text
        .find(&begin)
        .unwrap_or_else(|| panic!("docs/benchmarks.md lacks {begin}"))
        + begin.len();
    let b = text
        .find(&end)
        .unwrap_or_else(|| panic!("docs/benchmarks.md lacks {end}"));
    format!("{}{body}{}", &text[..a], &text[b..])
}

/// Rewrites section `name` of the Markdown file at `path`.
#[allow(dead_code)]
pub fn write_section(path: &Path, name: &str, body: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, replace_section(&text, name, body)).unwrap();
}

/// Registers DejaVu Sans (Debian's `fonts-dejavu-core`) as the plots'
/// "sans-serif"; false, with a message, where it is not installed (the plot
/// is then not drawn).
#[allow(dead_code)]
pub fn plot_font() -> bool {
    let font = ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"]
        .iter()
        .find_map(|p| std::fs::read(p).ok());
    let Some(font) = font else {
        eprintln!("no DejaVuSans.ttf (Debian: apt-get install fonts-dejavu-core): the plot is not drawn");
        return false;
    };
    plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        Box::leak(font.into_boxed_slice()),
    )
    .unwrap_or_else(|_| panic!("DejaVuSans.ttf is not a font"));
    true
}

/// A PSNR plot against a quantity on a log-scale x axis, as the harnesses
/// draw them for docs/benchmarks.md.
#[allow(dead_code)]
pub struct LogPlot<'a> {
    /// Caption.
    pub title: &'a str,
    /// Label of the x axis.
    pub x_desc: &'a str,
    /// Labels along x.
    pub x_labels: usize,
    /// The x range is (smallest · lo, largest · hi).
    pub x_margin: (f64, f64),
    /// Where the legend goes.
    pub legend: plotters::chart::SeriesLabelPosition,
    /// A horizontal reference line (label, PSNR), thin and grey.
    pub reference: Option<(&'a str, f64)>,
}

/// One line of a [`log_plot`]: label, line width, points (x, PSNR).
#[allow(dead_code)]
pub type Series = (String, u32, Vec<(f64, f64)>);

/// Draws `series` (label, line width, points (x, PSNR)) into the PNG at
/// `file`; nothing where the plot font is missing ([`plot_font`]).
#[allow(dead_code)]
pub fn log_plot(file: &Path, plot: &LogPlot, series: &[Series]) {
    use plotters::prelude::*;
    if !plot_font() {
        return;
    }
    let (w, h) = (960u32, 600u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).unwrap();
        let start = match plot.reference {
            Some((_, y)) => (f64::INFINITY, 1.0f64, y, y),
            None => (f64::INFINITY, 1.0f64, f64::INFINITY, 0.0f64),
        };
        let (xmin, xmax, ymin, ymax) = series.iter().flat_map(|s| s.2.iter()).fold(start, |(a, b, c, d), p| {
            (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1))
        });
        let (x0, x1) = (xmin * plot.x_margin.0, xmax * plot.x_margin.1);
        let mut chart = ChartBuilder::on(&root)
            .caption(plot.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((x0..x1).log_scale(), (ymin - 0.5).floor()..(ymax + 0.5).ceil())
            .unwrap();
        chart
            .configure_mesh()
            .x_desc(plot.x_desc)
            .x_labels(plot.x_labels)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("PSNR (dB)")
            .label_style(("sans-serif", 14))
            .draw()
            .unwrap();
        if let Some((label, y)) = plot.reference {
            let grey = RGBColor(120, 120, 120).stroke_width(1);
            chart
                .draw_series(LineSeries::new([(x0, y), (x1, y)], grey))
                .unwrap()
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        }
        for (n, (label, width, p)) in series.iter().enumerate() {
            let colour = Palette99::pick(n).to_rgba();
            let style = colour.stroke_width(*width);
            chart
                .draw_series(LineSeries::new(p.iter().copied(), style))
                .unwrap()
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            chart
                .draw_series(p.iter().map(|&q| Circle::new(q, 1 + *width as i32, colour.filled())))
                .unwrap();
        }
        chart
            .configure_series_labels()
            .position(plot.legend.clone())
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .unwrap();
        root.present().unwrap();
    }
    image::RgbImage::from_raw(w, h, buf).unwrap().save(file).unwrap();
}
