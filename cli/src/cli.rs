//! The command line of `iolite`.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// iolite: the iCub IOL grasping pipeline as zero-copy shared-memory modules.
#[derive(Debug, Parser)]
#[command(name = "iolite", version, about, long_about = None)]
pub struct Cli {
    /// Join an isolated set of ports (default: $IOLITE_DOMAIN, else the shared default one).
    #[arg(long, global = true, env = "IOLITE_DOMAIN")]
    pub domain: Option<String>,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The verbs.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The IOL demo on a recording, with no robot (default: the `isolated` scene, rendered
    /// deterministically into OUT/recording).
    Demo(DemoArgs),
    /// Inspect and talk to ports, as the `yarp` companion does.
    #[command(subcommand)]
    Port(PortCommand),
    /// Start the modules an application file lists, watch them, stop them on Ctrl-C.
    Run(RunArgs),
    /// Inverse kinematics of an iCub arm: one pose, or a batch (one JSON object per line).
    Ik(IkArgs),
    /// Disparity of a rectified stereo pair (PFM, float32, invalid +inf), with sfm's matcher.
    Disparity(DisparityArgs),
    /// Bad-pixel rates and throughput of sfm's matcher on a Middlebury 2003 style dataset.
    EvalStereo(EvalStereoArgs),
    /// Score a segmentation method on `iolite sim` recordings with ground-truth labels:
    /// mean IoU, missed and merged objects, time per frame.
    EvalSeg(EvalSegArgs),
    /// Render a synthetic iCub recording (yarpdataplayer folder) with ground truth.
    Sim(SimArgs),
    /// Fit find-superquadric's table-constrained superquadric to a cloud file.
    FitSuperquadric(FitSuperquadricArgs),
    /// One stereo frame of a recording through sfm, segmentation, find-superquadric and
    /// cardinal-points-grasp in this process: the ranked grasp of every object, with a picture.
    PlanGrasp(PlanGraspArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// GRASPA reachability (S0 per board region): the arm's IK on a GRASPA pose set placed
    /// in front of iCub, optionally beside the real robot's reached poses, and a PNG top view.
    #[command(long_about = REACHABILITY_ABOUT)]
    Reachability(ReachabilityArgs),
    /// The GRASPA 1.0 benchmark: score a robot's results, or run it virtually on iolite.
    #[command(subcommand)]
    Graspa(GraspaCommand),
    /// A recording, or a demo's output folder, as one MCAP file (Foxglove's protobuf
    /// schemas: images, joint states, clouds, superquadrics, grasp frames) for Foxglove and
    /// Rerun.
    ExportMcap(ExportMcapArgs),
}

/// `iolite graspa ...`
#[derive(Debug, Subcommand)]
pub enum GraspaCommand {
    /// Score a robot's GRASPA results (GRASPA-test folder layout): S0 and S1 per region,
    /// S0-S6 and S_k per object, S_L per layout, as a Markdown table (thesis table 4.4's
    /// form), optionally CSV and a JSON line.
    Score(GraspaScoreArgs),
    /// The virtual GRASPA run: render a layout, plan grasps with iolite's pipeline, score
    /// S0 (IK on the pose sets), S2 (object size against the hand) and S3 (computed).
    Virtual(GraspaVirtualArgs),
}

/// `iolite graspa virtual`
#[derive(Debug, Args)]
pub struct GraspaVirtualArgs {
    /// The GRASPA layout: 0, 1 or 2.
    #[arg(long)]
    pub layout: u32,
    /// Render the whole layout at once (clutter) instead of one object at a time.
    #[arg(long)]
    pub clutter: bool,
    /// A new folder for the recordings, the table and the picture.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// T: grasps planned per object.
    #[arg(long, default_value_t = 5)]
    pub grasps: usize,
    /// The segmentation of the cardinal-points planner.
    #[arg(long, value_enum, default_value = "mask")]
    pub labels: PlanGraspLabels,
    /// Another planner: a program answering GRASPA planner requests in JSON lines on its
    /// standard output (see iolite-graspa's planner module); its arguments follow `--`.
    #[arg(long, value_name = "PROGRAM")]
    pub planner_command: Option<String>,
    /// Arguments of --planner-command.
    #[arg(last = true)]
    pub planner_args: Vec<String>,
    /// The hand closed on the object for S3: `icub`, `parallel-jaw` or a hand RON file.
    #[arg(long, default_value = "icub")]
    pub hand: String,
    /// Perturbed poses per grasp for S3 (GRASPA: 10).
    #[arg(long, default_value_t = 10)]
    pub perturbations: usize,
    /// The contact model of S3: `point` (point contact with friction, Simox's and so
    /// GRASPA's own) or `soft` (soft finger: friction cone and torsional friction).
    #[arg(long, value_enum, default_value = "point")]
    pub contact: ContactKind,
    /// iCub's kinematics version (v1, v2, v2.5, v2.6, v2.7, v3).
    #[arg(long, default_value = "v2")]
    pub robot_version: String,
    /// Print one JSON line last.
    #[arg(long)]
    pub json: bool,
}

/// The contact model of computed grasp quality.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ContactKind {
    /// Soft finger: the friction cone plus torsional friction about the normal.
    Soft,
    /// Point contact with friction (Simox's, GRASPA's reference tool).
    Point,
}

/// `iolite export-mcap`
#[derive(Debug, Args)]
pub struct ExportMcapArgs {
    /// A recording (yarpdataplayer folder) or the output folder of `iolite demo`.
    pub dir: PathBuf,
    /// The MCAP file to write (it must not exist).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// `iolite graspa score`
#[derive(Debug, Args)]
pub struct GraspaScoreArgs {
    /// The results folder: reaching_test/, camera_calibration/, grasps_data/layout_N/ (e.g.
    /// GRASPA-test's experiment_data/right_arm).
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// Reached-pose thresholds of the reachability test: position (m) and orientation
    /// (sin of the angle, or radians with --ori-metric angle).
    #[arg(long, num_args = 2, value_names = ["POS", "ORI"], default_values_t = [0.02, 0.5])]
    pub reach_tol: Vec<f64>,
    /// Reached-pose thresholds of the camera-calibration test.
    #[arg(long, num_args = 2, value_names = ["POS", "ORI"], default_values_t = [0.045, 0.8])]
    pub calib_tol: Vec<f64>,
    /// Orientation error: `sin` (GRASPA's sin of the rotation angle) or `angle` (radians).
    #[arg(long, default_value = "sin")]
    pub ori_metric: String,
    /// The S0 and S1 an object's region needs for the object to count in S_L.
    #[arg(long, default_value_t = 0.5)]
    pub region_threshold: f64,
    /// `at-least` (S0, S1 >= threshold: GRASPA's script and thesis table 4.4) or `above`
    /// (> threshold: the thesis' protocol text). S_L by the other rule is printed beside.
    #[arg(long, default_value = "at-least")]
    pub count_rule: String,
    /// The experiment was run in clutter: S6 (obstacle avoidance) enters S_k.
    #[arg(long)]
    pub clutter: bool,
    /// Compare with thesis table 4.4 (the real iCub's published scores), cell by cell.
    #[arg(long)]
    pub thesis: bool,
    /// Also write the table as CSV to FILE (never overwritten without --force).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Overwrite the CSV file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON line last: layouts, objects and their scores.
    #[arg(long)]
    pub json: bool,
    /// Reject a malformed XML file instead of keeping the objects that parse on their own
    /// (GRASPA's own reached_poses3.xml is truncated).
    #[arg(long)]
    pub strict: bool,
}

/// The long help of `iolite reachability`.
const REACHABILITY_ABOUT: &str = "\
GRASPA reachability (S0 per board region) of an iCub arm.

Each GRASPA pose set (millimetres, board frame) is placed on the board, the board in iCub's
root frame (x backward, y right, z up, metres); the arm's IK (iolite-robots, all 10 joints)
then gives the closest hand pose, scored with GRASPA's rule: reached when the position error
is <= --pos-threshold and the orientation error sin(angle(R_d R_r^T)) is <= --ori-threshold.
Only the 16 poses Reachable_frame00..33 count; S0 of a region = reached / poses in it, pooled
over the sets given. --reached scores the real robot's reached poses (same format) against
the same sets, printed beside the prediction.

Default board pose: x -0.15 y 0.25 z -0.15 m, yaw 90 deg: board x along root +y (robot's
right), board y along root -x (away from the robot), the board on the table 0.15 m below the
root, its centre 0.33 m in front of the robot on its mid-plane. It is the round placement
for which all of the real iCub's reached poses (GRASPA reached_poses1..3.xml) are reachable
by iolite's right-arm model, and the one for which the set poses are iCub's own hand-frame
conventions (set 2: palm down, fingers forward).

Differences from GRASPA's script: the orientation error uses the matrix product R_d R_r^T
(the script multiplies the matrices element-wise); the script's value is printed beside the
real data for comparison. sin(angle) folds above 90 deg (GRASPA's definition, the default);
--ori-metric angle uses the angle itself.";

/// `iolite demo`
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The folder the demo writes into (it must not exist); default `iolite-demo`, or
    /// `iolite-demo-2`, ... when that exists.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Play this yarpdataplayer recording instead of rendering one.
    #[arg(long, conflicts_with = "scene")]
    pub recording: Option<PathBuf>,
    /// The shipped scene (or scene file) to render when no --recording is given.
    #[arg(long, default_value = crate::command::demo::DEFAULT_SCENE)]
    pub scene: String,
    /// The segmentation module the application runs.
    #[arg(long, value_enum, default_value = "mask")]
    pub segmentation: SegmentationMethod,
    /// The objects to teach, `name u v` per line (a pixel of each in the first left image);
    /// default: `objects.txt` beside the recording (`iolite sim` writes it), and without one
    /// the first frame's blobs are named object1, object2, ...
    #[arg(long)]
    pub names: Option<PathBuf>,
    /// End with one JSON line: `objects`, a list of `{name, ok, hand, pose, ik_pos_err,
    /// total_ms, ...}`, and `frames`, the stereo frames that reached sfm.
    #[arg(long)]
    pub json: bool,
    /// The recording's left camera: a recorded port or a part name (default: found by the
    /// parts' names, ports and content, and said).
    #[arg(long, value_name = "PORT|PART")]
    pub left: Option<String>,
    /// The right camera, as --left.
    #[arg(long, value_name = "PORT|PART")]
    pub right: Option<String>,
    /// The head encoders (6 numbers a message), as --left.
    #[arg(long, value_name = "PORT|PART")]
    pub head: Option<String>,
    /// The torso encoders (3 numbers a message), as --left.
    #[arg(long, value_name = "PORT|PART")]
    pub torso: Option<String>,
    /// Which time column drives replay when data.log has two (yarpdatadumper's --txTime
    /// --rxTime): 1, the sender's stamp, or 2, the time of reception (yarpdataplayer's
    /// --withExtraTimeCol).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub time_column: u8,
}

/// Settings of sfm's stereo matcher shared by the stereo commands.
#[derive(Debug, Args)]
pub struct MatcherArgs {
    /// Disparities searched: 0..N.
    #[arg(long, default_value_t = 64)]
    pub max_disp: usize,
    /// Fill invalid pixels from the background side of each row (off: invalid stays +inf).
    #[arg(long)]
    pub fill: bool,
}

/// `iolite disparity`
#[derive(Debug, Args)]
pub struct DisparityArgs {
    /// The rectified left image (PNG, PPM, ...; colour is turned to grey).
    #[arg(long)]
    pub left: PathBuf,
    /// The rectified right image.
    #[arg(long)]
    pub right: PathBuf,
    /// Matcher settings.
    #[command(flatten)]
    pub matcher: MatcherArgs,
    /// The disparity of the left image to write (PFM; it must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a false-colour PNG view (0 blue to max-disp red, invalid black).
    #[arg(long)]
    pub png: Option<PathBuf>,
}

/// `iolite eval-stereo`
#[derive(Debug, Args)]
pub struct EvalStereoArgs {
    /// A folder of Middlebury pairs, one sub-folder each, e.g. ../shared/data/stereo/middlebury:
    /// 2003 (im2.png, im6.png, disp2.png = disparity x 4), 2005/2006 (view1.png, view5.png,
    /// disp1.png = disparity x 3 for third-size images under 560 px wide, x 2 for half-size
    /// ones) or 2014 (im0.png, im1.png, disp0.pfm, inf unknown); 0 is unknown.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Disparities searched: 0..N for every pair (default: per pair, 64 for 2003 and 2014,
    /// 96 for third-size 2005, 128 for half-size 2005/2006).
    #[arg(long)]
    pub max_disp: Option<usize>,
    /// Score only the variant that fills invalid pixels (default: both the plain and the
    /// filled variant).
    #[arg(long)]
    pub fill: bool,
    /// Timed runs per pair (the median is printed).
    #[arg(long, default_value_t = 7)]
    pub repeat: usize,
    /// Write every disparity as PFM and PNG into this folder.
    #[arg(long)]
    pub save_dir: Option<PathBuf>,
}

/// The segmentation methods `iolite eval-seg` scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SegmentationMethod {
    /// `lbp-extract`: LBP texture and a graph-based segmentation of the left image.
    Lbp,
    /// `mask-segmentation`'s geometric source: table plane and 3D clusters of the sfm cloud.
    Mask,
}

impl SegmentationMethod {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Lbp => "lbp",
            Self::Mask => "mask",
        }
    }
}

/// `iolite eval-seg`
#[derive(Debug, Args)]
pub struct EvalSegArgs {
    /// A recording made by `iolite sim` (with ground_truth/), or a folder of them.
    #[arg(long)]
    pub dataset: PathBuf,
    /// The method.
    #[arg(long, value_enum, default_value = "mask")]
    pub segmentation: SegmentationMethod,
    /// The method's settings (RON): lbp-extract's or the geometric source's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Score at most this many frames of each recording.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Write `<scene>-<method>.png` (the labels of the first frame over its left image) here.
    #[arg(long)]
    pub save_dir: Option<PathBuf>,
}

/// `iolite sim`
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The scene: a RON file, or the name of a shipped scene (`isolated`, `clutter`).
    #[arg(long, conflicts_with = "graspa_layout")]
    pub scene: Option<PathBuf>,
    /// Build the scene from GRASPA layout 0, 1 or 2 instead (board in front of the robot at
    /// the default pose of `iolite reachability`).
    #[arg(long)]
    pub graspa_layout: Option<u32>,
    /// The recording folder to create (it must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of frames (overrides the scene's).
    #[arg(long)]
    pub frames: Option<u32>,
}

/// `iolite ik`
#[derive(Debug, Args)]
pub struct IkArgs {
    /// The arm: right or left.
    #[arg(long, default_value = "right")]
    pub arm: String,
    /// Kinematics version (v1, v1.7, v2, v2.7, v3).
    #[arg(long, default_value = "v2")]
    pub version: String,
    /// The robot's own URDF instead of iKin's DH tables: a file, or a robot name
    /// (`iCubGenova04`) looked up in icub-models folders ($IOLITE_ROBOT_MODELS,
    /// $YARP_DATA_DIRS/robots, then share/iCub/robots under $VIRTUAL_ENV, $CONDA_PREFIX,
    /// ./.venv, ~/.local, /usr/local, /usr: where `pip install icub-models` puts them). Its
    /// joint limits are used.
    #[arg(long, value_name = "FILE|ROBOT")]
    pub urdf: Option<String>,
    /// Position only: the orientation of the target is ignored.
    #[arg(long)]
    pub xyz: bool,
    /// The target: x y z ax ay az theta (root frame, metres, axis-angle in radians).
    #[arg(long, num_args = 7, allow_negative_numbers = true, value_names = ["X", "Y", "Z", "AX", "AY", "AZ", "THETA"])]
    pub pose: Option<Vec<f64>>,
    /// Read one target per line from FILE (`-` for standard input) and write one JSON object
    /// per line, in input order: {"ok", "q_deg", "pos_err", "ori_err"}.
    #[arg(long, value_name = "FILE", conflicts_with = "pose")]
    pub batch: Option<String>,
    /// DOF mask, 10 values in chain order (torso pitch, roll, yaw, then the arm), 1 free and
    /// 0 locked at 0, e.g. "0,0,0,1,1,1,1,1,1,1". Default: all free.
    #[arg(long)]
    pub dof: Option<String>,
}

/// `iolite reachability`
#[derive(Debug, Args)]
pub struct ReachabilityArgs {
    /// The arm: right or left.
    #[arg(long, default_value = "right")]
    pub arm: String,
    /// Kinematics version (v1, v1.7, v2, v2.7, v3).
    #[arg(long, default_value = "v2")]
    pub version: String,
    /// The robot's own URDF instead of iKin's DH tables: a file, or a robot name
    /// (`iCubGenova04`) looked up in icub-models folders ($IOLITE_ROBOT_MODELS,
    /// $YARP_DATA_DIRS/robots, then share/iCub/robots under $VIRTUAL_ENV, $CONDA_PREFIX,
    /// ./.venv, ~/.local, /usr/local, /usr: where `pip install icub-models` puts them). Its
    /// joint limits are used.
    #[arg(long, value_name = "FILE|ROBOT")]
    pub urdf: Option<String>,
    /// A GRASPA reachability pose set (XML, millimetres, board frame); repeat the option to
    /// pool several sets, e.g. reachability_set_poses_{1,2,3}.xml.
    #[arg(long, value_name = "FILE", required = true)]
    pub poses: Vec<PathBuf>,
    /// The real robot's reached poses for the sets (same format, board frame), one per
    /// --poses in the same order: scored with the same rule and printed beside the IK.
    #[arg(long, value_name = "FILE")]
    pub reached: Vec<PathBuf>,
    /// A GRASPA layout (XML): print the S0 of the region each of its objects is in; repeat
    /// for several layouts.
    #[arg(long, value_name = "FILE")]
    pub layout: Vec<PathBuf>,
    /// The board in the root frame, "x y z yaw" (metres, degrees about root z); default
    /// "-0.15 0.25 -0.15 90" (see the long help).
    #[arg(long, value_name = "\"X Y Z YAW\"", allow_hyphen_values = true)]
    pub board: Option<String>,
    /// Position threshold of a reached pose, metres (GRASPA: 0.02).
    #[arg(long, default_value_t = 0.02)]
    pub pos_threshold: f64,
    /// Orientation threshold of a reached pose, in the unit of --ori-metric (GRASPA: 0.5).
    #[arg(long, default_value_t = 0.5)]
    pub ori_threshold: f64,
    /// Orientation error: `sin` (GRASPA's sin of the rotation angle, folds above 90 deg) or
    /// `angle` (the rotation angle in radians).
    #[arg(long, default_value = "sin")]
    pub ori_metric: String,
    /// Where to write the PNG top view of reached and missed poses.
    #[arg(long, value_name = "FILE", default_value = "reachability.png")]
    pub png: PathBuf,
    /// Do not write the PNG.
    #[arg(long, conflicts_with = "png")]
    pub no_png: bool,
    /// Overwrite the PNG if it exists.
    #[arg(long)]
    pub force: bool,
    /// Accept a malformed XML file by keeping each `<ManipulationObject>` that parses on its
    /// own (GRASPA's reached_poses3.xml is truncated); the skipped ones are reported.
    #[arg(long)]
    pub lenient: bool,
    /// Print every pose: region, position and orientation errors, reached or not.
    #[arg(long)]
    pub details: bool,
}

/// `iolite port ...`
#[derive(Debug, Subcommand)]
pub enum PortCommand {
    /// List the open ports with their message kind (`yarp name list`).
    List,
    /// Print every message arriving on a port (`yarp read`).
    Read {
        /// The port.
        name: String,
        /// Print the envelope (sequence number and stamp) before each message.
        #[arg(long)]
        envelope: bool,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
    },
    /// Send each line typed on standard input as a Bottle (`yarp write`); a port that does
    /// not exist yet is created as a Bottle port. Joint-state ports take lines of numbers.
    Write {
        /// The port.
        name: String,
    },
    /// Send commands to an RPC port and print the replies (`yarp rpc`): interactive without
    /// a command, one-shot with it.
    Rpc {
        /// The RPC port.
        name: String,
        /// A command to send once (words of one Bottle), e.g. `getStatus` or
        /// `Root -0.3 0.1 0.0` (negative numbers need no `--`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        command: Vec<String>,
        /// Seconds to wait for each reply.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
    /// Measure the message rate of a port (`yarp` / `iox2 service hz`).
    Hz {
        /// The port.
        name: String,
        /// Seconds to measure.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
    },
}

/// `iolite run APP.ron`
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The application file (RON).
    pub app: PathBuf,
    /// Seconds to wait for the modules' ports to appear.
    #[arg(long, default_value_t = 20.0)]
    pub startup_timeout: f64,
    /// Stop after this many seconds (0 = until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    pub duration: f64,
}

/// `iolite bench ...`
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Latency and throughput of stereo frames between two processes: iolite ports, raw
    /// iceoryx2 and a TCP loopback copy, event-driven and polling.
    Ports(BenchPortsArgs),
    /// IK solve rate and time on random reachable targets, iolite vs the k crate.
    Ik(BenchIkArgs),
    /// Superquadric fit time and residual on partial clouds (iolite's cost and the thesis'),
    /// and grasp planning time for both arms (parallel and one-by-one IK).
    Superquadric(BenchSuperquadricArgs),
    /// Latency from a stereo frame's capture to the ranked grasp of one object, per stage,
    /// through the demo's modules.
    Grasp(BenchGraspArgs),
    /// Image latency through yarp-bridge (a YARP port republished as an iolite port) against
    /// YARP to YARP, with a real YARP install and its own name server.
    Yarp(BenchYarpArgs),
    /// GRASPA: scoring a whole experiment folder, and computed grasp quality S3 with
    /// perturbations per grasp, for both hand models and contact models.
    Graspa(BenchGraspaArgs),
    /// Stereo frames between two hosts' domains through two zenoh-bridge processes on
    /// loopback, raw, PNG and JPEG, against a plain TCP copy of the same bytes.
    Bridge(BenchBridgeArgs),
}

/// `iolite bench bridge`
#[derive(Debug, Args)]
pub struct BenchBridgeArgs {
    /// Frames per case in the latency phase (the first 10 are not measured).
    #[arg(long, default_value_t = 150)]
    pub frames: usize,
    /// Send rate of the latency phase, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Seconds of frames written back to back, per case, for the throughput.
    #[arg(long, default_value_t = 1.5)]
    pub flood: f64,
    /// A zenoh setting for both bridges, PATH=JSON5 (repeatable), as their `zenoh_config`:
    /// `--zenoh-config transport/unicast/lowlatency=true`.
    #[arg(long = "zenoh-config", value_name = "PATH=JSON5")]
    pub zenoh_config: Vec<String>,
    /// Print only the JSON summary line.
    #[arg(long)]
    pub json: bool,
}

/// `iolite bench graspa`
#[derive(Debug, Args)]
pub struct BenchGraspaArgs {
    /// The experiment folder scored (default: iCub's, in the shared data beside the
    /// checkout).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Times the folder is read and scored.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// Perturbed poses per grasp (GRASPA: 10).
    #[arg(long, default_value_t = 10)]
    pub perturbations: usize,
}

/// `iolite bench grasp`
#[derive(Debug, Args)]
pub struct BenchGraspArgs {
    /// Grasps timed (the objects in turn, each on another frame).
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// A recording with `objects.txt` beside it (default: the `isolated` scene, rendered).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// The segmentation module.
    #[arg(long, value_enum, default_value = "mask")]
    pub segmentation: SegmentationMethod,
}

/// `iolite bench yarp`
#[derive(Debug, Args)]
pub struct BenchYarpArgs {
    /// A YARP install prefix (with bin/, lib/ and include/) or a YARP tarball (.tar.gz)
    /// holding one (default: ../shared/tools/yarp/yarp-3.12.3-fake-robot.tar.gz).
    #[arg(long)]
    pub yarp: Option<PathBuf>,
    /// The YARP release of that install (3 or 4), for the bridge's Bottle tags.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(3..=4))]
    pub yarp_version: u8,
    /// Image size, WIDTHxHEIGHT (RGB).
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// Images sent per run (the first 10 are not measured).
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Send rate, images per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Print only the JSON summary line.
    #[arg(long)]
    pub json: bool,
}

/// `iolite bench superquadric`
#[derive(Debug, Args)]
pub struct BenchSuperquadricArgs {
    /// Random partial clouds per size (300 and 1000 points).
    #[arg(long, default_value_t = 200)]
    pub clouds: usize,
    /// Random objects whose grasps are planned.
    #[arg(long, default_value_t = 50)]
    pub objects: usize,
    /// Seed of the shapes, poses and noise.
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
}

/// `iolite fit-superquadric`
#[derive(Debug, Args)]
pub struct FitSuperquadricArgs {
    /// The cloud: `x y z`, `x y z r g b` or `x y z r g b a` lines (root frame, metres), or a
    /// PLY file (as `iolite plan-grasp` writes).
    #[arg(long)]
    pub cloud: PathBuf,
    /// The table height (root z, metres): points at or below it are dropped and the
    /// superquadric's bottom kept above it; estimated from the cloud when absent.
    #[arg(long, allow_hyphen_values = true)]
    pub table: Option<f64>,
    /// Pre-processing and fit settings (RON, `iolite_find_superquadric::FindSettings`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Fit the 6D-pose superquadric (11 parameters, for objects that are not upright)
    /// instead of the upright, table-constrained one.
    #[arg(long)]
    pub posed: bool,
    /// Print one JSON object (`center`, `yaw_deg`, `size`, `eps`, `residual`,
    /// `points_used`, `time_ms`, ...).
    #[arg(long)]
    pub json: bool,
}

/// Where `iolite plan-grasp` takes the objects' blobs from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlanGraspLabels {
    /// The recording's ground-truth labels (`iolite sim` recordings).
    Truth,
    /// `mask-segmentation`'s geometric source.
    Mask,
    /// `lbp-extract`.
    Lbp,
}

/// `iolite plan-grasp`
#[derive(Debug, Args)]
pub struct PlanGraspArgs {
    /// A yarpdataplayer recording with left and right images and head and torso encoders.
    #[arg(long)]
    pub recording: PathBuf,
    /// The stereo frame (0 = first).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Where the blobs come from.
    #[arg(long, value_enum, default_value = "mask")]
    pub labels: PlanGraspLabels,
    /// The arms' kinematics version.
    #[arg(long, default_value = "v2")]
    pub robot_version: String,
    /// find-superquadric's settings (RON, `iolite_find_superquadric::FindSettings`).
    #[arg(long)]
    pub find_config: Option<PathBuf>,
    /// cardinal-points-grasp's settings (RON, `iolite_grasp::GraspSettings`).
    #[arg(long)]
    pub grasp_config: Option<PathBuf>,
    /// A new (or empty) folder for `grasps.png`, `cloud.ply` and `object-<id>.ply`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print only the JSON line (its `objects` list).
    #[arg(long)]
    pub json: bool,
}

/// `iolite bench ports`
#[derive(Debug, Args)]
pub struct BenchPortsArgs {
    /// Frames per latency measurement.
    #[arg(long, default_value_t = 1000)]
    pub frames: usize,
    /// Send rate for the latency runs, in frames per second.
    #[arg(long, default_value_t = 200.0)]
    pub rate: f64,
    /// Internal: the role of a child process (sender side), set by the benchmark itself.
    #[arg(long, hide = true)]
    pub role: Option<String>,
}

/// `iolite bench ik`
#[derive(Debug, Args)]
pub struct BenchIkArgs {
    /// Random reachable full-pose targets per arm.
    #[arg(long, default_value_t = 10000)]
    pub targets: usize,
    /// Seed of the random joint vectors the targets are made from.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Iterations of the k crate's solver (default: its own default, 10).
    #[arg(long)]
    pub k_iterations: Option<usize>,
    /// The robot's own URDF instead of iKin's DH tables (the k baseline then
    /// solves the same chain): a file, or a robot name
    /// (`iCubGenova04`) looked up in icub-models folders ($IOLITE_ROBOT_MODELS,
    /// $YARP_DATA_DIRS/robots, then share/iCub/robots under $VIRTUAL_ENV, $CONDA_PREFIX,
    /// ./.venv, ~/.local, /usr/local, /usr: where `pip install icub-models` puts them). Its
    /// joint limits are used.
    #[arg(long, value_name = "FILE|ROBOT")]
    pub urdf: Option<String>,
}
