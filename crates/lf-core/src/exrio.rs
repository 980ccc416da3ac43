use std::path::Path;

use exr::prelude::{
    f16, read, AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, ReadChannels, ReadLayers,
    WritableImage,
};

use crate::CoreError;

/// One named channel of flat samples, row-major from the top-left pixel.
#[derive(Debug, Clone)]
pub enum ExrChannel {
    /// Half-float samples.
    F16(Vec<f16>),
    /// Single-precision samples.
    F32(Vec<f32>),
    /// Unsigned 32-bit integers (identifiers, not radiance).
    U32(Vec<u32>),
}

/// The channels of a single-layer EXR image, by name.
#[derive(Debug, Clone)]
pub struct ExrChannels {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// (name, samples) pairs.
    pub channels: Vec<(String, ExrChannel)>,
}

impl ExrChannels {
    /// The channel called `name`, or an error that names it and the file.
    pub fn take(&mut self, name: &str, path: &Path) -> Result<ExrChannel, CoreError> {
        let i = self
            .channels
            .iter()
            .position(|(n, _)| n == name)
            .ok_or_else(|| CoreError::Read {
                path: path.to_path_buf(),
                message: format!("missing channel `{name}`"),
            })?;
        Ok(self.channels.swap_remove(i).1)
    }
}

/// Writes a single-layer EXR (ZIP-compressed, lossless) with the given
/// channels, atomically.
pub fn write_exr_channels(out: &crate::fsio::Output, image: ExrChannels) -> Result<(), CoreError> {
    let n = image.width * image.height;
    let mut list = smallvec::SmallVec::<[AnyChannel<FlatSamples>; 4]>::new();
    for (name, ch) in image.channels {
        let samples = match ch {
            ExrChannel::F16(v) => {
                assert_eq!(v.len(), n, "channel {name} has the wrong length");
                FlatSamples::F16(v)
            }
            ExrChannel::F32(v) => {
                assert_eq!(v.len(), n, "channel {name} has the wrong length");
                FlatSamples::F32(v)
            }
            ExrChannel::U32(v) => {
                assert_eq!(v.len(), n, "channel {name} has the wrong length");
                FlatSamples::U32(v)
            }
        };
        list.push(AnyChannel::new(name.as_str(), samples));
    }
    let layer = Layer::new(
        (image.width, image.height),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(list),
    );
    let img = Image::from_layer(layer);
    crate::fsio::write_atomic(out, |w| img.write().to_buffered(&mut *w).map_err(|e| e.to_string()))
}

/// Reads every channel of the first layer of an EXR file. Errors (truncated,
/// corrupted or not an EXR) name the file.
pub fn read_exr_channels(path: &Path) -> Result<ExrChannels, CoreError> {
    let bytes = std::fs::read(path).map_err(|e| CoreError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    decode_exr_channels(&bytes, path)
}

/// Decodes every channel of the first layer of an EXR image held in memory;
/// `path` names it in errors.
pub fn decode_exr_channels(bytes: &[u8], path: &Path) -> Result<ExrChannels, CoreError> {
    let err = |m: String| CoreError::Read {
        path: path.to_path_buf(),
        message: m,
    };
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| err(format!("not a readable EXR image ({e})")))?;
    let layer = image.layer_data;
    let size = layer.size;
    let mut channels = Vec::new();
    for ch in layer.channel_data.list {
        let data = match ch.sample_data {
            FlatSamples::F16(v) => ExrChannel::F16(v),
            FlatSamples::F32(v) => ExrChannel::F32(v),
            FlatSamples::U32(v) => ExrChannel::U32(v),
        };
        channels.push((ch.name.to_string(), data));
    }
    Ok(ExrChannels {
        width: size.width(),
        height: size.height(),
        channels,
    })
}
