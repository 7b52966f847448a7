//! An RGB raster and JPEG encoding/decoding.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ImageError {
    #[error("JPEG encoding failed: {0}")]
    Encode(String),
    #[error("JPEG decoding failed: {0}")]
    Decode(String),
    #[error("image is {got} bytes, expected {expected} for {width}×{height} RGB")]
    Size {
        got: usize,
        expected: usize,
        width: usize,
        height: usize,
    },
}

/// 8-bit RGB, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }

    pub fn from_raw(width: usize, height: usize, data: Vec<u8>) -> Result<Self, ImageError> {
        let expected = width * height * 3;
        if data.len() != expected {
            return Err(ImageError::Size {
                got: data.len(),
                expected,
                width,
                height,
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, c: [u8; 3]) {
        let i = (y * self.width + x) * 3;
        self.data[i..i + 3].copy_from_slice(&c);
    }

    /// Mean of each channel over a rectangle (clipped to the image).
    pub fn mean_rgb(&self, x0: usize, y0: usize, w: usize, h: usize) -> [f64; 3] {
        let (x1, y1) = ((x0 + w).min(self.width), (y0 + h).min(self.height));
        let mut s = [0u64; 3];
        let mut n = 0u64;
        for y in y0.min(y1)..y1 {
            let row = &self.data[(y * self.width + x0) * 3..(y * self.width + x1) * 3];
            for px in row.chunks_exact(3) {
                s[0] += px[0] as u64;
                s[1] += px[1] as u64;
                s[2] += px[2] as u64;
            }
            n += (x1 - x0) as u64;
        }
        let n = n.max(1) as f64;
        [s[0] as f64 / n, s[1] as f64 / n, s[2] as f64 / n]
    }

    pub fn encode_jpeg(&self, quality: u8) -> Result<Vec<u8>, ImageError> {
        let mut out = Vec::with_capacity(self.width * self.height / 4);
        let enc = jpeg_encoder::Encoder::new(&mut out, quality);
        enc.encode(
            &self.data,
            self.width as u16,
            self.height as u16,
            jpeg_encoder::ColorType::Rgb,
        )
        .map_err(|e| ImageError::Encode(e.to_string()))?;
        Ok(out)
    }

    pub fn decode_jpeg(bytes: &[u8]) -> Result<Self, ImageError> {
        use zune_jpeg::JpegDecoder;
        use zune_jpeg::zune_core::colorspace::ColorSpace;
        use zune_jpeg::zune_core::options::DecoderOptions;
        let opts = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
        let mut d = JpegDecoder::new_with_options(bytes, opts);
        // zune-jpeg 0.4 asserts (panics) on some damaged files, e.g. a
        // chroma sampling factor of 1×4 (found by `poolside bench fuzz
        // --target avi`): a damaged frame is an error, not a dead thread.
        let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let data = d
                .decode()
                .map_err(|e| ImageError::Decode(format!("{e:?}")))?;
            let (w, h) = d
                .dimensions()
                .ok_or_else(|| ImageError::Decode("no dimensions".into()))?;
            Ok((w, h, data))
        }));
        let (w, h, data) = decoded.unwrap_or_else(|_| {
            Err(ImageError::Decode(
                "the decoder failed on damaged data".into(),
            ))
        })?;
        Self::from_raw(w, h, data)
    }

    /// Packed YUYV 4:2:2 (what many webcams give) to RGB (BT.601).
    pub fn from_yuyv(width: usize, height: usize, yuyv: &[u8]) -> Result<Self, ImageError> {
        if yuyv.len() < width * height * 2 {
            return Err(ImageError::Size {
                got: yuyv.len(),
                expected: width * height * 2,
                width,
                height,
            });
        }
        let mut img = Self::new(width, height);
        let conv = |y: f64, u: f64, v: f64| -> [u8; 3] {
            let c = |x: f64| x.round().clamp(0.0, 255.0) as u8;
            [
                c(y + 1.402 * v),
                c(y - 0.344 * u - 0.714 * v),
                c(y + 1.772 * u),
            ]
        };
        for (i, q) in yuyv[..width * height * 2].chunks_exact(4).enumerate() {
            let (y0, u, y1, v) = (
                q[0] as f64,
                q[1] as f64 - 128.0,
                q[2] as f64,
                q[3] as f64 - 128.0,
            );
            let p = i * 2;
            let (x, y) = (p % width, p / width);
            img.set(x, y, conv(y0, u, v));
            if x + 1 < width {
                img.set(x + 1, y, conv(y1, u, v));
            }
        }
        Ok(img)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the fuzzer: a frame whose SOF gives the second component
    /// sampling 1×4 made zune-jpeg's upsampler assert.
    #[test]
    fn a_damaged_sampling_factor_is_an_error_not_a_panic() {
        let mut j = RgbImage::new(16, 16).encode_jpeg(60).unwrap();
        let sof = j.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        // FFC0, length (2), precision, height (2), width (2), count, then
        // (id, sampling, table) per component.
        assert_eq!(j[sof + 9], 3);
        j[sof + 10 + 3 + 1] = 0x14;
        let e = RgbImage::decode_jpeg(&j).unwrap_err();
        assert!(e.to_string().contains("JPEG decoding failed"), "{e}");
    }

    #[test]
    fn jpeg_round_trip_is_close() {
        let mut img = RgbImage::new(64, 48);
        for y in 0..48 {
            for x in 0..64 {
                img.set(x, y, [(x * 4) as u8, (y * 5) as u8, 128]);
            }
        }
        let j = img.encode_jpeg(90).unwrap();
        let back = RgbImage::decode_jpeg(&j).unwrap();
        assert_eq!((back.width, back.height), (64, 48));
        let err: f64 = img
            .data
            .iter()
            .zip(&back.data)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / img.data.len() as f64;
        assert!(err < 3.0, "mean abs error {err}");
    }

    #[test]
    fn bad_jpeg_is_an_error() {
        assert!(RgbImage::decode_jpeg(&[0xFF, 0xD8, 1, 2, 3]).is_err());
        assert!(RgbImage::decode_jpeg(&[]).is_err());
        assert!(RgbImage::from_raw(2, 2, vec![0; 5]).is_err());
    }

    #[test]
    fn yuyv_grey_is_grey() {
        let img = RgbImage::from_yuyv(2, 1, &[100, 128, 200, 128]).unwrap();
        assert_eq!(img.get(0, 0), [100, 100, 100]);
        assert_eq!(img.get(1, 0), [200, 200, 200]);
    }
}
