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
