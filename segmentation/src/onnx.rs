//! The `onnx` mask source: any instance-segmentation model in ONNX, run on the CPU with
//! [tract](https://github.com/sonos/tract), its masks turned into a region map (one value per
//! instance, the higher-scoring instance winning where masks overlap) and then into a
//! [`LabelImage`] by the [`BlobFilter`] of the options.
//!
//! # Layouts
//!
//! Two output layouts are decoded ([`OnnxLayout`]):
//!
//! - [`OnnxLayout::MaskRcnn`], torchvision's Mask R-CNN export: four outputs, `boxes`
//!   `[N, 4]` (x1 y1 x2 y2, input pixels), `labels` `[N]` (class ids, any integer or float
//!   type), `scores` `[N]` and `masks` `[N, 1, H, W]` (or `[N, H, W]`): probabilities already
//!   pasted onto the input canvas. The model has done its own non-maximum suppression; none
//!   is done here.
//! - [`OnnxLayout::YoloSeg`], ultralytics YOLOv8 / YOLO11 segmentation export: `output0`
//!   `[1, 4 + nc + nm, A]` (per anchor: box centre x, centre y, width, height in input pixels,
//!   `nc` class scores, `nm` mask coefficients) and `output1` `[1, nm, H/4, W/4]` (the mask
//!   prototypes). An anchor's class is its best class score, its score that score; the
//!   candidates go through greedy non-maximum suppression by box IoU (per class unless
//!   [`OnnxOptions::agnostic_nms`]), and each kept instance's mask is
//!   `sigmoid(coefficients . prototypes)`, upsampled bilinearly and cropped to its box.
//!
//! The outputs are taken in the model's declared order, or by name with
//! [`OnnxOptions::outputs`]; extra outputs are pruned from the plan.
//!
//! # Pre-processing
//!
//! The model has one `f32` input, `[1, 3, H, W]` (or `[3, H, W]` when the model declares rank
//! 3, as torchvision's detection exports do). The image is resized bilinearly (pixel centres
//! aligned, as OpenCV's `INTER_LINEAR`) to the input size, either stretched or, with
//! [`OnnxOptions::letterbox`] (the default, as ultralytics does), scaled to fit with its aspect
//! ratio kept and centred on a [`OnnxOptions::pad_value`] border. Each channel, in the model's
//! order ([`OnnxOptions::bgr`]), becomes `(pixel * scale - mean[c]) / std[c]`. The input size
//! is [`OnnxOptions::input_width`] x [`OnnxOptions::input_height`], or, where those are 0, the
//! size the model declares, or, for a model with free height and width, the image's own size
//! (the model is then planned again whenever the image size changes).
//!
//! # Post-processing
//!
//! Instances under [`OnnxOptions::score_threshold`] or outside [`OnnxOptions::classes`] are
//! dropped, the best [`OnnxOptions::max_instances`] are kept, and every image pixel takes the
//! best-scoring instance whose mask, sampled bilinearly at the pixel's centre mapped into the
//! input, is above [`OnnxOptions::mask_threshold`]. Region values are 1 for the best instance,
//! 2 for the next, ... ([`OnnxDetections`]); [`OnnxSegmenter::segment`] hands the map to the
//! [`BlobFilter`].
//!
//! # Limits
//!
//! The model must carry its weights in its bytes (no external data files: this library opens
//! no files). End-to-end exports with the suppression inside the graph (YOLOv10, `nms=True`)
//! and transposed YOLO outputs (`[1, A, 4 + nc + nm]`) are not decoded. Operators tract does
//! not support give [`SegmentationError::Model`] when the model is planned. tract panics on
//! some malformed models; those panics are caught and become [`SegmentationError::Model`]
//! (the panic hook still prints them).

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tract_onnx::prelude::{
    DatumExt, Framework, InferenceModel, InferenceModelExt, IntoRunnable, IntoTValue, TValue,
    Tensor, TractError, TypedRunnableModel, tvec,
};
use tract_onnx::tract_hir::infer::Factoid;

use crate::labels::{BlobFilter, LabelImage, SegmentationError};
use crate::segmenter::{RgbImage, SegmentationInput, Segmenter};

/// How a model's outputs are laid out, and so how they are decoded (see the [module
/// doc](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum OnnxLayout {
    /// torchvision Mask R-CNN: `boxes` `[N, 4]`, `labels` `[N]`, `scores` `[N]`, `masks`
    /// `[N, 1, H, W]` probabilities at input size.
    MaskRcnn,
    /// ultralytics YOLOv8 / YOLO11 segmentation: `output0` `[1, 4 + nc + nm, A]` and protos
    /// `output1` `[1, nm, H/4, W/4]`.
    #[default]
    YoloSeg,
}

impl OnnxLayout {
    /// What the outputs the layout reads are, in order.
    fn output_roles(self) -> &'static [&'static str] {
        match self {
            Self::MaskRcnn => &["boxes", "labels", "scores", "masks"],
            Self::YoloSeg => &["detections", "prototypes"],
        }
    }
}

/// How an ONNX model is fed and read. The defaults fit an ultralytics YOLO-seg export (and, but
/// for `layout`, a torchvision Mask R-CNN export, which normalises inside its graph).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnnxOptions {
    /// The output layout ([`OnnxLayout::YoloSeg`]).
    pub layout: OnnxLayout,
    /// Model input width, pixels; 0 (the default) takes the model's declared width, or the
    /// image's for a model whose size is free. Set with `input_height`, both or neither.
    pub input_width: u32,
    /// Model input height, pixels; 0 (the default) as `input_width`.
    pub input_height: u32,
    /// Scale the image to fit the input with its aspect ratio kept and pad the rest (true, as
    /// ultralytics does); false stretches it to the input size.
    pub letterbox: bool,
    /// The colour of the letterbox border, every channel (114, ultralytics' grey).
    pub pad_value: u8,
    /// Each 0-255 pixel value is multiplied by this first (1/255).
    pub scale: f32,
    /// Then this is subtracted, per model channel ([0, 0, 0]).
    pub mean: [f32; 3],
    /// Then it is divided by this, per model channel ([1, 1, 1]).
    pub std: [f32; 3],
    /// Feed the channels blue, green, red (false: red, green, blue).
    pub bgr: bool,
    /// Instances scoring under this are dropped (0.5).
    pub score_threshold: f32,
    /// A pixel belongs to an instance where its mask is above this (0.5).
    pub mask_threshold: f32,
    /// YOLO-seg non-maximum suppression: a candidate overlapping a better one by a box IoU
    /// above this is dropped (0.5). Mask R-CNN models suppress inside the graph.
    pub iou_threshold: f32,
    /// YOLO-seg: suppress across classes too (false: only within a class, as ultralytics).
    pub agnostic_nms: bool,
    /// The most instances kept a frame, best first (100).
    pub max_instances: usize,
    /// Keep only instances of these class ids (`None`, the default, keeps all). Mask R-CNN:
    /// the model's labels (COCO category ids for torchvision); YOLO-seg: the index of the best
    /// class score, which is taken before this filter, as ultralytics does.
    pub classes: Option<Vec<u32>>,
    /// The model outputs to read, by name, in the layout's order (Mask R-CNN: boxes, labels,
    /// scores, masks; YOLO-seg: detections, prototypes). Empty (the default): the model's first
    /// outputs in declared order.
    pub outputs: Vec<String>,
    /// Which regions become blobs ([`BlobFilter::default`]).
    pub filter: BlobFilter,
}

impl Default for OnnxOptions {
    fn default() -> Self {
        Self {
            layout: OnnxLayout::YoloSeg,
            input_width: 0,
            input_height: 0,
            letterbox: true,
            pad_value: 114,
            scale: 1.0 / 255.0,
            mean: [0.0; 3],
            std: [1.0; 3],
            bgr: false,
            score_threshold: 0.5,
            mask_threshold: 0.5,
            iou_threshold: 0.5,
            agnostic_nms: false,
            max_instances: 100,
            classes: None,
            outputs: Vec::new(),
            filter: BlobFilter::default(),
        }
    }
}

impl OnnxOptions {
    /// The defaults with another layout.
    pub fn for_layout(layout: OnnxLayout) -> Self {
        Self {
            layout,
            ..Self::default()
        }
    }

    /// Checks the numbers.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] naming the bad one: an input size with one side 0,
    /// a non-finite `scale` or `mean`, a zero or non-finite `std`, a threshold outside 0 to 1,
    /// `max_instances` 0, an `outputs` list of the wrong length for the layout, or a bad
    /// [`BlobFilter`].
    pub fn validate(&self) -> Result<(), SegmentationError> {
        let bad = |what: String| Err(SegmentationError::Setting(what));
        if (self.input_width == 0) != (self.input_height == 0) {
            return bad(format!(
                "input size {}x{}: set both sides or neither",
                self.input_width, self.input_height
            ));
        }
        if !self.scale.is_finite() || self.mean.iter().any(|m| !m.is_finite()) {
            return bad(format!(
                "scale {} and mean {:?} must be finite",
                self.scale, self.mean
            ));
        }
        if self.std.iter().any(|s| !s.is_finite() || *s == 0.0) {
            return bad(format!("std {:?} must be finite and non-zero", self.std));
        }
        for (name, value) in [
            ("score_threshold", self.score_threshold),
            ("mask_threshold", self.mask_threshold),
            ("iou_threshold", self.iou_threshold),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return bad(format!("{name} {value} is outside 0 to 1"));
            }
        }
        if self.max_instances == 0 {
            return bad("max_instances is 0".into());
        }
        let roles = self.layout.output_roles();
        if !self.outputs.is_empty() && self.outputs.len() != roles.len() {
            return bad(format!(
                "outputs names {} models outputs, the {:?} layout reads {} ({})",
                self.outputs.len(),
                self.layout,
                roles.len(),
                roles.join(", ")
            ));
        }
        self.filter.validate()
    }
}

/// One instance the model found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnnxInstance {
    /// Its value in [`OnnxDetections::regions`]: 1 for the best-scoring instance, 2 for the
    /// next, ...
    pub region: u32,
    /// Class id (Mask R-CNN label, YOLO-seg best class index).
    pub class: u32,
    /// Score, 0 to 1.
    pub score: f32,
    /// Box `[x1, y1, x2, y2]` in image pixels (continuous: the image spans 0 to width), as the
    /// model gave it, not clamped to the image.
    pub bbox: [f32; 4],
}

/// What the model found in one frame, before the blob filter.
#[derive(Debug, Clone, PartialEq)]
pub struct OnnxDetections {
    /// The instances kept, best first; some may own no pixel (their mask is empty or covered
    /// by better ones).
    pub instances: Vec<OnnxInstance>,
    /// The region map, row-major, the image's size: the [`OnnxInstance::region`] owning each
    /// pixel, 0 for none.
    pub regions: Vec<u32>,
}

/// Instance segmentation by an ONNX model: see the [module doc](self).
///
/// # Example
/// ```no_run
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use iolite_segmentation::onnx::{OnnxLayout, OnnxOptions, OnnxSegmenter};
/// use iolite_segmentation::{RgbImage, SegmentationInput, Segmenter};
///
/// let bytes = std::fs::read("yolo11n-seg.onnx")?; // the caller reads the file
/// let options = OnnxOptions::for_layout(OnnxLayout::YoloSeg);
/// let mut segmenter = OnnxSegmenter::from_bytes(&bytes, options)?;
/// let pixels = vec![0u8; 320 * 240 * 3];
/// let image = RgbImage::new(320, 240, &pixels)?;
/// let labels = segmenter.segment(&SegmentationInput { image, cloud: None })?;
/// assert_eq!(labels.width(), 320);
/// # Ok(())
/// # }
/// ```
pub struct OnnxSegmenter {
    options: OnnxOptions,
    /// The parsed model, outputs selected, input fact as the file declares it.
    model: InferenceModel,
    /// Input `[1, 3, H, W]` (true) or `[3, H, W]`.
    batched: bool,
    /// Height and width the model declares, where concrete.
    declared: Option<(usize, usize)>,
    /// The plan for the last input size, `(width, height, plan)`.
    plan: Option<(usize, usize, Arc<TypedRunnableModel>)>,
}

impl fmt::Debug for OnnxSegmenter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OnnxSegmenter")
            .field("options", &self.options)
            .field("batched", &self.batched)
            .field("declared", &self.declared)
            .field("planned", &self.plan.as_ref().map(|(w, h, _)| (*w, *h)))
            .finish()
    }
}

impl OnnxSegmenter {
    /// Parses an ONNX model (the bytes of a `.onnx` file) and, where its input size is known
    /// (from the options or the model), plans it for that size.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] for bad options ([`OnnxOptions::validate`]);
    /// [`SegmentationError::Model`] for bytes that are no ONNX model, a model tract cannot
    /// plan, a model without exactly one input of rank 3 or 4 with 3 channels, or an input size
    /// in the options other than the one the model declares; [`SegmentationError::ModelOutput`]
    /// for a model with fewer outputs than the layout reads, or without the named ones. A
    /// panic inside tract (it has a few on malformed models) is caught and reported as
    /// [`SegmentationError::Model`] too.
    pub fn from_bytes(model: &[u8], options: OnnxOptions) -> Result<Self, SegmentationError> {
        options.validate()?;
        let mut inference = guarded("cannot read the model", || {
            tract_onnx::onnx().model_for_read(&mut &model[..])
        })?;
        Self::select_outputs(&mut inference, &options)?;
        let inputs = inference
            .input_outlets()
            .map_err(|e| model_error("no inputs", &e))?
            .len();
        if inputs != 1 {
            return Err(logged(SegmentationError::Model(format!(
                "the model has {inputs} inputs, one image input expected"
            ))));
        }
        let fact = inference
            .input_fact(0)
            .map_err(|e| model_error("no input fact", &e))?;
        let dims: Option<Vec<Option<i64>>> = (!fact.shape.is_open()).then(|| {
            fact.shape
                .dims()
                .map(|d| d.concretize().and_then(|d| d.to_i64().ok()))
                .collect()
        });
        let batched = match dims.as_ref().map(Vec::len) {
            None | Some(4) => true,
            Some(3) => false,
            Some(rank) => {
                return Err(logged(SegmentationError::Model(format!(
                    "the model input has rank {rank}, expected 1x3xHxW or 3xHxW"
                ))));
            }
        };
        let mut declared = None;
        if let Some(dims) = &dims {
            let first = dims.len() - 3;
            if let Some(c) = dims[first].filter(|&c| c != 3) {
                return Err(logged(SegmentationError::Model(format!(
                    "the model input has {c} channels, 3 expected"
                ))));
            }
            if let (Some(h), Some(w)) = (dims[first + 1], dims[first + 2])
                && h > 0
                && w > 0
            {
                declared = Some((h as usize, w as usize));
            }
        }
        if let Some((h, w)) = declared
            && options.input_width != 0
            && (options.input_width as usize, options.input_height as usize) != (w, h)
        {
            return Err(logged(SegmentationError::Model(format!(
                "input size {}x{} set, the model declares {w}x{h}",
                options.input_width, options.input_height
            ))));
        }
        let mut segmenter = Self {
            options,
            model: inference,
            batched,
            declared,
            plan: None,
        };
        if let Some((w, h)) = segmenter.fixed_input_size() {
            let _ = segmenter.plan_for(w, h)?;
        }
        Ok(segmenter)
    }

    /// The options it was made with.
    pub fn options(&self) -> &OnnxOptions {
        &self.options
    }

    /// Runs the model on `image` and decodes its instances and region map, before the blob
    /// filter.
    ///
    /// # Errors
    /// [`SegmentationError::Input`] for an empty image; [`SegmentationError::Model`] if tract
    /// cannot plan or run the model at this input size; [`SegmentationError::ModelOutput`] for
    /// outputs of the wrong type or shape for the layout, or with NaN or infinite values.
    pub fn detect(&mut self, image: &RgbImage<'_>) -> Result<OnnxDetections, SegmentationError> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        if w == 0 || h == 0 {
            return Err(logged(SegmentationError::Input(format!(
                "empty image of {w}x{h} pixels"
            ))));
        }
        let (in_w, in_h) = self.fixed_input_size().unwrap_or((w, h));
        let plan = self.plan_for(in_w, in_h)?;
        let geometry = Geometry::new(w, h, in_w, in_h, self.options.letterbox);
        let input = self.preprocess(image, &geometry)?;
        let outputs = guarded("the model failed to run", || {
            plan.run(tvec![input.into_tvalue()])
        })?;
        let frame = match self.options.layout {
            OnnxLayout::MaskRcnn => self.decode_mask_rcnn(&outputs)?,
            OnnxLayout::YoloSeg => self.decode_yolo_seg(&outputs)?,
        };
        let regions = paint(&frame, &geometry, self.options.mask_threshold);
        let instances = frame
            .detections
            .iter()
            .zip(1..)
            .map(|(d, region)| OnnxInstance {
                region,
                class: d.class,
                score: d.score,
                bbox: geometry.box_to_image(d.bbox),
            })
            .collect();
        Ok(OnnxDetections { instances, regions })
    }

    /// The input size fixed by the options or the model, `(width, height)`.
    fn fixed_input_size(&self) -> Option<(usize, usize)> {
        if self.options.input_width != 0 {
            Some((
                self.options.input_width as usize,
                self.options.input_height as usize,
            ))
        } else {
            self.declared.map(|(h, w)| (w, h))
        }
    }

    /// Points the model's outputs at the ones the layout reads.
    fn select_outputs(
        model: &mut InferenceModel,
        options: &OnnxOptions,
    ) -> Result<(), SegmentationError> {
        let roles = options.layout.output_roles();
        if !options.outputs.is_empty() {
            let context = format!("cannot select outputs {:?}", options.outputs);
            guarded(&context, || model.select_outputs_by_name(&options.outputs)).map_err(|e| {
                match e {
                    SegmentationError::Model(reason) => SegmentationError::ModelOutput(reason),
                    e => e,
                }
            })?;
        }
        let outlets = model
            .output_outlets()
            .map_err(|e| model_error("no outputs", &e))?
            .to_vec();
        if outlets.len() < roles.len() {
            return Err(logged(SegmentationError::ModelOutput(format!(
                "the {:?} layout reads {} outputs ({}), the model has {}",
                options.layout,
                roles.len(),
                roles.join(", "),
                outlets.len()
            ))));
        }
        model
            .select_output_outlets(&outlets[..roles.len()])
            .map_err(|e| model_error("cannot select outputs", &e))
    }

    /// The plan for a `width` x `height` input, made if the last one was for another size.
    fn plan_for(
        &mut self,
        width: usize,
        height: usize,
    ) -> Result<Arc<TypedRunnableModel>, SegmentationError> {
        if let Some((w, h, plan)) = &self.plan
            && (*w, *h) == (width, height)
        {
            return Ok(plan.clone());
        }
        let shape = if self.batched {
            vec![1, 3, height, width]
        } else {
            vec![3, height, width]
        };
        let context = format!("cannot plan the model for a {width}x{height} input");
        let plan = guarded(&context, || {
            self.model
                .clone()
                .with_input_fact(0, f32::fact(shape).into())?
                .into_optimized()?
                .into_runnable()
        })?;
        log::debug!("onnx: model planned for a {width}x{height} input");
        self.plan = Some((width, height, plan.clone()));
        Ok(plan)
    }

    /// The input tensor: the image resized (see [`Geometry`]) and normalised.
    fn preprocess(&self, image: &RgbImage<'_>, g: &Geometry) -> Result<Tensor, SegmentationError> {
        let o = &self.options;
        let (w, h) = (image.width() as usize, image.height() as usize);
        let data = image.data();
        let plane = g.in_w * g.in_h;
        let mut input = vec![0f32; 3 * plane];
        // Per model channel: which image channel, and the affine map of a 0-255 value.
        let channels: [(usize, f32, f32); 3] = std::array::from_fn(|c| {
            let source = if o.bgr { 2 - c } else { c };
            (source, o.scale / o.std[c], -o.mean[c] / o.std[c])
        });
        let columns = resize_taps(g.in_w, g.x0, g.content_w, w);
        let rows = resize_taps(g.in_h, g.y0, g.content_h, h);
        let pad = f32::from(o.pad_value);
        for (y, row) in rows.iter().enumerate() {
            for (x, column) in columns.iter().enumerate() {
                let mut rgb = [pad; 3];
                if let (Some((v0, v1, fy)), Some((u0, u1, fx))) = (row, column) {
                    let at = |u: usize, v: usize, k: usize| f32::from(data[3 * (v * w + u) + k]);
                    for (k, value) in rgb.iter_mut().enumerate() {
                        let top = at(*u0, *v0, k) * (1.0 - fx) + at(*u1, *v0, k) * fx;
                        let bottom = at(*u0, *v1, k) * (1.0 - fx) + at(*u1, *v1, k) * fx;
                        *value = top * (1.0 - fy) + bottom * fy;
                    }
                }
                for (c, (source, gain, offset)) in channels.iter().enumerate() {
                    input[c * plane + y * g.in_w + x] = rgb[*source] * gain + offset;
                }
            }
        }
        let shape: &[usize] = if self.batched {
            &[1, 3, g.in_h, g.in_w]
        } else {
            &[3, g.in_h, g.in_w]
        };
        Tensor::from_shape(shape, &input).map_err(|e| model_error("input tensor", &e))
    }

    /// Whether an instance of this class is kept.
    fn class_kept(&self, class: u32) -> bool {
        self.options
            .classes
            .as_ref()
            .is_none_or(|keep| keep.contains(&class))
    }

    /// Decodes torchvision Mask R-CNN outputs.
    fn decode_mask_rcnn(&self, outputs: &[TValue]) -> Result<Frame, SegmentationError> {
        let o = &self.options;
        let [boxes, labels, scores, masks] = outputs else {
            return Err(output_error(format!(
                "{} outputs, 4 expected",
                outputs.len()
            )));
        };
        let n_boxes = leading_rank(boxes.shape(), 2)
            .filter(|s| s[1] == 4)
            .ok_or_else(|| shape_error("boxes", "[N, 4]", boxes.shape()))?[0];
        let n_labels = leading_rank(labels.shape(), 1)
            .ok_or_else(|| shape_error("labels", "[N]", labels.shape()))?[0];
        let n_scores = leading_rank(scores.shape(), 1)
            .ok_or_else(|| shape_error("scores", "[N]", scores.shape()))?[0];
        let mask_shape = match leading_rank(masks.shape(), 4) {
            Some(&[n, 1, mh, mw]) => [n, mh, mw],
            _ => match leading_rank(masks.shape(), 3) {
                Some(&[n, mh, mw]) => [n, mh, mw],
                _ => return Err(shape_error("masks", "[N, 1, H, W]", masks.shape())),
            },
        };
        let [n_masks, mask_h, mask_w] = mask_shape;
        if [n_labels, n_scores, n_masks].iter().any(|&n| n != n_boxes) {
            return Err(output_error(format!(
                "instance counts differ: {n_boxes} boxes, {n_labels} labels, {n_scores} scores, \
                 {n_masks} masks"
            )));
        }
        let labels = labels.cast_to::<i64>().map_err(|e| {
            output_error(format!("labels of type {:?}: {e:#}", labels.datum_type()))
        })?;
        let labels = plain_slice::<i64>(&labels, "labels")?.to_vec();
        let boxes = floats(boxes, "boxes", |b| Ok(b.to_vec()))?;
        let scores = floats(scores, "scores", |s| Ok(s.to_vec()))?;
        let mut kept = Vec::new();
        for (i, (&label, &score)) in labels.iter().zip(&scores).enumerate() {
            let class = u32::try_from(label)
                .map_err(|_| output_error(format!("label {label} of instance {i}")))?;
            if score >= o.score_threshold && self.class_kept(class) {
                kept.push((i, class, score));
            }
        }
        kept.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
        kept.truncate(o.max_instances);
        let plane = mask_h * mask_w;
        let detections = floats(masks, "masks", |m| {
            kept.iter()
                .map(|&(i, class, score)| {
                    Ok(Detection {
                        score,
                        class,
                        bbox: std::array::from_fn(|k| boxes[4 * i + k]),
                        mask: m[i * plane..(i + 1) * plane].to_vec(),
                    })
                })
                .collect::<Result<Vec<_>, _>>()
        })?;
        Ok(Frame {
            detections,
            mask_w,
            mask_h,
            crop: false,
        })
    }

    /// Decodes ultralytics YOLO-seg outputs.
    fn decode_yolo_seg(&self, outputs: &[TValue]) -> Result<Frame, SegmentationError> {
        let o = &self.options;
        let [detections, protos] = outputs else {
            return Err(output_error(format!(
                "{} outputs, 2 expected",
                outputs.len()
            )));
        };
        let p = leading_rank(protos.shape(), 3)
            .ok_or_else(|| shape_error("prototypes", "[1, nm, H/4, W/4]", protos.shape()))?;
        let (nm, mask_h, mask_w) = (p[0], p[1], p[2]);
        let d = leading_rank(detections.shape(), 2)
            .ok_or_else(|| shape_error("detections", "[1, 4 + nc + nm, A]", detections.shape()))?;
        let (rows, anchors) = (d[0], d[1]);
        if rows <= 4 + nm {
            return Err(output_error(format!(
                "detections of {rows} rows leave no class for 4 box rows and {nm} mask \
                 coefficients (prototypes {:?})",
                protos.shape()
            )));
        }
        let nc = rows - 4 - nm;
        let plane = mask_h * mask_w;
        floats(detections, "detections", |d| {
            let at = |row: usize, a: usize| d[row * anchors + a];
            let mut candidates = Vec::new();
            for a in 0..anchors {
                let (class, score) =
                    (0..nc)
                        .map(|k| (k, at(4 + k, a)))
                        .fold(
                            (0, f32::NEG_INFINITY),
                            |best, c| {
                                if c.1 > best.1 { c } else { best }
                            },
                        );
                let class = class as u32;
                if score >= o.score_threshold && self.class_kept(class) {
                    let (cx, cy, bw, bh) = (at(0, a), at(1, a), at(2, a), at(3, a));
                    let bbox = [cx - bw / 2.0, cy - bh / 2.0, cx + bw / 2.0, cy + bh / 2.0];
                    candidates.push((a, class, score, bbox));
                }
            }
            candidates.sort_by(|x, y| y.2.total_cmp(&x.2).then(x.0.cmp(&y.0)));
            let mut kept: Vec<(usize, u32, f32, [f32; 4])> = Vec::new();
            for c in candidates {
                if kept.len() == o.max_instances {
                    break;
                }
                let suppressed = kept
                    .iter()
                    .any(|k| (o.agnostic_nms || k.1 == c.1) && iou(&k.3, &c.3) > o.iou_threshold);
                if !suppressed {
                    kept.push(c);
                }
            }
            floats(protos, "prototypes", |p| {
                let detections = kept
                    .iter()
                    .map(|&(a, class, score, bbox)| {
                        let mut logits = vec![0f32; plane];
                        for k in 0..nm {
                            let coefficient = at(4 + nc + k, a);
                            let proto = &p[k * plane..(k + 1) * plane];
                            for (l, &q) in logits.iter_mut().zip(proto) {
                                *l += coefficient * q;
                            }
                        }
                        let mask = logits.iter().map(|&l| 1.0 / (1.0 + (-l).exp())).collect();
                        Detection {
                            score,
                            class,
                            bbox,
                            mask,
                        }
                    })
                    .collect();
                Ok(Frame {
                    detections,
                    mask_w,
                    mask_h,
                    crop: true,
                })
            })
        })
    }
}

impl Segmenter for OnnxSegmenter {
    /// Runs the model ([`OnnxSegmenter::detect`]) and hands its region map to the options'
    /// [`BlobFilter`]; the cloud is not used.
    fn segment(&mut self, input: &SegmentationInput<'_>) -> Result<LabelImage, SegmentationError> {
        let detections = self.detect(&input.image)?;
        log::debug!(
            "onnx: {} instances over the thresholds",
            detections.instances.len()
        );
        self.options.filter.apply(
            input.image.width(),
            input.image.height(),
            &detections.regions,
        )
    }
}

/// One decoded instance, its box and mask on the input canvas.
struct Detection {
    score: f32,
    class: u32,
    /// x1 y1 x2 y2, input pixels.
    bbox: [f32; 4],
    /// `mask_w * mask_h` probabilities over the whole input canvas.
    mask: Vec<f32>,
}

/// The instances of one frame, best first.
struct Frame {
    detections: Vec<Detection>,
    mask_w: usize,
    mask_h: usize,
    /// Keep mask pixels inside the box only (YOLO-seg).
    crop: bool,
}

/// Where the image lies in the model input: the `content_w` x `content_h` rectangle at
/// (`x0`, `y0`); the rest is letterbox padding.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    width: usize,
    height: usize,
    in_w: usize,
    in_h: usize,
    x0: usize,
    y0: usize,
    content_w: usize,
    content_h: usize,
}

impl Geometry {
    fn new(width: usize, height: usize, in_w: usize, in_h: usize, letterbox: bool) -> Self {
        let (content_w, content_h) = if letterbox {
            let s = (in_w as f64 / width as f64).min(in_h as f64 / height as f64);
            let fit =
                |side: usize, limit: usize| ((side as f64 * s).round() as usize).clamp(1, limit);
            (fit(width, in_w), fit(height, in_h))
        } else {
            (in_w, in_h)
        };
        Self {
            width,
            height,
            in_w,
            in_h,
            x0: (in_w - content_w) / 2,
            y0: (in_h - content_h) / 2,
            content_w,
            content_h,
        }
    }

    /// Input x of image x (continuous coordinates).
    fn x_to_input(&self, x: f32) -> f32 {
        x * self.content_w as f32 / self.width as f32 + self.x0 as f32
    }

    /// Input y of image y (continuous coordinates).
    fn y_to_input(&self, y: f32) -> f32 {
        y * self.content_h as f32 / self.height as f32 + self.y0 as f32
    }

    /// An input-pixel box in image pixels.
    fn box_to_image(&self, b: [f32; 4]) -> [f32; 4] {
        let x = |x: f32| (x - self.x0 as f32) * self.width as f32 / self.content_w as f32;
        let y = |y: f32| (y - self.y0 as f32) * self.height as f32 / self.content_h as f32;
        [x(b[0]), y(b[1]), x(b[2]), y(b[3])]
    }
}

/// Bilinear taps along one axis of the resize: for each of the `size` input pixels, `None` in
/// the padding, else the two source pixels and the weight of the second, pixel centres
/// aligned (source `src` pixels spread over `len` input pixels from `start`).
fn resize_taps(
    size: usize,
    start: usize,
    len: usize,
    src: usize,
) -> Vec<Option<(usize, usize, f32)>> {
    (0..size)
        .map(|i| {
            (start..start + len).contains(&i).then(|| {
                let s = ((i - start) as f32 + 0.5) * src as f32 / len as f32 - 0.5;
                let s = s.clamp(0.0, (src - 1) as f32);
                let lo = s.floor() as usize;
                (lo, (lo + 1).min(src - 1), s - lo as f32)
            })
        })
        .collect()
}

/// Bilinear taps to sample a `mask_len`-pixel mask axis spanning an `input_len` input axis,
/// at the given input coordinates.
fn mask_taps(coords: &[f32], input_len: usize, mask_len: usize) -> Vec<(usize, usize, f32)> {
    let k = mask_len as f32 / input_len as f32;
    coords
        .iter()
        .map(|&c| {
            let m = (c * k - 0.5).clamp(0.0, (mask_len - 1) as f32);
            let lo = m.floor() as usize;
            (lo, (lo + 1).min(mask_len - 1), m - lo as f32)
        })
        .collect()
}

/// The region map: each pixel to the best instance whose mask is above `threshold` there.
fn paint(frame: &Frame, g: &Geometry, threshold: f32) -> Vec<u32> {
    let (w, h) = (g.width, g.height);
    let mut regions = vec![0u32; w * h];
    if frame.mask_w == 0 || frame.mask_h == 0 {
        return regions;
    }
    let xs: Vec<f32> = (0..w).map(|u| g.x_to_input(u as f32 + 0.5)).collect();
    let ys: Vec<f32> = (0..h).map(|v| g.y_to_input(v as f32 + 0.5)).collect();
    let columns = mask_taps(&xs, g.in_w, frame.mask_w);
    let rows = mask_taps(&ys, g.in_h, frame.mask_h);
    for (d, region) in frame.detections.iter().zip(1..) {
        // Pixel centres inside the box: [x1, x2) x [y1, y2); the coordinates are increasing.
        let (u_range, v_range) = if frame.crop {
            let [x1, y1, x2, y2] = d.bbox;
            (
                xs.partition_point(|&x| x < x1)..xs.partition_point(|&x| x < x2),
                ys.partition_point(|&y| y < y1)..ys.partition_point(|&y| y < y2),
            )
        } else {
            (0..w, 0..h)
        };
        let m = &d.mask;
        for v in v_range {
            let (r0, r1, fy) = rows[v];
            for u in u_range.clone() {
                let pixel = &mut regions[v * w + u];
                if *pixel != 0 {
                    continue;
                }
                let (c0, c1, fx) = columns[u];
                let at = |r: usize, c: usize| m[r * frame.mask_w + c];
                let top = at(r0, c0) * (1.0 - fx) + at(r0, c1) * fx;
                let bottom = at(r1, c0) * (1.0 - fx) + at(r1, c1) * fx;
                if top * (1.0 - fy) + bottom * fy > threshold {
                    *pixel = region;
                }
            }
        }
    }
    regions
}

/// Intersection over union of two x1 y1 x2 y2 boxes (0 for empty ones).
fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let area = |b: &[f32; 4]| (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0);
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// `shape` without leading axes of size 1 beyond `rank`, if it then has that rank.
fn leading_rank(shape: &[usize], rank: usize) -> Option<&[usize]> {
    let mut s = shape;
    while s.len() > rank && s[0] == 1 {
        s = &s[1..];
    }
    (s.len() == rank).then_some(s)
}

/// The elements of a plain tensor of type `T`.
fn plain_slice<'t, T: tract_onnx::prelude::Datum>(
    t: &'t Tensor,
    what: &str,
) -> Result<&'t [T], SegmentationError> {
    t.try_as_plain_ram()
        .and_then(|view| view.as_slice::<T>())
        .map_err(|e| output_error(format!("{what}: {e:#}")))
}

/// Calls `f` on the elements of `t` as `f32`, after checking they are all finite.
fn floats<R>(
    t: &Tensor,
    what: &str,
    f: impl FnOnce(&[f32]) -> Result<R, SegmentationError>,
) -> Result<R, SegmentationError> {
    let cast = t
        .cast_to::<f32>()
        .map_err(|e| output_error(format!("{what} of type {:?}: {e:#}", t.datum_type())))?;
    let data = plain_slice::<f32>(&cast, what)?;
    if let Some(i) = data.iter().position(|v| !v.is_finite()) {
        return Err(output_error(format!(
            "{what} holds {} at element {i}",
            data[i]
        )));
    }
    f(data)
}

/// A shape mismatch.
fn shape_error(what: &str, expected: &str, got: &[usize]) -> SegmentationError {
    output_error(format!("{what} of shape {got:?}, expected {expected}"))
}

/// A [`SegmentationError::ModelOutput`], logged.
fn output_error(reason: String) -> SegmentationError {
    logged(SegmentationError::ModelOutput(reason))
}

/// A [`SegmentationError::Model`] from tract's error, logged.
fn model_error(context: &str, e: &TractError) -> SegmentationError {
    logged(SegmentationError::Model(format!("{context}: {e:#}")))
}

/// Runs a call into tract, its error or panic (tract has some on malformed models, e.g. a
/// node naming a missing input) as a [`SegmentationError::Model`] after `context`.
fn guarded<T>(
    context: &str,
    f: impl FnOnce() -> Result<T, TractError>,
) -> Result<T, SegmentationError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(|e| model_error(context, &e)),
        Err(panic) => {
            let reason = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(logged(SegmentationError::Model(format!(
                "{context}: tract panicked: {reason}"
            ))))
        }
    }
}

/// Logs an error at debug and returns it.
fn logged(e: SegmentationError) -> SegmentationError {
    log::debug!("onnx: {e}");
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use tract_onnx::pb;
    use tract_onnx::pb::attribute_proto::AttributeType;
    use tract_onnx::pb::tensor_proto::DataType;
    use tract_onnx::pb::tensor_shape_proto::{Dimension, dimension};

    // ---- building ONNX models ----

    fn tensor_f32(dims: &[i64], data: &[f32]) -> pb::TensorProto {
        pb::TensorProto {
            dims: dims.to_vec(),
            data_type: DataType::Float as i32,
            float_data: data.to_vec(),
            ..Default::default()
        }
    }

    fn tensor_i64(dims: &[i64], data: &[i64]) -> pb::TensorProto {
        pb::TensorProto {
            dims: dims.to_vec(),
            data_type: DataType::Int64 as i32,
            int64_data: data.to_vec(),
            ..Default::default()
        }
    }

    fn initializer(name: &str, mut t: pb::TensorProto) -> pb::TensorProto {
        t.name = name.into();
        t
    }

    fn ints(name: &str, values: &[i64]) -> pb::AttributeProto {
        pb::AttributeProto {
            name: name.into(),
            r#type: AttributeType::Ints as i32,
            ints: values.to_vec(),
            ..Default::default()
        }
    }

    fn node(
        op: &str,
        inputs: &[&str],
        output: &str,
        attribute: Vec<pb::AttributeProto>,
    ) -> pb::NodeProto {
        pb::NodeProto {
            op_type: op.into(),
            name: format!("{op}_{output}"),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.into()],
            attribute,
            ..Default::default()
        }
    }

    fn constant(output: &str, t: pb::TensorProto) -> pb::NodeProto {
        let value = pb::AttributeProto {
            name: "value".into(),
            r#type: AttributeType::Tensor as i32,
            t: Some(t),
            ..Default::default()
        };
        node("Constant", &[], output, vec![value])
    }

    /// A graph input or output; a negative dimension is a free one.
    fn value(name: &str, elem: DataType, dims: Option<&[i64]>) -> pb::ValueInfoProto {
        let shape = dims.map(|dims| pb::TensorShapeProto {
            dim: dims
                .iter()
                .enumerate()
                .map(|(i, &d)| Dimension {
                    value: Some(if d < 0 {
                        dimension::Value::DimParam(format!("d{i}"))
                    } else {
                        dimension::Value::DimValue(d)
                    }),
                    ..Default::default()
                })
                .collect(),
        });
        pb::ValueInfoProto {
            name: name.into(),
            r#type: Some(pb::TypeProto {
                value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                    elem_type: elem as i32,
                    shape,
                })),
                ..Default::default()
            }),
            ..Default::default()
        }
    }

    fn encode(
        node: Vec<pb::NodeProto>,
        initializer: Vec<pb::TensorProto>,
        input: Vec<pb::ValueInfoProto>,
        output: Vec<pb::ValueInfoProto>,
    ) -> Vec<u8> {
        pb::ModelProto {
            ir_version: 7,
            opset_import: vec![pb::OperatorSetIdProto {
                domain: String::new(),
                version: 13,
            }],
            producer_name: "iolite-segmentation tests".into(),
            graph: Some(pb::GraphProto {
                name: "test".into(),
                node,
                initializer,
                input,
                output,
                ..Default::default()
            }),
            ..Default::default()
        }
        .encode_to_vec()
    }

    /// 1x1 convolution weights lighting channel k up on colour k, for red, blue and green:
    /// logit +10 on the colour (red and blue both on magenta), -10 or less elsewhere.
    fn colour_conv(name: &str, colours: usize) -> (pb::TensorProto, pb::TensorProto) {
        let rgb = [[20.0, -20.0, 0.0], [0.0, -20.0, 20.0], [-20.0, 20.0, -20.0]];
        let w: Vec<f32> = rgb[..colours].iter().flatten().copied().collect();
        (
            initializer(
                &format!("{name}_w"),
                tensor_f32(&[colours as i64, 3, 1, 1], &w),
            ),
            initializer(
                &format!("{name}_b"),
                tensor_f32(&[colours as i64], &vec![-10.0; colours]),
            ),
        )
    }

    /// A Mask R-CNN-layout model over a `[1, 3, h, w]` input (negative: free): masks of a red,
    /// a blue and a green detector; boxes, labels 1 2 3 and `scores` as constants.
    fn mask_rcnn_model(h: i64, w: i64, scores: [f32; 3]) -> Vec<u8> {
        let (cw, cb) = colour_conv("conv", 3);
        let nodes = vec![
            node(
                "Conv",
                &["image", "conv_w", "conv_b"],
                "logits",
                vec![ints("kernel_shape", &[1, 1])],
            ),
            node("Sigmoid", &["logits"], "probs", vec![]),
            node(
                "Transpose",
                &["probs"],
                "masks",
                vec![ints("perm", &[1, 0, 2, 3])],
            ),
            constant(
                "boxes",
                tensor_f32(
                    &[3, 4],
                    &[8., 10., 24., 30., 36., 20., 56., 40., 26., 2., 34., 10.],
                ),
            ),
            constant("labels", tensor_i64(&[3], &[1, 2, 3])),
            constant("scores", tensor_f32(&[3], &scores)),
        ];
        encode(
            nodes,
            vec![cw, cb],
            vec![value("image", DataType::Float, Some(&[1, 3, h, w]))],
            vec![
                value("boxes", DataType::Float, None),
                value("labels", DataType::Int64, None),
                value("scores", DataType::Float, None),
                value("masks", DataType::Float, None),
            ],
        )
    }

    /// A YOLO-seg-layout model over a `[1, 3, 64, 64]` input: prototypes are a red and a blue
    /// detector's logits pooled by 4; `candidates` are the columns of `output0` (cx cy w h,
    /// two class scores, two mask coefficients).
    fn yolo_model(candidates: &[[f32; 8]]) -> Vec<u8> {
        let (cw, cb) = colour_conv("conv", 2);
        let a = candidates.len();
        let mut detections = vec![0f32; 8 * a];
        for (j, c) in candidates.iter().enumerate() {
            for (row, &v) in c.iter().enumerate() {
                detections[row * a + j] = v;
            }
        }
        let nodes = vec![
            constant("output0", tensor_f32(&[1, 8, a as i64], &detections)),
            node(
                "Conv",
                &["images", "conv_w", "conv_b"],
                "logits",
                vec![ints("kernel_shape", &[1, 1])],
            ),
            node(
                "AveragePool",
                &["logits"],
                "output1",
                vec![ints("kernel_shape", &[4, 4]), ints("strides", &[4, 4])],
            ),
        ];
        encode(
            nodes,
            vec![cw, cb],
            vec![value("images", DataType::Float, Some(&[1, 3, 64, 64]))],
            vec![
                value("output0", DataType::Float, Some(&[1, 8, a as i64])),
                value("output1", DataType::Float, Some(&[1, 2, 16, 16])),
            ],
        )
    }

    // ---- images and checks ----

    type Rect = (usize, usize, usize, usize); // u0 v0 u1 v1, exclusive ends

    fn picture(w: usize, h: usize, squares: &[(Rect, [u8; 3])]) -> Vec<u8> {
        let mut data = vec![0u8; 3 * w * h];
        for &((u0, v0, u1, v1), rgb) in squares {
            for v in v0..v1 {
                for u in u0..u1 {
                    data[3 * (v * w + u)..3 * (v * w + u) + 3].copy_from_slice(&rgb);
                }
            }
        }
        data
    }

    const RED: [u8; 3] = [255, 0, 0];
    const BLUE: [u8; 3] = [0, 0, 255];
    const GREEN: [u8; 3] = [0, 255, 0];
    const RED_RECT: Rect = (8, 10, 24, 30);
    const BLUE_RECT: Rect = (36, 20, 56, 40);
    const GREEN_RECT: Rect = (26, 2, 34, 10);

    fn scene() -> Vec<u8> {
        picture(
            64,
            48,
            &[(RED_RECT, RED), (BLUE_RECT, BLUE), (GREEN_RECT, GREEN)],
        )
    }

    fn loose_filter() -> BlobFilter {
        BlobFilter {
            min_area: 10,
            max_area: 100_000,
            top_bound: 0,
            bb_offset: 0,
            border: 0,
        }
    }

    fn iou_with(labels: &LabelImage, id: u8, (u0, v0, u1, v1): Rect) -> f64 {
        let pixels = labels.pixels_of(id);
        let inside = |&(u, v): &(u32, u32)| {
            (u0..u1).contains(&(u as usize)) && (v0..v1).contains(&(v as usize))
        };
        let inter = pixels.iter().filter(|p| inside(p)).count();
        let union = pixels.len() + (u1 - u0) * (v1 - v0) - inter;
        inter as f64 / union as f64
    }

    fn run(segmenter: &mut OnnxSegmenter, w: u32, h: u32, data: &[u8]) -> LabelImage {
        let image = RgbImage::new(w, h, data).unwrap();
        segmenter
            .segment(&SegmentationInput { image, cloud: None })
            .unwrap()
    }

    fn mask_rcnn_options() -> OnnxOptions {
        OnnxOptions {
            filter: loose_filter(),
            ..OnnxOptions::for_layout(OnnxLayout::MaskRcnn)
        }
    }

    // ---- Mask R-CNN ----

    #[test]
    fn mask_rcnn_masks_become_blobs_and_low_scores_are_dropped() {
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
        let labels = run(&mut s, 64, 48, &scene());
        assert_eq!((labels.width(), labels.height()), (64, 48));
        let blobs = labels.blobs();
        assert_eq!(blobs.len(), 2, "the green instance scores 0.3: {blobs:?}");
        // Numbered left to right: red, then blue.
        assert!(iou_with(&labels, 1, RED_RECT) > 0.95);
        assert!(iou_with(&labels, 2, BLUE_RECT) > 0.95);
        assert_eq!(blobs[0].area, 16 * 20);

        let d = s.detect(&RgbImage::new(64, 48, &scene()).unwrap()).unwrap();
        let got: Vec<(u32, u32)> = d.instances.iter().map(|i| (i.region, i.class)).collect();
        assert_eq!(got, [(1, 1), (2, 2)]);
        assert_eq!(d.instances[0].bbox, [8.0, 10.0, 24.0, 30.0]);

        let mut all = OnnxSegmenter::from_bytes(
            &model,
            OnnxOptions {
                score_threshold: 0.2,
                ..mask_rcnn_options()
            },
        )
        .unwrap();
        let labels = run(&mut all, 64, 48, &scene());
        assert_eq!(labels.blobs().len(), 3);
        assert!(
            iou_with(&labels, 2, GREEN_RECT) > 0.95,
            "green sits between red and blue"
        );
    }

    #[test]
    fn mask_rcnn_classes_filter_keeps_only_the_listed_labels() {
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let options = OnnxOptions {
            classes: Some(vec![2]),
            ..mask_rcnn_options()
        };
        let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
        let labels = run(&mut s, 64, 48, &scene());
        assert_eq!(labels.blobs().len(), 1);
        assert!(iou_with(&labels, 1, BLUE_RECT) > 0.95);
    }

    #[test]
    fn higher_scores_win_where_masks_overlap() {
        // Magenta lights both the red and the blue detector.
        let magenta = picture(64, 48, &[((20, 20, 40, 40), [255, 0, 255])]);
        for (scores, winner) in [([0.6, 0.9, 0.1], 2), ([0.9, 0.6, 0.1], 1)] {
            let model = mask_rcnn_model(48, 64, scores);
            let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
            let d = s.detect(&RgbImage::new(64, 48, &magenta).unwrap()).unwrap();
            assert_eq!(d.instances[0].class, winner);
            assert_eq!(d.regions.iter().filter(|&&r| r == 1).count(), 400);
            assert_eq!(d.regions.iter().filter(|&&r| r == 2).count(), 0);
        }
    }

    #[test]
    fn letterboxed_and_stretched_inputs_map_back_to_the_image() {
        // A 32x32 input: the 64x48 image is halved to 32x24 and padded by 4 rows top and
        // bottom; a square on even pixels comes back exactly.
        let model = mask_rcnn_model(32, 32, [0.9, 0.8, 0.3]);
        let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
        let labels = run(&mut s, 64, 48, &scene());
        assert_eq!(labels.blobs().len(), 2);
        assert_eq!(iou_with(&labels, 1, RED_RECT), 1.0);
        assert_eq!(iou_with(&labels, 2, BLUE_RECT), 1.0);
        let d = s.detect(&RgbImage::new(64, 48, &scene()).unwrap()).unwrap();
        // Boxes are constants in input pixels: (8, 10) in the input is (16, 12) in the image.
        assert_eq!(d.instances[0].bbox, [16.0, 12.0, 48.0, 52.0]);

        // Stretched to 32x24 (a model with free size, planned for the options' size).
        let model = mask_rcnn_model(-1, -1, [0.9, 0.8, 0.3]);
        let options = OnnxOptions {
            input_width: 32,
            input_height: 24,
            letterbox: false,
            ..mask_rcnn_options()
        };
        let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
        let labels = run(&mut s, 64, 48, &scene());
        assert_eq!(iou_with(&labels, 1, RED_RECT), 1.0);
        assert_eq!(iou_with(&labels, 2, BLUE_RECT), 1.0);
    }

    #[test]
    fn a_model_of_free_size_runs_at_each_image_size() {
        let model = mask_rcnn_model(-1, -1, [0.9, 0.8, 0.3]);
        let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
        let labels = run(&mut s, 64, 48, &scene());
        assert!(iou_with(&labels, 1, RED_RECT) > 0.95);
        let small = picture(40, 30, &[((4, 6, 20, 26), BLUE)]);
        let labels = run(&mut s, 40, 30, &small);
        assert_eq!((labels.width(), labels.height()), (40, 30));
        assert!(iou_with(&labels, 1, (4, 6, 20, 26)) > 0.95);
    }

    #[test]
    fn channel_order_and_normalisation_are_applied() {
        // Fed as BGR, the red square reads blue and the blue square red.
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let options = OnnxOptions {
            bgr: true,
            ..mask_rcnn_options()
        };
        let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
        let d = s.detect(&RgbImage::new(64, 48, &scene()).unwrap()).unwrap();
        assert_eq!(
            d.regions[20 * 64 + 10],
            2,
            "the red square lit the blue detector"
        );
        assert_eq!(d.regions[30 * 64 + 40], 1);
        // Red at 0.25 instead of 1 leaves the red detector dark (logit -5), the blue one lit.
        for options in [
            OnnxOptions {
                mean: [0.75, 0.0, 0.0],
                ..mask_rcnn_options()
            },
            OnnxOptions {
                std: [4.0, 1.0, 1.0],
                ..mask_rcnn_options()
            },
        ] {
            let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
            let d = s.detect(&RgbImage::new(64, 48, &scene()).unwrap()).unwrap();
            assert_eq!(d.regions[20 * 64 + 10], 0);
            assert_eq!(d.regions[30 * 64 + 40], 2);
        }
    }

    #[test]
    fn outputs_are_found_by_name() {
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let mut decoded = pb::ModelProto::decode(model.as_slice()).unwrap();
        decoded.graph.as_mut().unwrap().output.reverse();
        let reversed = decoded.encode_to_vec();
        assert!(
            OnnxSegmenter::from_bytes(&reversed, mask_rcnn_options())
                .and_then(|mut s| s.detect(&RgbImage::new(64, 48, &scene()).unwrap()))
                .is_err(),
            "masks read as boxes"
        );
        let names = ["boxes", "labels", "scores", "masks"]
            .map(String::from)
            .to_vec();
        let options = OnnxOptions {
            outputs: names,
            ..mask_rcnn_options()
        };
        let mut s = OnnxSegmenter::from_bytes(&reversed, options).unwrap();
        assert_eq!(run(&mut s, 64, 48, &scene()).blobs().len(), 2);
        let options = OnnxOptions {
            outputs: ["boxes", "labels", "scores", "nope"]
                .map(String::from)
                .to_vec(),
            ..mask_rcnn_options()
        };
        assert!(matches!(
            OnnxSegmenter::from_bytes(&model, options),
            Err(SegmentationError::ModelOutput(_))
        ));
    }

    // ---- YOLO-seg ----

    // In the 64x64 input the 64x48 image sits 8 rows down: image (u, v) is input (u, v + 8).
    const A_RECT: Rect = (8, 8, 24, 28); // red, input y 16..36
    const B_RECT: Rect = (44, 32, 60, 44); // red, outside every kept box
    const C_RECT: Rect = (28, 4, 40, 16); // blue

    fn yolo_scene() -> Vec<u8> {
        picture(64, 48, &[(A_RECT, RED), (B_RECT, RED), (C_RECT, BLUE)])
    }

    /// cx cy w h, class 0 and 1 scores, red and blue coefficients.
    fn yolo_candidates() -> Vec<[f32; 8]> {
        vec![
            // A's box, 2 pixels wider than A, class 0, red mask.
            [16.0, 26.0, 20.0, 24.0, 0.9, 0.0, 1.0, 0.0],
            // Its duplicate shifted by a pixel, class 0, the box minus red: suppressed.
            [17.0, 26.0, 20.0, 24.0, 0.85, 0.0, -1.0, 0.0],
            // The blue square's box, class 1, blue mask.
            [34.0, 18.0, 16.0, 16.0, 0.0, 0.8, 0.0, 1.0],
            // Around B, too low a score.
            [52.0, 46.0, 20.0, 16.0, 0.3, 0.0, 1.0, 0.0],
            // A's box again as class 1, the box minus red: kept unless NMS is agnostic.
            [16.0, 26.0, 20.0, 24.0, 0.0, 0.6, -1.0, 0.0],
        ]
    }

    fn yolo_options() -> OnnxOptions {
        OnnxOptions {
            filter: loose_filter(),
            ..OnnxOptions::default()
        }
    }

    #[test]
    fn yolo_masks_are_cropped_to_their_boxes_and_duplicates_suppressed() {
        let model = yolo_model(&yolo_candidates());
        let options = OnnxOptions {
            agnostic_nms: true,
            ..yolo_options()
        };
        let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
        let image = yolo_scene();
        let d = s.detect(&RgbImage::new(64, 48, &image).unwrap()).unwrap();
        let got: Vec<(u32, f32)> = d.instances.iter().map(|i| (i.class, i.score)).collect();
        assert_eq!(got, [(0, 0.9), (1, 0.8)]);
        assert_eq!(
            d.instances[0].bbox,
            [6.0, 6.0, 26.0, 30.0],
            "input y 14..38 is image 6..30"
        );
        let labels = run(&mut s, 64, 48, &image);
        assert_eq!(labels.blobs().len(), 2, "{:?}", labels.blobs());
        // Upsampled 4 times bilinearly, a square keeps all but its 4 corner pixels.
        assert_eq!(labels.pixels_of(1).len(), 16 * 20 - 4);
        assert_eq!(labels.pixels_of(2).len(), 12 * 12 - 4);
        assert!(iou_with(&labels, 1, A_RECT) > 0.95);
        assert!(iou_with(&labels, 2, C_RECT) > 0.95);
        let (u0, v0, u1, v1) = B_RECT;
        for v in v0..v1 {
            for u in u0..u1 {
                assert_eq!(
                    labels.get(u as u32, v as u32),
                    Some(0),
                    "B lies outside every box"
                );
            }
        }
    }

    #[test]
    fn yolo_nms_is_per_class_by_default_and_scores_and_classes_filter() {
        let model = yolo_model(&yolo_candidates());
        let image = yolo_scene();
        let detect = |options: OnnxOptions| {
            let mut s = OnnxSegmenter::from_bytes(&model, options).unwrap();
            s.detect(&RgbImage::new(64, 48, &image).unwrap()).unwrap()
        };
        let d = detect(yolo_options());
        let got: Vec<(u32, f32)> = d.instances.iter().map(|i| (i.class, i.score)).collect();
        assert_eq!(got, [(0, 0.9), (1, 0.8), (1, 0.6)]);
        // The class-1 copy of A's box owns the box minus A (whose corners it takes too).
        let count = |r: u32| d.regions.iter().filter(|&&x| x == r).count();
        assert_eq!(count(3), 20 * 24 - count(1));
        assert_eq!(count(1), 16 * 20 - 4);

        let d = detect(OnnxOptions {
            score_threshold: 0.2,
            ..yolo_options()
        });
        assert_eq!(d.instances.len(), 4);
        let b = d.instances.iter().find(|i| i.score == 0.3).unwrap();
        let (u0, v0, u1, v1) = B_RECT;
        let owned = d.regions.iter().filter(|&&r| r == b.region).count();
        assert_eq!(
            owned,
            (u1 - u0) * (v1 - v0) - 4,
            "B, but for its corners, is in this box"
        );

        let d = detect(OnnxOptions {
            classes: Some(vec![1]),
            ..yolo_options()
        });
        let got: Vec<f32> = d.instances.iter().map(|i| i.score).collect();
        assert_eq!(got, [0.8, 0.6]);

        let d = detect(OnnxOptions {
            iou_threshold: 0.95,
            ..yolo_options()
        });
        assert_eq!(d.instances.len(), 4, "an IoU of 0.9 no longer suppresses");

        let d = detect(OnnxOptions {
            max_instances: 1,
            ..yolo_options()
        });
        assert_eq!(d.instances.len(), 1);
    }

    // ---- errors ----

    #[test]
    fn garbage_bytes_are_an_error() {
        for bytes in [&b"not an onnx model at all"[..], &[0xff; 64][..], &[]] {
            let e = OnnxSegmenter::from_bytes(bytes, OnnxOptions::default()).unwrap_err();
            assert!(matches!(e, SegmentationError::Model(_)), "{e}");
        }
        let model = yolo_model(&yolo_candidates());
        for cut in [1, model.len() / 3, model.len() / 2, model.len() - 1] {
            assert!(OnnxSegmenter::from_bytes(&model[..cut], OnnxOptions::default()).is_err());
        }
    }

    #[test]
    fn outputs_that_do_not_fit_the_layout_are_errors() {
        let image = yolo_scene();
        // YOLO-seg reading a Mask R-CNN model: boxes as detections, labels as prototypes.
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let mut s = OnnxSegmenter::from_bytes(&model, yolo_options()).unwrap();
        let e = s
            .detect(&RgbImage::new(64, 48, &image).unwrap())
            .unwrap_err();
        assert!(matches!(e, SegmentationError::ModelOutput(_)), "{e}");
        // Mask R-CNN reading a YOLO model: two outputs for four.
        let model = yolo_model(&yolo_candidates());
        let e = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap_err();
        assert!(matches!(e, SegmentationError::ModelOutput(_)), "{e}");
        // Detections of 6 rows: 4 box rows and 2 mask coefficients leave no class row.
        let mut decoded = pb::ModelProto::decode(model.as_slice()).unwrap();
        let graph = decoded.graph.as_mut().unwrap();
        graph.node[0] = constant(
            "output0",
            tensor_f32(&[1, 6, 1], &[16., 26., 20., 24., 1., 0.]),
        );
        graph.output[0] = value("output0", DataType::Float, None);
        let mut s = OnnxSegmenter::from_bytes(&decoded.encode_to_vec(), yolo_options()).unwrap();
        let e = s
            .detect(&RgbImage::new(64, 48, &image).unwrap())
            .unwrap_err();
        assert!(e.to_string().contains("no class"), "{e}");
    }

    #[test]
    fn nan_outputs_are_errors() {
        let model = mask_rcnn_model(48, 64, [0.9, f32::NAN, 0.3]);
        let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
        let e = s
            .detect(&RgbImage::new(64, 48, &scene()).unwrap())
            .unwrap_err();
        assert!(matches!(e, SegmentationError::ModelOutput(_)), "{e}");
        assert!(e.to_string().contains("NaN"), "{e}");

        let mut candidates = yolo_candidates();
        candidates[2][6] = f32::INFINITY;
        let mut s = OnnxSegmenter::from_bytes(&yolo_model(&candidates), yolo_options()).unwrap();
        let e = s
            .detect(&RgbImage::new(64, 48, &yolo_scene()).unwrap())
            .unwrap_err();
        assert!(matches!(e, SegmentationError::ModelOutput(_)), "{e}");
    }

    #[test]
    fn model_inputs_and_sizes_are_checked() {
        let model = mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]);
        let options = OnnxOptions {
            input_width: 32,
            input_height: 32,
            ..mask_rcnn_options()
        };
        let e = OnnxSegmenter::from_bytes(&model, options).unwrap_err();
        assert!(e.to_string().contains("declares 64x48"), "{e}");
        let mut s = OnnxSegmenter::from_bytes(&model, mask_rcnn_options()).unwrap();
        let e = s.detect(&RgbImage::new(0, 0, &[]).unwrap()).unwrap_err();
        assert!(matches!(e, SegmentationError::Input(_)));
        // A rank-2 input.
        let bytes = encode(
            vec![
                node("Sigmoid", &["x"], "y", vec![]),
                node("Relu", &["x"], "z", vec![]),
            ],
            vec![],
            vec![value("x", DataType::Float, Some(&[3, 4]))],
            vec![
                value("y", DataType::Float, None),
                value("z", DataType::Float, None),
            ],
        );
        let e = OnnxSegmenter::from_bytes(&bytes, yolo_options()).unwrap_err();
        assert!(e.to_string().contains("rank 2"), "{e}");
    }

    #[test]
    fn options_are_validated_and_read_from_ron() {
        let bad = [
            OnnxOptions {
                input_width: 10,
                ..OnnxOptions::default()
            },
            OnnxOptions {
                std: [1.0, 0.0, 1.0],
                ..OnnxOptions::default()
            },
            OnnxOptions {
                mean: [f32::NAN; 3],
                ..OnnxOptions::default()
            },
            OnnxOptions {
                score_threshold: 1.5,
                ..OnnxOptions::default()
            },
            OnnxOptions {
                iou_threshold: f32::NAN,
                ..OnnxOptions::default()
            },
            OnnxOptions {
                max_instances: 0,
                ..OnnxOptions::default()
            },
            OnnxOptions {
                outputs: vec!["a".into()],
                ..OnnxOptions::default()
            },
            OnnxOptions {
                filter: BlobFilter {
                    min_area: 10,
                    max_area: 1,
                    ..BlobFilter::default()
                },
                ..OnnxOptions::default()
            },
        ];
        for options in bad {
            assert!(
                matches!(options.validate(), Err(SegmentationError::Setting(_))),
                "{options:?}"
            );
            let model = yolo_model(&yolo_candidates());
            assert!(OnnxSegmenter::from_bytes(&model, options).is_err());
        }
        OnnxOptions::default().validate().unwrap();

        let o: OnnxOptions = ron::from_str(
            "(layout: MaskRcnn, input_width: 320, input_height: 240, classes: Some([1, 44]), \
             filter: (min_area: 50))",
        )
        .unwrap();
        assert_eq!(o.layout, OnnxLayout::MaskRcnn);
        assert_eq!(o.classes, Some(vec![1, 44]));
        assert_eq!((o.filter.min_area, o.filter.max_area), (50, 6000));
        assert_eq!(o.score_threshold, 0.5);
        assert!(ron::from_str::<OnnxOptions>("(layuot: YoloSeg)").is_err());
        assert!(ron::from_str::<OnnxOptions>("(layout: Yolo)").is_err());
    }

    #[test]
    fn nms_helpers() {
        assert_eq!(iou(&[0., 0., 2., 2.], &[1., 0., 3., 2.]), 2.0 / 6.0);
        assert_eq!(iou(&[0., 0., 0., 0.], &[0., 0., 0., 0.]), 0.0);
        assert_eq!(leading_rank(&[1, 1, 5, 4], 2), Some(&[5, 4][..]));
        assert_eq!(leading_rank(&[2, 5, 4], 2), None);
    }

    #[test]
    fn an_output_naming_a_missing_tensor_is_an_error_not_a_panic() {
        // tract 0.23 indexes a map with the missing name and panics; it becomes an error.
        let bytes = encode(
            vec![node("Sigmoid", &["x"], "y", vec![])],
            vec![],
            vec![value("x", DataType::Float, Some(&[1, 3, 8, 8]))],
            vec![value("nowhere", DataType::Float, None)],
        );
        let e = OnnxSegmenter::from_bytes(&bytes, yolo_options()).unwrap_err();
        assert!(e.to_string().contains("tract panicked"), "{e}");
    }

    #[test]
    fn mutated_models_give_results_or_errors_never_panics() {
        let models = [
            yolo_model(&yolo_candidates()),
            mask_rcnn_model(48, 64, [0.9, 0.8, 0.3]),
            mask_rcnn_model(-1, -1, [0.9, 0.8, 0.3]),
        ];
        let image = yolo_scene();
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for round in 0..600 {
            let mut bytes = models[round % 3].clone();
            for _ in 0..1 + next() % 3 {
                let at = next() as usize % bytes.len();
                bytes[at] = next() as u8;
            }
            let layout = [OnnxLayout::YoloSeg, OnnxLayout::MaskRcnn][usize::from(round % 3 != 0)];
            let options = OnnxOptions {
                filter: loose_filter(),
                ..OnnxOptions::for_layout(layout)
            };
            let outcome = std::panic::catch_unwind(|| {
                OnnxSegmenter::from_bytes(&bytes, options)
                    .and_then(|mut s| s.detect(&RgbImage::new(64, 48, &image).unwrap()))
                    .map(|d| d.regions.len())
            });
            match outcome {
                Ok(Ok(n)) => assert_eq!(n, 64 * 48),
                Ok(Err(_)) => {}
                Err(_) => panic!("round {round} panicked"),
            }
        }
    }
}
