//! Video: MJPEG-in-AVI files, JPEG rasters,
//! de-interlacing, and the LED check on sync.

pub mod avi;
pub mod clip;
pub mod led;
pub mod live;
pub mod tracking;

use crate::protocol::image::RgbImage;

/// Splits an interlaced frame into its two fields, each line-doubled back
/// to full height ("bob"): 25 interlaced frames per second become 50 fields.
/// The even field was exposed first.
pub fn deinterlace(frame: &RgbImage) -> [RgbImage; 2] {
    let row = frame.width * 3;
    let mut fields = [
        RgbImage::new(frame.width, frame.height),
        RgbImage::new(frame.width, frame.height),
    ];
    for (parity, field) in fields.iter_mut().enumerate() {
        for y in 0..frame.height {
            // Take the field's own line, or the nearest one of the same parity.
            let src = if y % 2 == parity {
                y
            } else if parity == 1 && y + 1 < frame.height {
                y + 1
            } else {
                y.saturating_sub(1)
            };
            field.data[y * row..(y + 1) * row]
                .copy_from_slice(&frame.data[src * row..(src + 1) * row]);
        }
    }
    fields
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_take_alternate_lines() {
        let mut f = RgbImage::new(2, 4);
        for y in 0..4 {
            f.set(0, y, [y as u8 * 10, 0, 0]);
        }
        let [even, odd] = deinterlace(&f);
        assert_eq!(
            (0..4).map(|y| even.get(0, y)[0]).collect::<Vec<_>>(),
            vec![0, 0, 20, 20]
        );
        assert_eq!(
            (0..4).map(|y| odd.get(0, y)[0]).collect::<Vec<_>>(),
            vec![10, 10, 30, 30]
        );
    }
}
