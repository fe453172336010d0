//! What the report's figures share, drawn with plotters into SVG (`report::accuracy_svg`,
//! `report::timeline_svg`, `avoid::avoidance_svg`): the colours, the legend beside a chart,
//! drawing errors. Text is escaped by plotters' SVG backend (scene and system names are the
//! user's).

use plotters::element::DashedPathElement;
use plotters::prelude::*;

/// Paul Tol's bright qualitative scheme: one colour per system.
pub(crate) const COLOURS: [RGBColor; 6] = [
    RGBColor(0x44, 0x77, 0xaa),
    RGBColor(0xee, 0x66, 0x77),
    RGBColor(0x22, 0x88, 0x33),
    RGBColor(0xcc, 0xbb, 0x44),
    RGBColor(0x66, 0xcc, 0xee),
    RGBColor(0xaa, 0x33, 0x77),
];

/// A drawing error as an I/O error (the report's writer returns those).
pub(crate) fn failed<E: std::fmt::Debug>(e: E) -> std::io::Error {
    std::io::Error::other(format!("cannot draw the figure: {e:?}"))
}

/// How a legend entry shows its series.
#[derive(Clone, Copy)]
pub(crate) enum Swatch {
    /// A filled square (bars, groups of lines).
    Square,
    /// A short stroke (a line).
    Line,
    /// A dashed stroke.
    Dashed,
}

/// A legend beside a chart, in `area` (its own drawing area): a swatch and a name per entry.
pub(crate) fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    entries: &[(&str, RGBColor, Swatch)],
) -> std::io::Result<()> {
    let style = ("sans-serif", 12).into_font().color(&BLACK);
    for (i, (name, colour, swatch)) in entries.iter().enumerate() {
        let y = 12 + 18 * i as i32;
        match swatch {
            Swatch::Line => area
                .draw(&PathElement::new(
                    vec![(6, y), (22, y)],
                    colour.stroke_width(2),
                ))
                .map_err(failed)?,
            Swatch::Dashed => area
                .draw(&DashedPathElement::new(
                    vec![(6, y), (22, y)],
                    3,
                    2,
                    colour.stroke_width(2),
                ))
                .map_err(failed)?,
            Swatch::Square => area
                .draw(&Rectangle::new([(8, y - 5), (18, y + 5)], colour.filled()))
                .map_err(failed)?,
        }
        area.draw(&Text::new(name.to_string(), (28, y - 6), style.clone()))
            .map_err(failed)?;
    }
    Ok(())
}
