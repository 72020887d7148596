//! The `lbp-extract` module: left images in, blobs and labels out, lbpExtract's RPC.

use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, Context, Flow, Image, Module, ModuleError, PortName, Reply, Subscriber, Value, nack,
    setting_text, with_setting,
};
use iolite_segmentation::lbp::{LbpSegmenter, LbpSettings};
use iolite_segmentation::output::ok;
use iolite_segmentation::{
    RgbImage, SegmentationInput, SegmentationOutput, Segmenter, SettingCommand, packed_rgb,
    parse_setting,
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

impl LbpExtractModule {
    fn apply(&mut self, settings: LbpExtractSettings) -> Result<(), String> {
        self.segmenter = LbpSegmenter::new(settings.lbp).map_err(|e| e.to_string())?;
        self.settings = settings;
        Ok(())
    }

    fn setting(&mut self, cmd: SettingCommand) -> Bottle {
        // lbpExtract's names are the `lbp` group's; `image` is the module's own.
        let full = |key: &str| {
            if setting_text(&self.settings.lbp, key).is_some() {
                format!("lbp.{key}")
            } else {
                key.to_owned()
            }
        };
        match cmd {
            SettingCommand::Get { key } => match setting_text(&self.settings, &full(&key)) {
                Some(text) => {
                    Bottle::parse(&text).unwrap_or_else(|_| Bottle::new().with(Value::String(text)))
                }
                None => nack(&format!("no setting {key}")),
            },
            SettingCommand::Set { key, value } => {
                if key == "image" {
                    return nack("the image port is fixed at start");
                }
                match with_setting(&self.settings, &full(&key), &value) {
                    Ok(s) => match self.apply(s) {
                        Ok(()) => ok(),
                        Err(why) => nack(&why),
                    },
                    Err(e) => nack(&e.to_string()),
                }
            }
        }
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
        if let Some(reply) = self.output.answer(command) {
            return Reply::Send(reply);
        }
        if let Some(parsed) = parse_setting(command) {
            return Reply::Send(match parsed {
                Ok(cmd) => self.setting(cmd),
                Err(why) => nack(&why),
            });
        }
        match command.command().as_deref() {
            Some("reset" | "resetAllValues") => {
                let initial = self.initial.clone();
                Reply::Send(match self.apply(initial) {
                    Ok(()) => ok(),
                    Err(why) => nack(&why),
                })
            }
            _ => Reply::Unknown,
        }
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
