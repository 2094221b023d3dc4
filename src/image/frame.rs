/// The largest frame (pixels) whose frame-sized work buffers a thread keeps for the next frame:
/// 4096^2. Keeping them saves their page faults on ordinary frames; beyond, a thread would hold
/// gigabytes between frames (a 16000^2 frame's detection buffers are 3.3 GB), so they go.
pub const KEEP_BUFFERS_MAX_PX: usize = 1 << 24;

/// A 2-D image in memory, row-major: pixel (i, j) (column i, row j, 0-based) is
/// `data[j * width + i]`. Values are counts (ADU) as f64; masked pixels (NaN or BLANK in the
/// file) are flagged in `mask` and hold 0.0 in `data`, so no NaN reaches a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f64>,
    /// `true` where the pixel is bad; empty when no pixel is masked.
    pub mask: Vec<bool>,
}

impl Image {
    /// A frame filled with `value`, nothing masked.
    pub fn filled(width: usize, height: usize, value: f64) -> Self {
        Image {
            width,
            height,
            data: vec![value; width * height],
            mask: Vec::new(),
        }
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.data[j * self.width + i]
    }

    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[j * self.width + i] = v;
    }

    /// Whether pixel (i, j) is masked.
    #[inline]
    pub fn is_masked(&self, i: usize, j: usize) -> bool {
        !self.mask.is_empty() && self.mask[j * self.width + i]
    }

    /// Whether any pixel is masked.
    pub fn has_mask(&self) -> bool {
        self.mask.iter().any(|&m| m)
    }
}
