//! The `mask-segmentation` module: its three mask sources behind the segmentation contract.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, Cloud, Context, Envelope, Flow, Image, Module, ModuleError, PixelFormat, PortName,
    Reply, Subscriber, setting_text,
};
use iolite_segmentation::{
    BlobFilter, CloudInput, GeometricSegmenter, GeometricSettings, LabelImage, OnnxOptions,
    OnnxSegmenter, RgbImage, SegmentationInput, SegmentationModule, SegmentationOutput, Segmenter,
    packed_rgb,
};
use serde::{Deserialize, Serialize};

/// Where the masks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MaskSource {
    /// Table plane and 3D clusters of the `sfm` cloud (no model).
    Geometric,
    /// An instance-segmentation ONNX model run on the left image.
    Onnx,
    /// Label images published by another process.
    External,
}

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaskSettings {
    /// Where the masks come from.
    pub source: MaskSource,
    /// The left camera image port (the labels' geometry; `onnx` runs on it, `geometric`
    /// takes colours from it).
    pub image: String,
    /// The `sfm` cloud port (`geometric`).
    pub cloud: String,
    /// The geometric source's settings.
    pub geometric: GeometricSettings,
    /// The ONNX model file (`onnx`).
    pub onnx_model: Option<PathBuf>,
    /// The ONNX model's pre- and post-processing.
    pub onnx: OnnxOptions,
    /// The port another process publishes label images on (`external`: mono8, one instance
    /// id a pixel, 0 background, stamped with the envelope of the image it labels).
    pub external_port: String,
    /// Which of the external instances become blobs.
    pub external_filter: BlobFilter,
}

impl Default for MaskSettings {
    fn default() -> Self {
        Self {
            source: MaskSource::Geometric,
            image: "/icub/camcalib/left/out".into(),
            cloud: "/SFM/cloud:o".into(),
            geometric: GeometricSettings::default(),
            onnx_model: None,
            onnx: OnnxOptions::default(),
            external_port: "/detector/masks:o".into(),
            external_filter: BlobFilter {
                min_area: 1,
                max_area: u32::MAX,
                top_bound: 0,
                bb_offset: 0,
                border: 0,
            },
        }
    }
}

/// Errors of the module's configuration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MaskModuleError {
    /// `source: onnx` without `onnx_model`.
    #[error("source onnx needs onnx_model (the model file)")]
    NoModel,
    /// The model file cannot be read.
    #[error("cannot read the ONNX model {path}: {source}")]
    Model {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// Left images kept while their cloud is on its way from `sfm`.
const IMAGES_KEPT: usize = 8;

/// The source in use.
enum Engine {
    Geometric(Box<GeometricSegmenter>),
    Onnx(Box<OnnxSegmenter>),
    External,
}

/// The mask-segmentation module.
pub struct MaskSegmentationModule {
    wake: PortName,
    image_in: Option<Subscriber<Image>>,
    cloud_in: Option<Subscriber<Cloud>>,
    external_in: Option<Subscriber<Image>>,
    /// Recent left images (envelope, packed RGB), newest last.
    images: VecDeque<(Envelope, u32, u32, Vec<u8>)>,
    rgb: Vec<u8>,
    engine: Engine,
    output: SegmentationOutput,
    settings: MaskSettings,
    initial: MaskSettings,
}

fn build_engine(s: &MaskSettings) -> Result<Engine, ModuleError> {
    Ok(match s.source {
        MaskSource::Geometric => Engine::Geometric(Box::new(GeometricSegmenter::new(s.geometric)?)),
        MaskSource::Onnx => {
            let path = s.onnx_model.as_ref().ok_or(MaskModuleError::NoModel)?;
            let bytes = std::fs::read(path).map_err(|source| MaskModuleError::Model {
                path: path.clone(),
                source,
            })?;
            Engine::Onnx(Box::new(OnnxSegmenter::from_bytes(&bytes, s.onnx.clone())?))
        }
        MaskSource::External => {
            s.external_filter.validate()?;
            Engine::External
        }
    })
}

impl MaskSegmentationModule {
    /// The filter the source's blobs are reported through.
    fn filter(&self) -> BlobFilter {
        match self.settings.source {
            MaskSource::Geometric => self.settings.geometric.filter,
            MaskSource::Onnx => self.settings.onnx.filter,
            MaskSource::External => self.settings.external_filter,
        }
    }

    /// Moves newly arrived left images into the queue.
    fn take_images(&mut self) -> Result<(), ModuleError> {
        let Some(sub) = &self.image_in else {
            return Ok(());
        };
        while let Some(m) = sub.try_receive()? {
            let info = m.header().info();
            let mut rgb = match self.images.len() {
                n if n >= IMAGES_KEPT => self.images.pop_front().map(|i| i.3).unwrap_or_default(),
                _ => Vec::new(),
            };
            match packed_rgb(&info, m.payload(), &mut rgb) {
                Ok(()) => self
                    .images
                    .push_back((m.envelope(), info.width, info.height, rgb)),
                Err(why) => {
                    self.output.count_failure();
                    log::warn!("refused image {}: {why}", m.envelope().seq);
                }
            }
        }
        Ok(())
    }

    fn segment_and_publish(
        &mut self,
        envelope: Envelope,
        result: Result<LabelImage, String>,
        start: Instant,
    ) -> Result<(), ModuleError> {
        match result {
            Ok(labels) => {
                let filter = self.filter();
                self.output
                    .publish(envelope, labels, &filter, start.elapsed().as_secs_f64())?;
            }
            Err(why) => {
                self.output.count_failure();
                log::warn!("frame {}: {why}", envelope.seq);
            }
        }
        Ok(())
    }

    fn update_geometric(&mut self) -> Result<(), ModuleError> {
        self.take_images()?;
        let Some(sub) = &self.cloud_in else {
            return Ok(());
        };
        let Some(m) = sub.try_receive_latest()? else {
            return Ok(());
        };
        let envelope = m.envelope();
        let view = m.header().view;
        let start = Instant::now();
        // The left image the cloud was computed from has the cloud's envelope. The cloud is
        // segmented where it lies, in the sample's shared memory.
        let Some((_, w, h, rgb)) = self
            .images
            .iter()
            .find(|(e, ..)| e.seq == envelope.seq && e.stamp == envelope.stamp)
        else {
            drop(m);
            self.output.count_failure();
            log::warn!(
                "cloud {} has no left image with its envelope (is {} connected?)",
                envelope.seq,
                self.settings.image
            );
            return Ok(());
        };
        let result = match (&mut self.engine, RgbImage::new(*w, *h, rgb)) {
            (Engine::Geometric(seg), Ok(image)) => seg
                .segment(&SegmentationInput {
                    image,
                    cloud: Some(CloudInput {
                        points: m.payload(),
                        view,
                    }),
                })
                .map_err(|e| e.to_string()),
            (_, Err(e)) => Err(e.to_string()),
            _ => Err("not the geometric source".into()),
        };
        drop(m);
        self.segment_and_publish(envelope, result, start)
    }

    fn update_onnx(&mut self) -> Result<(), ModuleError> {
        let Some(sub) = &self.image_in else {
            return Ok(());
        };
        let Some(m) = sub.try_receive_latest()? else {
            return Ok(());
        };
        let info = m.header().info();
        let envelope = m.envelope();
        let packed = packed_rgb(&info, m.payload(), &mut self.rgb);
        drop(m);
        let start = Instant::now();
        let result = packed.and_then(|()| {
            let image =
                RgbImage::new(info.width, info.height, &self.rgb).map_err(|e| e.to_string())?;
            match &mut self.engine {
                Engine::Onnx(seg) => seg
                    .segment(&SegmentationInput { image, cloud: None })
                    .map_err(|e| e.to_string()),
                _ => Err("not the onnx source".into()),
            }
        });
        self.segment_and_publish(envelope, result, start)
    }

    fn update_external(&mut self) -> Result<(), ModuleError> {
        let Some(sub) = &self.external_in else {
            return Ok(());
        };
        let Some(m) = sub.try_receive_latest()? else {
            return Ok(());
        };
        let start = Instant::now();
        let info = m.header().info();
        let envelope = m.envelope();
        let result = external_regions(&info, m.payload()).and_then(|regions| {
            self.settings
                .external_filter
                .apply(info.width, info.height, &regions)
                .map_err(|e| e.to_string())
        });
        drop(m);
        self.segment_and_publish(envelope, result, start)
    }
}

impl SegmentationModule for MaskSegmentationModule {
    type Settings = MaskSettings;

    fn output(&self) -> &SegmentationOutput {
        &self.output
    }

    fn settings(&self) -> &MaskSettings {
        &self.settings
    }

    fn initial_settings(&self) -> &MaskSettings {
        &self.initial
    }

    fn setting_path(&self, key: &str) -> String {
        // Short names reach the current source's group and filter (`set min_area 200`).
        let s = &self.settings;
        if setting_text(s, key).is_some() {
            return key.to_owned();
        }
        let group = match s.source {
            MaskSource::Geometric => "geometric",
            MaskSource::Onnx => "onnx",
            MaskSource::External => "external_filter",
        };
        [format!("{group}.filter.{key}"), format!("{group}.{key}")]
            .into_iter()
            .find(|k| setting_text(s, k).is_some())
            .unwrap_or_else(|| key.to_owned())
    }

    fn is_fixed(&self, path: &str) -> bool {
        ["source", "image", "cloud", "external_port"].contains(&path)
    }

    fn apply(&mut self, settings: MaskSettings) -> Result<(), String> {
        if settings.source != self.settings.source {
            return Err("the source is fixed at start".into());
        }
        self.engine = build_engine(&settings).map_err(|e| e.to_string())?;
        self.settings = settings;
        Ok(())
    }
}

/// The instance ids of an external label image as a region map.
fn external_regions(info: &iolite_ports::ImageInfo, payload: &[u8]) -> Result<Vec<u32>, String> {
    if info.pixel_format() != Some(PixelFormat::Mono8) {
        return Err("external masks must be mono8 label images".into());
    }
    if !info.is_consistent(payload.len()) {
        return Err("mask layout does not match the payload".into());
    }
    let (w, row) = (info.width as usize, (info.row_bytes as usize).max(1));
    Ok(payload
        .chunks(row)
        .take(info.height as usize)
        .flat_map(|r| r[..w].iter().map(|&l| u32::from(l)))
        .collect())
}

impl Module for MaskSegmentationModule {
    type Settings = MaskSettings;

    const DEFAULT_NAME: &'static str = "/maskSegmentation";

    fn configure(ctx: &Context, s: MaskSettings) -> Result<Self, ModuleError> {
        let engine = build_engine(&s)?;
        let image_port = PortName::new(&s.image)?;
        let cloud_port = PortName::new(&s.cloud)?;
        let external_port = PortName::new(&s.external_port)?;
        let (image_in, cloud_in, external_in, wake) = match s.source {
            MaskSource::Geometric => (
                Some(
                    ctx.subscriber::<Image>(image_port.as_str())?
                        .depth(IMAGES_KEPT)
                        .create()?,
                ),
                Some(ctx.subscriber::<Cloud>(cloud_port.as_str())?.create()?),
                None,
                cloud_port,
            ),
            MaskSource::Onnx => (
                Some(ctx.subscriber::<Image>(image_port.as_str())?.create()?),
                None,
                None,
                image_port,
            ),
            MaskSource::External => (
                None,
                None,
                Some(ctx.subscriber::<Image>(external_port.as_str())?.create()?),
                external_port,
            ),
        };
        Ok(Self {
            wake,
            image_in,
            cloud_in,
            external_in,
            images: VecDeque::new(),
            rgb: Vec::new(),
            engine,
            output: SegmentationOutput::create(ctx)?,
            initial: s.clone(),
            settings: s,
        })
    }

    fn period(&self) -> Option<Duration> {
        Some(Duration::from_millis(200))
    }

    fn wake_on(&self) -> Vec<PortName> {
        let mut ports = vec![self.wake.clone()];
        if self.settings.source == MaskSource::Geometric
            && let Ok(p) = PortName::new(&self.settings.image)
        {
            ports.push(p);
        }
        ports
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        match self.settings.source {
            MaskSource::Geometric => self.update_geometric()?,
            MaskSource::Onnx => self.update_onnx()?,
            MaskSource::External => self.update_external()?,
        }
        Ok(Flow::Continue)
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        self.respond_segmentation(command)
            .map_or(Reply::Unknown, Reply::Send)
    }

    fn help(&self) -> Vec<String> {
        let mut words = SegmentationOutput::help();
        words.push(
            "settings: source image cloud geometric.* onnx.* external_filter.*; \
             short names reach the source's filter (set min_area 200)"
                .into(),
        );
        words
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_ports::ImageInfo;

    #[test]
    fn external_masks_must_be_mono_and_whole() {
        let info = ImageInfo::packed(3, 2, PixelFormat::Mono8, 0.0);
        assert_eq!(
            external_regions(&info, &[0, 1, 1, 2, 2, 0]).unwrap(),
            [0, 1, 1, 2, 2, 0]
        );
        assert!(external_regions(&info, &[0, 1]).is_err());
        let rgb = ImageInfo::packed(3, 2, PixelFormat::Rgb8, 0.0);
        assert!(external_regions(&rgb, &[0; 18]).is_err());
    }

    #[test]
    fn onnx_without_a_model_is_refused() {
        let s = MaskSettings {
            source: MaskSource::Onnx,
            ..MaskSettings::default()
        };
        assert!(build_engine(&s).is_err());
    }
}
