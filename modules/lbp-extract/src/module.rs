//! The `lbp-extract` module: left images in, blobs and labels out, lbpExtract's RPC.

use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, Context, Flow, Image, Module, ModuleError, PortName, Reply, Subscriber, setting_text,
};
use iolite_segmentation::lbp::{LbpSegmenter, LbpSettings};
use iolite_segmentation::{
    RgbImage, SegmentationInput, SegmentationModule, SegmentationOutput, Segmenter, packed_rgb,
};
use serde::{Deserialize, Serialize};

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LbpExtractSettings {
    /// The left camera image port (rgb or mono).
    pub image: String,
    /// lbpExtract's parameters (snake case: `min_area`, `max_area`, `radius`, ...).
    pub lbp: LbpSettings,
}

impl Default for LbpExtractSettings {
    fn default() -> Self {
        Self {
            image: "/icub/camcalib/left/out".into(),
            lbp: LbpSettings::default(),
        }
    }
}

/// The lbp-extract module.
pub struct LbpExtractModule {
    image_port: PortName,
    image_in: Subscriber<Image>,
    output: SegmentationOutput,
    segmenter: LbpSegmenter,
    settings: LbpExtractSettings,
    initial: LbpExtractSettings,
    rgb: Vec<u8>,
}

impl SegmentationModule for LbpExtractModule {
    type Settings = LbpExtractSettings;

    fn output(&self) -> &SegmentationOutput {
        &self.output
    }

    fn settings(&self) -> &LbpExtractSettings {
        &self.settings
    }

    fn initial_settings(&self) -> &LbpExtractSettings {
        &self.initial
    }

    fn setting_path(&self, key: &str) -> String {
        // lbpExtract's names are the `lbp` group's; `image` is the module's own.
        if setting_text(&self.settings.lbp, key).is_some() {
            format!("lbp.{key}")
        } else {
            key.to_owned()
        }
    }

    fn is_fixed(&self, path: &str) -> bool {
        path == "image"
    }

    fn apply(&mut self, settings: LbpExtractSettings) -> Result<(), String> {
        self.segmenter = LbpSegmenter::new(settings.lbp).map_err(|e| e.to_string())?;
        self.settings = settings;
        Ok(())
    }
}

impl Module for LbpExtractModule {
    type Settings = LbpExtractSettings;

    const DEFAULT_NAME: &'static str = "/lbpExtract";

    fn configure(ctx: &Context, s: LbpExtractSettings) -> Result<Self, ModuleError> {
        let image_port = PortName::new(&s.image)?;
        Ok(Self {
            image_in: ctx.subscriber::<Image>(image_port.as_str())?.create()?,
            image_port,
            output: SegmentationOutput::create(ctx)?,
            segmenter: LbpSegmenter::new(s.lbp)?,
            initial: s.clone(),
            settings: s,
            rgb: Vec::new(),
        })
    }

    fn period(&self) -> Option<Duration> {
        Some(Duration::from_millis(200))
    }

    fn wake_on(&self) -> Vec<PortName> {
        vec![self.image_port.clone()]
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        let Some(m) = self.image_in.try_receive_latest()? else {
            return Ok(Flow::Continue);
        };
        let info = m.header().info();
        let envelope = m.envelope();
        if let Err(why) = packed_rgb(&info, m.payload(), &mut self.rgb) {
            self.output.count_failure();
            log::warn!("refused image {}: {why}", envelope.seq);
            return Ok(Flow::Continue);
        }
        drop(m);
        let start = Instant::now();
        let image = RgbImage::new(info.width, info.height, &self.rgb)?;
        match self
            .segmenter
            .segment(&SegmentationInput { image, cloud: None })
        {
            Ok(labels) => {
                let filter = self.settings.lbp.blob_filter();
                self.output
                    .publish(envelope, labels, &filter, start.elapsed().as_secs_f64())?;
            }
            Err(e) => {
                self.output.count_failure();
                log::warn!("image {}: {e}", envelope.seq);
            }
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
            "settings: Radius Neighbours TopBound MinArcLength MaxArcLength MinArea MaxArea \
             MinWidth NumIteration bbOffset (and iolite's margin smoothness threshold)"
                .into(),
        );
        words.push("resetAllValues: same as reset".into());
        words
    }
}
