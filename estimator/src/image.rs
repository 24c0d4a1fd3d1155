//! Borrowed and owned 8-bit RGB frames (interleaved, row stride in bytes).

/// A borrowed RGB8 frame; the constructor checks the buffer covers every row, so
/// pixel access inside `width x height` cannot go out of bounds.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a [u8],
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    #[error("image size {width}x{height} is empty or larger than 16384 pixels a side")]
    BadSize { width: usize, height: usize },
    #[error("row stride {stride} is less than 3 x width {width}")]
    BadStride { stride: usize, width: usize },
    #[error("buffer of {len} bytes is shorter than the {need} an image of this size needs")]
    Short { len: usize, need: usize },
}

impl<'a> RgbImage<'a> {
    pub fn new(
        width: usize,
        height: usize,
        stride: usize,
        data: &'a [u8],
    ) -> Result<Self, ImageError> {
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(ImageError::BadSize { width, height });
        }
        if stride < 3 * width {
            return Err(ImageError::BadStride { stride, width });
        }
        let need = stride * (height - 1) + 3 * width;
        if data.len() < need {
            return Err(ImageError::Short {
                len: data.len(),
                need,
            });
        }
        Ok(RgbImage {
            width,
            height,
            stride,
            data,
        })
    }
    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn stride(&self) -> usize {
        self.stride
    }
    pub fn data(&self) -> &'a [u8] {
        self.data
    }
    /// One row of `3 * width` bytes.
    #[inline]
    pub fn row(&self, y: usize) -> &'a [u8] {
        let s = y * self.stride;
        &self.data[s..s + 3 * self.width]
    }
    /// RGB of a pixel; `x < width`, `y < height`.
    #[inline]
    pub fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = y * self.stride + 3 * x;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
    /// Luma-like grey (the sum of the channels, 0..=765) of a pixel.
    #[inline]
    pub fn grey(&self, x: usize, y: usize) -> u16 {
        let i = y * self.stride + 3 * x;
        self.data[i] as u16 + self.data[i + 1] as u16 + self.data[i + 2] as u16
    }
    /// Bilinear grey (channel sum) at a sub-pixel position; `None` outside the image.
    #[inline]
    pub fn grey_bilinear(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x as usize, y as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |xx, yy| self.grey(xx, yy) as f64;
        let top = g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx;
        let bottom = g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }
}

/// An owned, tightly packed RGB8 frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbFrame {
    pub width: usize,
    pub height: usize,
    pub data: Vec<u8>,
}

impl RgbFrame {
    /// A black frame.
    pub fn new(width: usize, height: usize) -> RgbFrame {
        RgbFrame {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }
    /// Borrow as an [`RgbImage`]; fails only if the frame was built inconsistently.
    pub fn view(&self) -> Result<RgbImage<'_>, ImageError> {
        RgbImage::new(self.width, self.height, self.width * 3, &self.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_bounds_up_front() {
        let buf = vec![0u8; 10];
        assert!(RgbImage::new(2, 2, 6, &buf).is_err());
        assert!(RgbImage::new(0, 2, 6, &buf).is_err());
        assert!(RgbImage::new(2, 1, 5, &buf).is_err());
        let img = RgbImage::new(2, 1, 6, &buf).unwrap();
        assert_eq!(img.rgb(1, 0), [0, 0, 0]);
        assert_eq!(img.grey_bilinear(1.5, 0.0), None);
    }
}
