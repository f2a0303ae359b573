//! Figures as SVG and PNG from one drawing: every plot is drawn once by plotters into an
//! SVG document, and the PNG is that document rasterised by resvg at twice its size, so
//! the two files never disagree. Lines of no length (plotters' dashed series can end in a
//! dash whose ends round to one pixel) are dropped from the document before either file is
//! written: they draw nothing, and resvg cannot stroke them.
//!
//! Text in the PNG needs a system font: fontconfig's usual folders are searched and
//! `sans-serif` is mapped to DejaVu Sans (Debian's `fonts-dejavu-core`) when it is there,
//! else to the first face found. With no font at all the PNG is still written, without
//! its text, and a warning says so; the SVG keeps its text either way.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use resvg::{tiny_skia, usvg};

use crate::report::ReportError;
use join_env::write_atomic;

/// The PNG's pixels per SVG unit.
const PNG_SCALE: f32 = 2.0;

/// The font database, loaded once per process (scanning the system fonts takes a while).
fn fonts() -> &'static std::sync::Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<std::sync::Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_system_fonts();
        let family = db
            .faces()
            .flat_map(|face| face.families.iter().map(|(name, _)| name.clone()))
            .find(|name| name == "DejaVu Sans")
            .or_else(|| {
                db.faces()
                    .find_map(|face| face.families.first().map(|(name, _)| name.clone()))
            });
        match family {
            Some(family) => db.set_sans_serif_family(family),
            None => tracing::warn!("no system font found: PNG figures are written without text"),
        }
        std::sync::Arc::new(db)
    })
}

/// Colours of a figure's series (policies, variants) in order: Okabe and Ito's palette,
/// which colour-blind readers tell apart, grey and yellow last.
pub const SERIES_COLOURS: [plotters::style::RGBColor; 8] = {
    use plotters::style::RGBColor;
    [
        RGBColor(0, 114, 178),
        RGBColor(213, 94, 0),
        RGBColor(0, 158, 115),
        RGBColor(204, 121, 167),
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(90, 90, 90),
        RGBColor(240, 228, 66),
    ]
};

/// The x-axis label of a bar chart with one category per integer position: `labels[i]`
/// at `x == i`, nothing between.
pub fn category_label(labels: &[String], x: f64) -> String {
    let index = x.round();
    if (x - index).abs() < 1e-6 && index >= 0.0 {
        labels.get(index as usize).cloned().unwrap_or_default()
    } else {
        String::new()
    }
}

/// How a legend entry shows its series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegendMark {
    /// A filled square (bars).
    Box,
    /// A short line (curves).
    Line,
    /// A short dashed line (dashed curves).
    DashedLine,
}

/// Draws legend entry number `row` (from the top) into a figure's legend column.
pub fn legend_entry(
    area: &plotters::drawing::DrawingArea<
        plotters::backend::SVGBackend<'_>,
        plotters::coord::Shift,
    >,
    row: usize,
    mark: LegendMark,
    colour: plotters::style::RGBColor,
    label: &str,
) -> Result<(), String> {
    use plotters::prelude::*;
    let y = 50 + 22 * i32::try_from(row).unwrap_or(0);
    match mark {
        LegendMark::Box => area.draw(&Rectangle::new([(8, y - 6), (20, y + 6)], colour.filled())),
        LegendMark::Line => area.draw(&PathElement::new(
            vec![(6, y), (26, y)],
            colour.stroke_width(2),
        )),
        LegendMark::DashedLine => [(6, 14), (18, 26)].into_iter().try_for_each(|(a, b)| {
            area.draw(&PathElement::new(
                vec![(a, y), (b, y)],
                colour.stroke_width(2),
            ))
        }),
    }
    .map_err(|e| e.to_string())?;
    area.draw(&Text::new(
        label,
        (32, y - 7),
        ("sans-serif", 13).into_font(),
    ))
    .map_err(|e| e.to_string())
}

/// Rasterises an SVG document into PNG bytes.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, String> {
    let options = usvg::Options {
        fontdb: std::sync::Arc::clone(fonts()),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| format!("SVG not readable: {e}"))?;
    let size = tree.size();
    let width = (size.width() * PNG_SCALE).ceil() as u32;
    let height = (size.height() * PNG_SCALE).ceil() as u32;
    let mut pixmap = tiny_skia::Pixmap::new(width.max(1), height.max(1))
        .ok_or_else(|| format!("no {width}x{height} pixel buffer"))?;
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(PNG_SCALE, PNG_SCALE),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| format!("PNG encoding: {e}"))
}

/// `svg` without its polylines of no length: every point of the line the same. plotters'
/// SVG backend writes one element per line, so the document is filtered line by line.
fn without_empty_lines(svg: &str) -> String {
    let empty = |line: &str| {
        let Some(points) = line
            .trim_start()
            .strip_prefix("<polyline ")
            .and_then(|rest| rest.split_once("points=\""))
            .and_then(|(_, rest)| rest.split_once('"'))
            .map(|(points, _)| points)
        else {
            return false;
        };
        let mut points = points.split_whitespace();
        points
            .next()
            .is_some_and(|first| points.all(|point| point == first))
    };
    let mut kept: String = svg
        .lines()
        .filter(|line| !empty(line))
        .collect::<Vec<_>>()
        .join("\n");
    if svg.ends_with('\n') {
        kept.push('\n');
    }
    kept
}

/// Writes `svg` to `svg_path` and its rasterised copy next to it (same name, `.png`),
/// each atomically, without lines of no length; returns the PNG's path.
pub fn write_svg_and_png(svg_path: &Path, svg: &str) -> Result<PathBuf, ReportError> {
    let svg = without_empty_lines(svg);
    write_atomic(svg_path, svg.as_bytes())?;
    let png_path = svg_path.with_extension("png");
    let png = svg_to_png(&svg).map_err(|message| ReportError::Plot {
        path: png_path.clone(),
        message,
    })?;
    write_atomic(&png_path, &png)?;
    Ok(png_path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawing_becomes_a_png_of_twice_its_size_with_its_pixels() {
        let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="40" height="30">
            <rect x="0" y="0" width="40" height="30" fill="#ffffff"/>
            <rect x="10" y="5" width="10" height="10" fill="#d52c2c"/></svg>"##;
        let png = svg_to_png(svg).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // IHDR: width and height, big-endian, right after the 8-byte signature and header.
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((width, height), (80, 60));
        let pixmap = tiny_skia::Pixmap::decode_png(&png).unwrap();
        let red = pixmap.pixel(30, 20).unwrap();
        assert_eq!((red.red(), red.green(), red.blue()), (213, 44, 44));
        let white = pixmap.pixel(5, 5).unwrap();
        assert_eq!((white.red(), white.green(), white.blue()), (255, 255, 255));
    }

    #[test]
    fn text_is_drawn_when_a_system_font_is_there() {
        if fonts().faces().next().is_none() {
            // Nothing to draw text with on this machine; the module doc says so.
            return;
        }
        let blank = r##"<svg xmlns="http://www.w3.org/2000/svg" width="120" height="40">
            <rect width="120" height="40" fill="#ffffff"/></svg>"##;
        let text = r##"<svg xmlns="http://www.w3.org/2000/svg" width="120" height="40">
            <rect width="120" height="40" fill="#ffffff"/>
            <text x="4" y="28" font-family="sans-serif" font-size="20">success</text></svg>"##;
        let dark = |svg: &str| {
            let pixmap = tiny_skia::Pixmap::decode_png(&svg_to_png(svg).unwrap()).unwrap();
            pixmap.pixels().iter().filter(|p| p.red() < 128).count()
        };
        assert_eq!(dark(blank), 0);
        assert!(dark(text) > 100, "the text left {} dark pixels", dark(text));
    }

    /// A polyline whose points are all one is dropped from both files; every other element,
    /// a line of two distinct points included, is kept as it was.
    #[test]
    fn lines_of_no_length_are_dropped() {
        let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="40" height="30">
<polyline fill="none" stroke="#009E73" points="10,5 14,9 "/>
<polyline fill="none" stroke="#009E73" points="20,7 20,7 "/>
<polyline fill="none" stroke="#009E73" points="22,7 "/>
<rect x="0" y="0" width="4" height="4" fill="#ffffff"/>
</svg>
"##;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lines.svg");
        write_svg_and_png(&path, svg).unwrap();
        let written = std::fs::read_to_string(&path).unwrap();
        let expected: String = svg
            .lines()
            .filter(|l| !l.contains("20,7 20,7") && !l.contains("\"22,7 \""))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(written, expected);
        assert!(path.with_extension("png").exists());
    }

    #[test]
    fn a_broken_document_is_an_error_naming_the_png() {
        let dir = tempfile::tempdir().unwrap();
        let err = write_svg_and_png(&dir.path().join("rates.svg"), "<svg").unwrap_err();
        assert!(err.to_string().contains("rates.png"), "{err}");
    }
}
