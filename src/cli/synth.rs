//! `icesight synth`: render a calibrated stereo scene with exact ground truth.

use crate::synth::{render, Preset, SceneConfig};
use std::path::PathBuf;

/// Arguments of `icesight synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Folder to write left.png, right.png, left_mask.png, calib.yml and truth.json into.
    pub out_dir: PathBuf,
    /// Rig preset: lab (82 mm at 1.2 m, 1280×960) or field (70 mm at 6 m, 1920×1080)
    /// [default: lab; with --randomize: drawn from the seed].
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Draw every appearance and rig parameter from the seed (lab or field ranges, see the
    /// README); the other scene options are then ignored.
    #[arg(long)]
    pub randomize: bool,
    /// Seed for pose, texture, noise and flakes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Random yaw (±12°), tilt (±6°) and offset drawn from the seed.
    #[arg(long)]
    pub random_pose: bool,
    /// Raw rig: lens distortion and a small relative rotation (rectification needed).
    #[arg(long)]
    pub raw: bool,
    /// Vertical baseline (second camera below the first).
    #[arg(long)]
    pub vertical: bool,
    /// Iced diameter in mm [default: preset's, 82 lab / 70 field].
    #[arg(long)]
    pub diameter_mm: Option<f64>,
    /// Distance to the conductor axis in m [default: 1.2 lab / 6 field].
    #[arg(long)]
    pub distance_m: Option<f64>,
    /// Exposure gain (1 nominal, 0.25 low light).
    #[arg(long, default_value_t = 1.0)]
    pub gain: f64,
    /// Sensor noise σ in 8-bit grey levels.
    #[arg(long, default_value_t = 2.0)]
    pub noise: f64,
    /// Optical blur σ in px.
    #[arg(long, default_value_t = 0.0)]
    pub blur: f64,
    /// Fog extinction per metre.
    #[arg(long, default_value_t = 0.0)]
    pub fog: f64,
    /// Snow flakes per image (independent in each camera).
    #[arg(long, default_value_t = 0)]
    pub snow: u32,
    /// Render an icing event (TOML, see `fixtures/events/`) into OUT_DIR: `calib.yml`, then one
    /// folder per frame (`f00000/` ...) with left.png, right.png and truth.json (with its
    /// `event` truth); the per-scene options above are ignored.
    #[arg(long, conflicts_with = "random_event")]
    pub sequence: Option<PathBuf>,
    /// Render a random icing event drawn from this seed (the rig and appearance of the
    /// randomized scene of the same seed, lab or field, at quarter size; 10 min interval; its
    /// event.toml is written beside the frames).
    #[arg(long)]
    pub random_event: Option<u64>,
}

impl SynthArgs {
    /// The scene configuration these arguments describe.
    pub fn config(&self) -> SceneConfig {
        if self.randomize {
            return SceneConfig::random(self.seed, self.preset);
        }
        let mut c = SceneConfig::preset(self.preset.unwrap_or(Preset::Lab), self.seed);
        c.random_pose = self.random_pose;
        c.raw = self.raw;
        c.vertical_baseline = self.vertical;
        if let Some(d) = self.diameter_mm {
            c.diameter_m = d / 1000.0;
        }
        if let Some(z) = self.distance_m {
            c.distance_m = z;
        }
        c.gain = self.gain;
        c.noise_sigma = self.noise;
        c.blur_sigma = self.blur;
        c.fog_density = self.fog;
        c.snow_flakes = self.snow;
        c
    }
}

/// Renders an event file (or a random event) into `out`.
fn run_event(spec: &crate::synth::sequence::EventSpec, out: &std::path::Path) -> Result<(), super::CliError> {
    let n = spec.frames();
    println!("{}: event {}, {} frames every {} s ({:.1} h)", out.display(), spec.name, n, spec.interval_s, spec.hours());
    let mut progress = |k: usize| {
        if (k + 1) % 20 == 0 || k + 1 == n {
            eprintln!("  frame {}/{n}", k + 1);
        }
    };
    let s = crate::synth::render_event(spec, out, &mut progress).map_err(|e| super::CliError::Input(e.to_string()))?;
    println!("{}: {} frames ({} dropouts) at {}x{}, {:.0} ms per rendered frame; replay with: icesight simulate --frames {} --calib {} --clock virtual --once --out DIR", out.display(), s.frames, s.dropouts, s.size.0, s.size.1, s.ms_per_frame, out.display(), out.join("calib.yml").display());
    Ok(())
}

/// Renders the scene (or the event) and writes it.
pub fn run(args: &SynthArgs) -> Result<(), super::CliError> {
    if let Some(p) = &args.sequence {
        let spec = crate::synth::sequence::EventSpec::load(p).map_err(|e| super::CliError::Input(e.to_string()))?;
        return run_event(&spec, &args.out_dir);
    }
    if let Some(seed) = args.random_event {
        return run_event(&crate::synth::sequence::EventSpec::random(seed), &args.out_dir);
    }
    let cfg = args.config();
    let scene = render(&cfg).map_err(|e| super::CliError::Input(e.to_string()))?;
    scene.write(&args.out_dir).map_err(|e| super::CliError::Input(e.to_string()))?;
    println!(
        "{}: {:?} seed {} diameter {:.1} mm at {:.3} m ({}x{}){}",
        args.out_dir.display(),
        cfg.preset,
        cfg.seed,
        scene.truth.extent_m() * 1000.0,
        scene.truth.axis_distance_m(),
        cfg.width,
        cfg.height,
        if args.randomize { format!(", {}", crate::synth::describe(&cfg)) } else { String::new() }
    );
    Ok(())
}
