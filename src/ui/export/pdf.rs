//! The one-page PDF report: the figure as a JPEG (DCT) image filling an A4
//! landscape page, a title and a footer in Helvetica (one of the PDF
//! standard fonts, so nothing is embedded).

use crate::protocol::image::RgbImage;
use pdf_writer::{Content, Filter, Finish, Name, Pdf, Rect, Ref, Str};

/// A4 landscape, points.
const PAGE: (f32, f32) = (842.0, 595.0);
const MARGIN: f32 = 24.0;

/// Text Helvetica's standard encoding shows as written: the non-ASCII
/// characters of the figure's labels spelled out.
fn ascii(s: &str) -> String {
    s.replace('·', "-")
        .replace('±', "+/-")
        .replace(['–', '—'], "-")
        .replace('η', "eta")
        .replace('×', "x")
        .chars()
        .map(|c| if c.is_ascii() { c } else { '?' })
        .collect()
}

/// The PDF's bytes: `image` scaled to the page below a one-line title.
pub fn one_page(image: &RgbImage, title: &str, footer: &str) -> Result<Vec<u8>, String> {
    let jpeg = image.encode_jpeg(90).map_err(|e| format!("PDF: {e}"))?;
    let (catalog, tree, page_id, image_id, content_id, font_id) = (
        Ref::new(1),
        Ref::new(2),
        Ref::new(3),
        Ref::new(4),
        Ref::new(5),
        Ref::new(6),
    );
    let (im, font) = (Name(b"Im1"), Name(b"F1"));
    let mut pdf = Pdf::new();
    pdf.catalog(catalog).pages(tree);
    pdf.pages(tree).kids([page_id]).count(1);
    let mut page = pdf.page(page_id);
    page.media_box(Rect::new(0.0, 0.0, PAGE.0, PAGE.1));
    page.parent(tree);
    page.contents(content_id);
    let mut res = page.resources();
    res.x_objects().pair(im, image_id);
    res.fonts().pair(font, font_id);
    res.finish();
    page.finish();
    pdf.type1_font(font_id).base_font(Name(b"Helvetica"));
    let mut x = pdf.image_xobject(image_id, &jpeg);
    x.filter(Filter::DctDecode);
    x.width(image.width as i32);
    x.height(image.height as i32);
    x.color_space().device_rgb();
    x.bits_per_component(8);
    x.finish();
    // The image below the title, as large as fits, centred.
    let (title_h, foot_h) = (26.0, 16.0);
    let (bw, bh) = (
        PAGE.0 - 2.0 * MARGIN,
        PAGE.1 - 2.0 * MARGIN - title_h - foot_h,
    );
    let aspect = image.width as f32 / image.height.max(1) as f32;
    let (w, h) = if bw / bh > aspect {
        (bh * aspect, bh)
    } else {
        (bw, bw / aspect)
    };
    let (ix, iy) = ((PAGE.0 - w) / 2.0, MARGIN + foot_h);
    let mut c = Content::new();
    c.save_state();
    c.transform([w, 0.0, 0.0, h, ix, iy]);
    c.x_object(im);
    c.restore_state();
    let text = |c: &mut Content, x: f32, y: f32, size: f32, s: &str| {
        c.begin_text();
        c.set_font(font, size);
        c.next_line(x, y);
        c.show(Str(ascii(s).as_bytes()));
        c.end_text();
    };
    text(
        &mut c,
        MARGIN,
        PAGE.1 - MARGIN - 14.0,
        14.0,
        &format!("poolside feedback report - {title}"),
    );
    text(&mut c, MARGIN, MARGIN, 8.0, footer);
    pdf.stream(content_id, &c.finish());
    Ok(pdf.finish())
}
