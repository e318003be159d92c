//! Output files: 8-bit sRGB PNG for pictures, OpenEXR for the hit buffer
//! (docs/CONVENTIONS.md "Files").

use crate::HitBuffer;
use std::fmt;
use std::path::{Path, PathBuf};

/// An error writing or reading an image file.
#[derive(Debug)]
pub struct ImageError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

impl fmt::Display for ImageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.message)
    }
}
impl std::error::Error for ImageError {}

fn ierr(path: &Path, m: impl fmt::Display) -> ImageError {
    ImageError {
        path: path.to_path_buf(),
        message: m.to_string(),
    }
}

/// Writes an 8-bit grayscale image (one byte per pixel, rows top to bottom)
/// as a PNG marked sRGB. The gray values are stored as given (display
/// values).
pub fn write_png(path: &Path, width: u32, height: u32, gray: &[u8]) -> Result<(), ImageError> {
    if gray.len() != width as usize * height as usize {
        return Err(ierr(path, "pixel count does not match the size"));
    }
    write_any_png(
        path,
        (width, height),
        (png::ColorType::Grayscale, png::BitDepth::Eight),
        &[],
        gray,
    )
}

/// Writes an 8-bit colour image (R, G, B bytes per pixel, rows top to
/// bottom) as a PNG marked sRGB.
pub fn write_png_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ImageError> {
    if rgb.len() != 3 * width as usize * height as usize {
        return Err(ierr(path, "pixel count does not match the size"));
    }
    write_any_png(
        path,
        (width, height),
        (png::ColorType::Rgb, png::BitDepth::Eight),
        &[],
        rgb,
    )
}

/// Writes a 16-bit grayscale PNG (one value per pixel, rows top to
/// bottom, no colour space: the values are data) with `text` as its tEXt
/// chunks (keyword, value).
pub fn write_png16(
    path: &Path,
    width: u32,
    height: u32,
    values: &[u16],
    text: &[(&str, String)],
) -> Result<(), ImageError> {
    if values.len() != width as usize * height as usize {
        return Err(ierr(path, "pixel count does not match the size"));
    }
    // PNG stores 16-bit samples big-endian.
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    write_any_png(
        path,
        (width, height),
        (png::ColorType::Grayscale, png::BitDepth::Sixteen),
        text,
        &bytes,
    )
}

/// A PNG of `color` and `depth` from its sample bytes: 8-bit pictures
/// marked sRGB, 16-bit data without a colour space.
fn write_any_png(
    path: &Path,
    (width, height): (u32, u32),
    format: (png::ColorType, png::BitDepth),
    text: &[(&str, String)],
    data: &[u8],
) -> Result<(), ImageError> {
    super::read::replace_file(
        path,
        |tmp| encode_png(tmp, (width, height), format, text, data),
        |e| ierr(path, e),
    )
    .map_err(|e| ImageError {
        path: path.to_path_buf(),
        ..e
    })
}

fn encode_png(
    path: &Path,
    (width, height): (u32, u32),
    (color, depth): (png::ColorType, png::BitDepth),
    text: &[(&str, String)],
    data: &[u8],
) -> Result<(), ImageError> {
    let file = std::fs::File::create(path).map_err(|e| ierr(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    let mut enc = png::Encoder::new(&mut w, width, height);
    enc.set_color(color);
    enc.set_depth(depth);
    if depth == png::BitDepth::Eight {
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    }
    for (k, v) in text {
        enc.add_text_chunk(k.to_string(), v.clone())
            .map_err(|e| ierr(path, e))?;
    }
    let mut pw = enc.write_header().map_err(|e| ierr(path, e))?;
    pw.write_image_data(data).map_err(|e| ierr(path, e))?;
    pw.finish().map_err(|e| ierr(path, e))?;
    use std::io::Write;
    w.flush().map_err(|e| ierr(path, e))
}

/// Writes f32 and u32 channels of one `width`×`height` layer as an OpenEXR
/// file (ZIP-compressed, lossless), e.g. a height map and the structure
/// that made each pixel.
pub fn write_exr_channels(
    path: &Path,
    width: u32,
    height: u32,
    floats: &[(&str, &[f32])],
    uints: &[(&str, &[u32])],
) -> Result<(), ImageError> {
    use exr::prelude::*;
    let n = width as usize * height as usize;
    if floats.iter().any(|c| c.1.len() != n) || uints.iter().any(|c| c.1.len() != n) {
        return Err(ierr(path, "pixel count does not match the size"));
    }
    let mut list: Vec<AnyChannel<FlatSamples>> = floats
        .iter()
        .map(|(name, v)| AnyChannel::new(*name, FlatSamples::F32(v.to_vec())))
        .collect();
    list.extend(
        uints
            .iter()
            .map(|(name, v)| AnyChannel::new(*name, FlatSamples::U32(v.to_vec()))),
    );
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        Encoding {
            compression: Compression::ZIP16,
            ..Encoding::default()
        },
        AnyChannels::sort(SmallVec::from_vec(list)),
    );
    let image = Image::from_layer(layer);
    super::read::replace_file(
        path,
        |tmp| {
            image
                .write()
                .non_parallel()
                .to_file(tmp)
                .map_err(|e| ierr(path, e))
        },
        |e| ierr(path, e),
    )
}

/// Writes the hit buffer as a single-layer OpenEXR file with channels `t`,
/// `z`, `depth`, `u`, `v` (f32) and `triangle`, `structure` (u32),
/// ZIP-compressed (lossless).
pub fn write_exr(path: &Path, hits: &HitBuffer) -> Result<(), ImageError> {
    write_exr_channels(
        path,
        hits.width,
        hits.height,
        &[
            ("t", &hits.t),
            ("z", &hits.z),
            ("depth", &hits.depth),
            ("u", &hits.u),
            ("v", &hits.v),
        ],
        &[("triangle", &hits.triangle), ("structure", &hits.structure)],
    )
}

/// Reads a hit buffer written by [`write_exr`] (or any EXR with those seven
/// channels and types).
pub fn read_exr(path: &Path) -> Result<HitBuffer, ImageError> {
    use exr::prelude::*;
    // The magic number first: another kind of file is named, not parsed.
    let mut magic = [0u8; 4];
    {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| ierr(path, e))?;
        let n = f.read(&mut magic).map_err(|e| ierr(path, e))?;
        if n < 4 || magic != [0x76, 0x2f, 0x31, 0x01] {
            let kind = if magic.starts_with(b"\x89PNG") {
                " (it is a PNG image)"
            } else {
                ""
            };
            return Err(ierr(path, format!("not an OpenEXR file{kind}")));
        }
    }
    // The header next: a data window is a claim, checked before the
    // pixels are allocated.
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(|e| ierr(path, e))?;
    let Some(header) = meta.headers.first() else {
        return Err(ierr(path, "no layer"));
    };
    let size = header.layer_size;
    if size.width() as u64 * size.height() as u64 > crate::MAX_PIXELS {
        return Err(ierr(
            path,
            format!(
                "a data window of {} x {} pixels is larger than the {} allowed",
                size.width(),
                size.height(),
                crate::MAX_PIXELS
            ),
        ));
    }
    // Against the file: ZIP, the densest of EXR's compressions, packs at
    // most about 1 032 bytes into one; the seven channels are 28 bytes a
    // pixel.
    let file_len = std::fs::metadata(path).map_err(|e| ierr(path, e))?.len();
    let claimed = size.width() as u64 * size.height() as u64 * 28;
    if claimed > file_len.saturating_mul(1100) + (1 << 20) {
        return Err(ierr(
            path,
            format!(
                "a data window of {} x {} pixels cannot be in a file of {file_len} bytes",
                size.width(),
                size.height()
            ),
        ));
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_file(path)
        .map_err(|e| ierr(path, e))?;
    let layer = image.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let mut hb = HitBuffer::new(w as u32, h as u32);
    let find = |name: &str| {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .ok_or_else(|| ierr(path, format!("missing channel `{name}`")))
    };
    for (name, dst) in [
        ("t", &mut hb.t),
        ("z", &mut hb.z),
        ("depth", &mut hb.depth),
        ("u", &mut hb.u),
        ("v", &mut hb.v),
    ] {
        match &find(name)?.sample_data {
            FlatSamples::F32(v) => dst.clone_from(v),
            _ => return Err(ierr(path, format!("channel `{name}` is not 32-bit float"))),
        }
    }
    for (name, dst) in [
        ("triangle", &mut hb.triangle),
        ("structure", &mut hb.structure),
    ] {
        match &find(name)?.sample_data {
            FlatSamples::U32(v) => dst.clone_from(v),
            _ => {
                return Err(ierr(
                    path,
                    format!("channel `{name}` is not 32-bit unsigned int"),
                ))
            }
        }
    }
    Ok(hb)
}
