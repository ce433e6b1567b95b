//! The one error type of the crate.

/// Why an image could not be built, decoded, compressed or decompressed.
///
/// Every malformed message a subscriber can receive maps to one of these; nothing in this
/// crate panics on bad input.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The `encoding` field names an encoding this crate does not handle.
    #[error("unsupported image encoding {encoding:?} (supported: {supported})")]
    UnsupportedEncoding {
        encoding: String,
        supported: &'static str,
    },
    /// A multi-byte encoding flagged `is_bigendian`: this stack speaks little endian only.
    #[error("big-endian {encoding} images are not supported (is_bigendian = {flag})")]
    BigEndian { encoding: String, flag: u8 },
    /// Zero width or height.
    #[error("empty image ({width}x{height})")]
    Empty { width: u32, height: u32 },
    /// A row of this width does not fit the `uint32 step` field.
    #[error("a row of {width} pixels x {bytes_per_pixel} bytes does not fit in a u32 step")]
    TooWide { width: u32, bytes_per_pixel: usize },
    /// `step` is shorter than one row of pixels.
    #[error("step {step} is less than width {width} x {bytes_per_pixel} bytes per pixel")]
    StepTooSmall {
        step: u32,
        width: u32,
        bytes_per_pixel: usize,
    },
    /// `data` is not `step * height` bytes long.
    #[error("data has {actual} bytes, step x height = {expected}")]
    DataSize { expected: u64, actual: usize },
    /// A pixel buffer handed to a constructor does not match width x height.
    #[error("buffer has {actual} elements, width x height x channels = {expected}")]
    BufferSize { expected: u64, actual: usize },
    /// The `format` of a `CompressedImage` is not one this crate decodes.
    #[error("unsupported compressed format {0:?}")]
    UnsupportedFormat(String),
    /// A compressedDepth payload shorter than its 12-byte ConfigHeader plus any image data.
    #[error("compressedDepth data has {0} bytes, needs the 12-byte header and PNG data")]
    Truncated(usize),
    /// The decoded picture does not have the layout the format promises.
    #[error("compressed payload decodes to {found}, expected {expected}")]
    PayloadMismatch {
        expected: &'static str,
        found: String,
    },
    /// The JPEG/PNG encoder or decoder failed.
    #[error("codec error: {0}")]
    Codec(#[from] image::ImageError),
    /// Reading the compressed bytes failed (guessing their format).
    #[error("reading the compressed image: {0}")]
    Read(#[from] std::io::Error),
    /// The encoder's thread panicked.
    #[error("the {0} encoder panicked")]
    EncoderPanicked(&'static str),
}

/// Errors compare by what they hold, the codec's and the reader's by what they say (those
/// have no equality of their own): tests and callers match on the variant and its fields.
impl PartialEq for ImageError {
    fn eq(&self, other: &Self) -> bool {
        format!("{self:?}") == format!("{other:?}")
    }
}
