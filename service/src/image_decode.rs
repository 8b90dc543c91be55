//! Image decoding that checks the size an image declares before any pixel buffer is made:
//! PNG, JPEG, binary PPM/PGM and raw 8-bit pixels, for the server's frames and recorded
//! sets alike. A header can claim 10⁶ × 2·10⁹ pixels in 74 bytes; the decoders here read
//! the header, compare its size with the camera's and with a pixel limit, and only then
//! decode. Error messages name the problem, never the bytes of the image.

use std::io::{BufRead, Read, Seek};

use anyhow::{Result, bail};
use bodyschema_calib::vision::Image8;

/// The sizes an image may have: at most `max_pixels`, and exactly `expected` (width, height)
/// when that is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SizeLimits {
    /// Most pixels (width × height) an image may declare.
    pub max_pixels: u64,
    /// The only size accepted (the camera's), or any size within `max_pixels`.
    pub expected: Option<(u32, u32)>,
}

/// What the command line accepts when it reads its own files: 4096 × 4096 pixels of any size.
pub const DEFAULT_MAX_PIXELS: u64 = 4096 * 4096;

impl Default for SizeLimits {
    fn default() -> Self {
        SizeLimits { max_pixels: DEFAULT_MAX_PIXELS, expected: None }
    }
}

impl SizeLimits {
    /// Limits of `max_pixels` and the camera size `expected`.
    pub fn for_camera(max_pixels: u64, width: u32, height: u32) -> SizeLimits {
        SizeLimits { max_pixels, expected: Some((width, height)) }
    }

    /// Refuses a declared size that is empty, over the pixel limit or not the expected one.
    pub fn check(&self, width: u32, height: u32) -> Result<()> {
        if width == 0 || height == 0 {
            bail!("the image is empty ({width}×{height})");
        }
        if u64::from(width) * u64::from(height) > self.max_pixels {
            bail!("{width}×{height} exceeds the limit of {} pixels (--max-image-pixels)", self.max_pixels);
        }
        if let Some((w, h)) = self.expected
            && (width, height) != (w, h)
        {
            bail!("the image is {width}×{height}, the camera is {w}×{h}");
        }
        Ok(())
    }

    /// Bytes a decoder may allocate for an image within these limits (RGBA, 16-bit).
    fn decoder_bytes(&self) -> usize {
        let pixels = match self.expected {
            Some((w, h)) => u64::from(w) * u64::from(h),
            None => self.max_pixels,
        };
        usize::try_from(pixels.saturating_mul(8).saturating_add(1 << 20)).unwrap_or(usize::MAX)
    }
}

/// Decodes a PNG (grey, RGB, with or without alpha; 16-bit stripped to 8): the header's size
/// is checked against `limits` before the pixels are decoded.
pub fn decode_png(source: impl BufRead + Seek, limits: &SizeLimits) -> Result<Image8> {
    let mut decoder = png::Decoder::new_with_limits(source, png::Limits { bytes: limits.decoder_bytes() });
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let header = decoder.read_header_info().map_err(|e| anyhow::anyhow!("not a PNG: {e}"))?;
    limits.check(header.width, header.height)?;
    let mut reader = decoder.read_info().map_err(|e| anyhow::anyhow!("not a PNG: {e}"))?;
    let size = reader.output_buffer_size().ok_or_else(|| anyhow::anyhow!("the PNG is too large"))?;
    let mut data = vec![0; size];
    let info = reader.next_frame(&mut data).map_err(|e| anyhow::anyhow!("the PNG does not decode: {e}"))?;
    data.truncate(info.buffer_size());
    let (width, height) = (info.width, info.height);
    let (channels, data) = match info.color_type {
        png::ColorType::Grayscale => (1, data),
        png::ColorType::Rgb => (3, data),
        png::ColorType::GrayscaleAlpha => (1, data.chunks_exact(2).map(|p| p[0]).collect()),
        png::ColorType::Rgba => (3, data.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()),
        other => bail!("PNG colour type {other:?} is not supported"),
    };
    Ok(Image8 { width, height, channels, data }.checked()?)
}

/// Decodes a grey or RGB JPEG: the header's size is checked against `limits` before the
/// pixels are decoded, and the decoder's own buffer is capped as well.
pub fn decode_jpeg(data: &[u8], limits: &SizeLimits) -> Result<Image8> {
    let mut decoder = jpeg_decoder::Decoder::new(std::io::Cursor::new(data));
    decoder.set_max_decoding_buffer_size(limits.decoder_bytes());
    decoder.read_info().map_err(|e| anyhow::anyhow!("not a JPEG: {e}"))?;
    let info = decoder.info().ok_or_else(|| anyhow::anyhow!("not a JPEG: no header"))?;
    limits.check(u32::from(info.width), u32::from(info.height))?;
    let channels = match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 => 1,
        jpeg_decoder::PixelFormat::RGB24 => 3,
        other => bail!("JPEG pixel format {other:?} is not supported (grey or RGB)"),
    };
    let pixels = decoder.decode().map_err(|e| anyhow::anyhow!("the JPEG does not decode: {e}"))?;
    Ok(Image8 { width: u32::from(info.width), height: u32::from(info.height), channels, data: pixels }.checked()?)
}

/// Raw 8-bit pixels of a declared size: the size is checked against `limits` and the byte
/// count against the size before anything is copied.
pub fn decode_raw8(data: &[u8], width: u32, height: u32, channels: u32, limits: &SizeLimits) -> Result<Image8> {
    limits.check(width, height)?;
    if channels != 1 && channels != 3 {
        bail!("{channels} channels: 1 (grey) or 3 (RGB)");
    }
    let expected = u64::from(width) * u64::from(height) * u64::from(channels);
    if data.len() as u64 != expected {
        bail!("{} bytes for {width}×{height}×{channels} raw pixels ({expected} expected)", data.len());
    }
    Ok(Image8 { width, height, channels, data: data.to_vec() }.checked()?)
}

/// The longest PPM/PGM header read (magic, width, height, maximum value and comments).
const MAX_PNM_HEADER: u64 = 4096;

/// Reads one whitespace-delimited header token, skipping `#` comments.
fn pnm_token(source: &mut impl BufRead) -> Result<String> {
    let mut token = Vec::new();
    let mut byte = [0u8];
    let mut in_comment = false;
    loop {
        if source.read(&mut byte)? == 0 {
            bail!("truncated PPM/PGM header");
        }
        match byte[0] {
            b'\n' if in_comment => in_comment = false,
            _ if in_comment => {}
            b'#' if token.is_empty() => in_comment = true,
            c if c.is_ascii_whitespace() => {
                if !token.is_empty() {
                    return Ok(String::from_utf8_lossy(&token).into_owned());
                }
            }
            c => {
                if token.len() >= 16 {
                    bail!("a PPM/PGM header field is too long");
                }
                token.push(c);
            }
        }
    }
}

/// A binary PPM (P6, RGB) or PGM (P5, grey), 8-bit, as yarpdatadumper writes them: the
/// header's size is checked against `limits` before the pixels are read.
pub fn decode_pnm(source: impl Read, limits: &SizeLimits) -> Result<Image8> {
    let mut header = std::io::BufReader::new(source.take(MAX_PNM_HEADER));
    let magic = pnm_token(&mut header)?;
    let channels: u32 = match magic.as_str() {
        "P6" => 3,
        "P5" => 1,
        _ => bail!("not a binary PPM (P6) or PGM (P5)"),
    };
    let mut number = |what: &str| -> Result<u32> {
        pnm_token(&mut header)?.parse().map_err(|_| anyhow::anyhow!("the PPM/PGM {what} is not a number"))
    };
    let (width, height, max) = (number("width")?, number("height")?, number("maximum value")?);
    if max != 255 {
        bail!("only 8-bit PPM/PGM images (maximum 255) are read, this one has {max}");
    }
    limits.check(width, height)?;
    let size = u64::from(width) * u64::from(height) * u64::from(channels);
    // The header reader holds what it read ahead; the pixels follow in it and in the source.
    let buffered = header.buffer().to_vec();
    let rest = header.into_inner().into_inner();
    let mut data = Vec::with_capacity(size as usize);
    data.extend_from_slice(&buffered[..buffered.len().min(size as usize)]);
    rest.take(size - data.len() as u64).read_to_end(&mut data)?;
    if (data.len() as u64) < size {
        bail!("fewer pixels than {width}×{height}");
    }
    Ok(Image8 { width, height, channels, data }.checked()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PNG whose header claims `width` × `height` pixels, with no pixel data at all.
    fn png_header(width: u32, height: u32) -> Vec<u8> {
        let mut ihdr = b"IHDR".to_vec();
        ihdr.extend(width.to_be_bytes());
        ihdr.extend(height.to_be_bytes());
        ihdr.extend([8, 0, 0, 0, 0]);
        let mut bytes = b"\x89PNG\r\n\x1a\n".to_vec();
        bytes.extend(13u32.to_be_bytes());
        bytes.extend(&ihdr);
        bytes.extend(crc32(&ihdr).to_be_bytes());
        bytes
    }

    fn crc32(data: &[u8]) -> u32 {
        let mut crc = 0xffff_ffffu32;
        for &b in data {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 == 1 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
            }
        }
        !crc
    }

    #[test]
    fn a_png_claiming_a_huge_size_is_refused_before_decoding() {
        let bytes = png_header(1_000_000, 2_000_000_000);
        let limits = SizeLimits::default();
        let error = decode_png(std::io::Cursor::new(&bytes), &limits).expect_err("too large").to_string();
        assert!(error.contains("exceeds the limit"), "{error}");
        let camera = SizeLimits::for_camera(1 << 24, 320, 240);
        let error = decode_png(std::io::Cursor::new(png_header(640, 480)), &camera).expect_err("size").to_string();
        assert!(error.contains("the camera is 320×240"), "{error}");
    }

    #[test]
    fn a_pnm_is_read_after_its_size_is_checked_and_never_echoed() {
        let mut ppm = b"P6\n# yarp\n4 3\n255\n".to_vec();
        ppm.extend(std::iter::repeat_n(7u8, 36));
        let image = decode_pnm(ppm.as_slice(), &SizeLimits::default()).expect("ppm");
        assert_eq!((image.width, image.height, image.channels, image.data[35]), (4, 3, 3, 7));
        let error = decode_pnm(b"SECRET-TOKEN 1 1 255\n".as_slice(), &SizeLimits::default()).expect_err("magic");
        assert!(!error.to_string().contains("SECRET"), "{error}");
        let huge = b"P5 100000 100000 255\n".as_slice();
        assert!(decode_pnm(huge, &SizeLimits::default()).expect_err("huge").to_string().contains("exceeds"));
        assert!(decode_pnm(b"P5 4 3 255\n123".as_slice(), &SizeLimits::default()).is_err(), "short pixels");
        assert!(decode_pnm(b"P5 4 3 65535\n".as_slice(), &SizeLimits::default()).is_err(), "16-bit");
        assert!(decode_pnm(std::io::repeat(b'9'), &SizeLimits::default()).is_err(), "an endless token ends");
    }

    #[test]
    fn raw_pixels_must_match_their_size_and_the_camera() {
        let camera = SizeLimits::for_camera(1 << 24, 4, 2);
        assert!(decode_raw8(&[0; 8], 4, 2, 1, &camera).is_ok());
        assert!(decode_raw8(&[0; 8], 2, 4, 1, &camera).is_err());
        assert!(decode_raw8(&[0; 7], 4, 2, 1, &camera).is_err());
        assert!(decode_raw8(&[0; 16], 4, 2, 2, &camera).is_err());
        assert!(decode_raw8(&[], u32::MAX, u32::MAX, 3, &SizeLimits::default()).is_err());
    }
}
