//! Icing events: an event file (rig, measurement interval, an ice profile, weather episodes) and
//! the per-frame plan it describes (true thickness, diameter, time, weather of every frame).
//!
//! The event file is TOML (`fixtures/events/*.toml`; unknown keys are refused):
//!
//! ```toml
//! name = "glaze-fast"
//! preset = "lab"            # lab | field; the rig the frames are rendered with
//! scale = 0.25              # image size and focal length relative to the preset (speed)
//! interval_s = 300          # time between frames
//! bare_diameter_mm = 28.14  # the bare conductor (the sim board's)
//! [[profile]]               # in order; thickness starts at 0
//! kind = "growth"           # bare | growth | plateau | shedding
//! hours = 2.0
//! rate_mm_per_h = 6.0       # growth only
//! [[weather]]               # episodes, may overlap
//! kind = "fog"              # fog | snow | night | wind | dropout
//! from_h = 0.5
//! hours = 1.0
//! level = 0.3               # fog: extinction 1/m; snow: flakes per image; night: gain;
//! ```                       # wind: sway amplitude in degrees; dropout: unused

use super::config::{Preset, SceneConfig};
use super::texture::Rng;
use serde::{Deserialize, Serialize};

/// Most frames one event may have (a day at one-minute intervals and some).
pub const MAX_FRAMES: usize = 2000;

/// What is wrong with an event file.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    /// The file could not be read.
    #[error("{path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// What the OS said.
        message: String,
    },
    /// The TOML does not parse into an event (unknown key, wrong type).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message.
        message: String,
    },
    /// A value is outside what can be rendered.
    #[error("event: {field}: {message}")]
    Invalid {
        /// The key.
        field: String,
        /// Why.
        message: String,
    },
}

/// One segment of the ice profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// No ice (thickness 0).
    Bare,
    /// Accretion at `rate_mm_per_h`.
    Growth,
    /// Constant thickness.
    Plateau,
    /// The ice falls off at the segment's start down to `to_mm`, then stays.
    Shedding,
}

/// A segment of the ice profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// What the ice does.
    pub kind: SegmentKind,
    /// Duration (h).
    pub hours: f64,
    /// Growth rate of the radial thickness (mm/h), `growth` only.
    #[serde(default)]
    pub rate_mm_per_h: f64,
    /// Radial thickness left after shedding (mm), `shedding` only.
    #[serde(default)]
    pub to_mm: f64,
}

/// A weather episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeatherKind {
    /// Fog: `level` is the extinction (1/m).
    Fog,
    /// Snow: `level` flakes per image, drawn anew every frame.
    Snow,
    /// Night: `level` is the exposure gain (0.2–0.4 is dusk to night); noise rises to `noise`.
    Night,
    /// Wind sway: the line's yaw and tilt jitter by up to `level` degrees from frame to frame.
    Wind,
    /// The camera delivers nothing usable (empty frame files).
    Dropout,
}

/// A weather episode: a kind, a start, a duration, a level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weather {
    /// What happens.
    pub kind: WeatherKind,
    /// Start (h from the event's start).
    pub from_h: f64,
    /// Duration (h).
    pub hours: f64,
    /// Its strength (unit by kind, see [`WeatherKind`]).
    #[serde(default)]
    pub level: f64,
    /// Night only: sensor noise σ (grey levels) [default 6].
    #[serde(default)]
    pub noise: Option<f64>,
}

fn one() -> f64 {
    1.0
}

fn default_bare() -> f64 {
    28.14
}

/// An icing event as the file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventSpec {
    /// Name, for logs and the README.
    pub name: String,
    /// The rig.
    pub preset: Preset,
    /// Seed of the rig, the ice texture and every per-frame draw.
    #[serde(default)]
    pub seed: u64,
    /// Image size and focal length relative to the preset (0.1–1).
    #[serde(default = "one")]
    pub scale: f64,
    /// One camera above the other.
    #[serde(default)]
    pub vertical: bool,
    /// Distance to the conductor (m) [default: the preset's].
    #[serde(default)]
    pub distance_m: Option<f64>,
    /// Time between frames (s).
    pub interval_s: f64,
    /// Bare conductor diameter (mm).
    #[serde(default = "default_bare")]
    pub bare_diameter_mm: f64,
    /// Sensor noise σ outside night episodes (grey levels) [default 2; with `randomize`, the
    /// drawn camera's].
    #[serde(default)]
    pub noise: Option<f64>,
    /// Draw the rig and the appearance from the randomized scene generator
    /// ([`SceneConfig::random`] with this seed and the event's preset): field of view, baseline
    /// (horizontal or vertical), raw or rectified, pose, ice look, light, sky, background, a
    /// crossing member, gain, gamma, blur, JPEG, a standing haze. The image keeps the event's
    /// size (the preset's × `scale`, with the drawn field of view); the section stays a circular
    /// shell so that the profile's radial thickness is the truth; `distance_m` wins over the
    /// drawn distance. [default: the preset's rig and look]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub randomize: Option<u64>,
    /// The ice profile, in order.
    pub profile: Vec<Segment>,
    /// Weather episodes.
    #[serde(default)]
    pub weather: Vec<Weather>,
}

/// One frame of the plan: the truth and the scene to render.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePlan {
    /// Index from 0.
    pub index: usize,
    /// Time since the event's start (s).
    pub time_s: f64,
    /// True radial thickness (mm).
    pub thickness_mm: f64,
    /// True iced diameter (mm).
    pub diameter_mm: f64,
    /// The camera delivers nothing.
    pub dropout: bool,
    /// Snow flakes per image this frame.
    pub snow_flakes: u32,
    /// Sensor noise σ this frame (grey levels).
    pub noise_sigma: f64,
    /// The scene (noise and flakes are added per frame, not by the scene's seed).
    pub scene: SceneConfig,
    /// Names of the weather episodes active this frame.
    pub weather: Vec<&'static str>,
}

/// The randomized scene of `seed` with `preset`: the one `icesight synth --randomize --seed SEED`
/// renders when that draws this preset.
fn drawn(seed: u64, preset: Preset) -> SceneConfig {
    let any = SceneConfig::random(seed, None);
    if any.preset == preset {
        any
    } else {
        SceneConfig::random(seed, Some(preset))
    }
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SequenceError {
    SequenceError::Invalid { field: field.into(), message: message.into() }
}

impl WeatherKind {
    /// The name used in the file and the CSV.
    pub fn name(self) -> &'static str {
        match self {
            WeatherKind::Fog => "fog",
            WeatherKind::Snow => "snow",
            WeatherKind::Night => "night",
            WeatherKind::Wind => "wind",
            WeatherKind::Dropout => "dropout",
        }
    }
}

impl EventSpec {
    /// Reads and checks an event file.
    pub fn load(path: &std::path::Path) -> Result<EventSpec, SequenceError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SequenceError::Read { path: p.clone(), message: e.to_string() })?;
        let spec: EventSpec = toml::from_str(&text).map_err(|e| SequenceError::Parse { path: p, message: e.message().trim().to_string() })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Total duration (h).
    pub fn hours(&self) -> f64 {
        self.profile.iter().map(|s| s.hours).sum()
    }

    /// Number of frames: one at the start and one per interval up to the end.
    pub fn frames(&self) -> usize {
        (self.hours() * 3600.0 / self.interval_s).floor() as usize + 1
    }

    /// Checks every value; the message names the key.
    pub fn validate(&self) -> Result<(), SequenceError> {
        let fin = |v: f64| v.is_finite();
        if !(fin(self.interval_s) && (1.0..=86_400.0).contains(&self.interval_s)) {
            return Err(invalid("interval_s", format!("{} s is outside 1..=86400", self.interval_s)));
        }
        if !(fin(self.scale) && (0.1..=1.0).contains(&self.scale)) {
            return Err(invalid("scale", format!("{} is outside 0.1..=1", self.scale)));
        }
        if !(fin(self.bare_diameter_mm) && (1.0..=100.0).contains(&self.bare_diameter_mm)) {
            return Err(invalid("bare_diameter_mm", format!("{} mm is outside 1..=100", self.bare_diameter_mm)));
        }
        if self.profile.is_empty() {
            return Err(invalid("profile", "at least one [[profile]] segment is needed"));
        }
        for (i, s) in self.profile.iter().enumerate() {
            let f = |k: &str| format!("profile[{i}].{k}");
            if !(fin(s.hours) && s.hours > 0.0 && s.hours <= 240.0) {
                return Err(invalid(f("hours"), format!("{} h is outside (0, 240]", s.hours)));
            }
            if s.kind == SegmentKind::Growth && !(fin(s.rate_mm_per_h) && (0.0..=30.0).contains(&s.rate_mm_per_h)) {
                return Err(invalid(f("rate_mm_per_h"), format!("{} mm/h is outside 0..=30", s.rate_mm_per_h)));
            }
            if s.kind == SegmentKind::Shedding && !(fin(s.to_mm) && s.to_mm >= 0.0) {
                return Err(invalid(f("to_mm"), format!("{} mm must be >= 0", s.to_mm)));
            }
        }
        for (i, w) in self.weather.iter().enumerate() {
            let f = |k: &str| format!("weather[{i}].{k}");
            if !(fin(w.from_h) && w.from_h >= 0.0 && fin(w.hours) && w.hours > 0.0) {
                return Err(invalid(f("hours"), "from_h must be >= 0 and hours > 0"));
            }
            let ok = match w.kind {
                WeatherKind::Fog => (0.0..=5.0).contains(&w.level),
                WeatherKind::Snow => (0.0..=2000.0).contains(&w.level),
                WeatherKind::Night => w.level > 0.0 && w.level <= 1.0 && w.noise.map_or(true, |n| (0.0..=50.0).contains(&n)),
                WeatherKind::Wind => (0.0..=10.0).contains(&w.level),
                WeatherKind::Dropout => true,
            };
            if !ok {
                let range = match w.kind {
                    WeatherKind::Fog => "0..=5 per m",
                    WeatherKind::Snow => "0..=2000 flakes",
                    WeatherKind::Night => "gain in (0, 1], noise 0..=50",
                    WeatherKind::Wind => "0..=10 degrees",
                    WeatherKind::Dropout => "",
                };
                return Err(invalid(f("level"), format!("{} {} is outside {range}", w.kind.name(), w.level)));
            }
        }
        if self.frames() > MAX_FRAMES {
            return Err(invalid("interval_s", format!("{} frames (more than {MAX_FRAMES}): use a longer interval", self.frames())));
        }
        let cfg = self.base_scene();
        cfg.validate().map_err(|m| invalid("preset", m))?;
        let top = self.bare_diameter_mm + 2.0 * self.peak_mm();
        if top / 1000.0 >= cfg.distance_m / 2.0 {
            return Err(invalid("profile", format!("the iced diameter reaches {top:.0} mm, too big for a conductor at {} m", cfg.distance_m)));
        }
        Ok(())
    }

    /// The rig every frame is rendered with (before the frame's diameter, pose and weather).
    pub fn base_scene(&self) -> SceneConfig {
        let mut c = SceneConfig::preset(self.preset, self.seed);
        let (w0, h0) = (c.width, c.height);
        c.width = ((f64::from(w0) * self.scale / 8.0).round() * 8.0).max(16.0) as u32;
        c.height = ((f64::from(h0) * self.scale / 8.0).round() * 8.0).max(16.0) as u32;
        c.focal_px *= self.scale;
        c.vertical_baseline = self.vertical;
        if let Some(seed) = self.randomize {
            c = self.drawn_rig(seed, c.width, c.height);
        }
        if let Some(z) = self.distance_m {
            c.distance_m = z;
        }
        c.noise_sigma = 0.0; // noise and flakes are drawn per frame (see sequence_render)
        c.snow_flakes = 0;
        c
    }

    /// The randomized scene of `seed` rendered at `width`×`height` with its field of view, its
    /// geometry made fit for this event's conductor (see [`EventSpec::randomize`]).
    fn drawn_rig(&self, seed: u64, width: u32, height: u32) -> SceneConfig {
        let r = drawn(seed, self.preset);
        let mut c = r.clone();
        c.seed = self.seed;
        (c.width, c.height) = (width, height);
        let px = f64::from(width) / f64::from(r.width);
        let z = self.distance_m.unwrap_or(r.distance_m);
        c.distance_m = z;
        c.vertical_baseline = r.vertical_baseline || self.vertical;
        // The drawn field of view, then the generator's own floor (the bare line at least
        // MIN_WIDTH_PX wide) and ceiling (the thickest ice at most a quarter of the height).
        let (bare_m, top_m) = (self.bare_diameter_mm / 1000.0, (self.bare_diameter_mm + 2.0 * self.peak_mm()) / 1000.0);
        let f = (r.focal_px * px).max(super::random::MIN_WIDTH_PX * z / bare_m).min(0.25 * f64::from(height) * z / top_m);
        c.focal_px = f;
        let span = f64::from(if c.vertical_baseline { height } else { width });
        let d_lo = super::random::MIN_DISPARITY_PX.min(0.35 * span);
        c.baseline_m = r.baseline_m.clamp(d_lo * z / f, (0.35 * span * z / f).max(d_lo * z / f));
        c.blur_sigma = r.blur_sigma * px;
        // Opaque ice: an event starts on the bare line, which clear glaze would show as it is.
        c.look.glaze_clarity = 0.0;
        c.wall_z_m = z + (r.wall_z_m - r.distance_m);
        // A circular shell (the profile's thickness is the truth); the drawn member in front and
        // the trees stay, the member at the same place relative to the view.
        let half_view = |z: f64, w: u32, f: f64| z * f64::from(w) / 2.0 / f;
        let along = half_view(z, width, f) / half_view(r.distance_m, r.width, r.focal_px);
        c.shape = super::Shape {
            occluder: r.shape.occluder.map(|o| super::OccluderConfig { depth_m: o.depth_m * z / r.distance_m, along_m: o.along_m * along, ..o }),
            tree_cover: r.shape.tree_cover,
            axis_offset_frac: r.shape.axis_offset_frac,
            ..super::Shape::default()
        };
        c
    }

    /// Sensor noise σ outside night episodes (grey levels).
    fn base_noise(&self) -> f64 {
        self.noise.unwrap_or_else(|| self.randomize.map_or(2.0, |seed| drawn(seed, self.preset).noise_sigma))
    }

    /// True radial thickness (mm) at `time_s`.
    pub fn thickness_mm(&self, time_s: f64) -> f64 {
        let mut t = 0.0;
        let mut start_h = 0.0;
        let at_h = time_s / 3600.0;
        for s in &self.profile {
            let into = (at_h - start_h).clamp(0.0, s.hours);
            if at_h < start_h {
                break;
            }
            t = match s.kind {
                SegmentKind::Bare => 0.0,
                SegmentKind::Growth => t + s.rate_mm_per_h * into,
                SegmentKind::Plateau => t,
                SegmentKind::Shedding => s.to_mm.min(t),
            };
            start_h += s.hours;
        }
        t
    }

    fn peak_mm(&self) -> f64 {
        (0..self.frames()).map(|k| self.thickness_mm(k as f64 * self.interval_s)).fold(0.0, f64::max)
    }

    /// The plan of frame `k`.
    pub fn frame(&self, k: usize) -> FramePlan {
        let time_s = k as f64 * self.interval_s;
        let h = time_s / 3600.0;
        let t = self.thickness_mm(time_s);
        let mut scene = self.base_scene();
        let d_mm = self.bare_diameter_mm + 2.0 * t;
        scene.diameter_m = d_mm / 1000.0;
        let mut plan = FramePlan { index: k, time_s, thickness_mm: t, diameter_mm: d_mm, dropout: false, snow_flakes: 0, noise_sigma: self.base_noise(), scene, weather: Vec::new() };
        let mut rng = Rng::new(self.seed.wrapping_mul(7919).wrapping_add(k as u64));
        for w in self.weather.iter().filter(|w| h >= w.from_h && h < w.from_h + w.hours) {
            plan.weather.push(w.kind.name());
            match w.kind {
                WeatherKind::Fog => plan.scene.fog_density = plan.scene.fog_density.max(w.level),
                WeatherKind::Snow => plan.snow_flakes = plan.snow_flakes.max(w.level.round() as u32),
                WeatherKind::Night => {
                    plan.scene.gain = plan.scene.gain.min(w.level);
                    plan.noise_sigma = plan.noise_sigma.max(w.noise.unwrap_or(6.0));
                }
                WeatherKind::Wind => {
                    plan.scene.yaw_deg += rng.range(-w.level, w.level);
                    plan.scene.tilt_deg += rng.range(-w.level, w.level);
                }
                WeatherKind::Dropout => plan.dropout = true,
            }
        }
        plan
    }

    /// A random event for seed `seed`: the rig and appearance of the randomized scene of the
    /// same seed (lab or field, see [`EventSpec::randomize`]) at quarter size,
    /// 4–10 h at 10 min, a profile of bare,
    /// growth at 0.5–10 mm/h, plateau and maybe shedding and regrowth, 2–4 weather episodes.
    pub fn random(seed: u64) -> EventSpec {
        let mut r = Rng::new(seed.wrapping_mul(0x2545_F491).wrapping_add(11));
        let mut pick = |lo: f64, hi: f64| r.range(lo, hi);
        let mut profile = vec![Segment { kind: SegmentKind::Bare, hours: pick(0.5, 2.0), rate_mm_per_h: 0.0, to_mm: 0.0 }];
        let rate = pick(0.5, 10.0);
        profile.push(Segment { kind: SegmentKind::Growth, hours: (pick(11.0, 16.0) / rate).min(5.0), rate_mm_per_h: rate, to_mm: 0.0 });
        profile.push(Segment { kind: SegmentKind::Plateau, hours: pick(0.5, 2.0), rate_mm_per_h: 0.0, to_mm: 0.0 });
        if pick(0.0, 1.0) < 0.5 {
            profile.push(Segment { kind: SegmentKind::Shedding, hours: pick(0.5, 1.5), rate_mm_per_h: 0.0, to_mm: pick(0.0, 2.0) });
            profile.push(Segment { kind: SegmentKind::Growth, hours: pick(0.5, 1.5), rate_mm_per_h: pick(1.0, 6.0), to_mm: 0.0 });
        }
        let total: f64 = profile.iter().map(|s| s.hours).sum();
        let kinds = [WeatherKind::Fog, WeatherKind::Snow, WeatherKind::Night, WeatherKind::Wind, WeatherKind::Dropout];
        let n = 2 + (pick(0.0, 3.0) as usize).min(2);
        let weather = (0..n)
            .map(|_| {
                let kind = kinds[(pick(0.0, kinds.len() as f64) as usize).min(kinds.len() - 1)];
                let level = match kind {
                    WeatherKind::Fog => pick(0.05, 0.3),
                    WeatherKind::Snow => pick(20.0, 120.0).round(),
                    WeatherKind::Night => pick(0.3, 0.6),
                    WeatherKind::Wind => pick(0.5, 3.0),
                    WeatherKind::Dropout => 0.0,
                };
                let hours = if kind == WeatherKind::Dropout { pick(0.25, 1.0) } else { pick(0.5, 3.0) };
                Weather { kind, from_h: pick(0.0, (total - 0.5).max(0.1)), hours, level, noise: None }
            })
            .collect();
        let preset = SceneConfig::random(seed, None).preset;
        EventSpec { name: format!("random-{seed}"), preset, seed, scale: 0.25, vertical: false, distance_m: None, interval_s: 600.0, bare_diameter_mm: default_bare(), noise: None, randomize: Some(seed), profile, weather }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<EventSpec, SequenceError> {
        let s: EventSpec = toml::from_str(text).map_err(|e| SequenceError::Parse { path: "t".into(), message: e.to_string() })?;
        s.validate()?;
        Ok(s)
    }

    const BASE: &str = "name = \"t\"\npreset = \"lab\"\nscale = 0.25\ninterval_s = 600\n";

    #[test]
    fn profile_growth_plateau_shedding_regrowth() {
        let s = spec(&format!(
            "{BASE}[[profile]]\nkind = \"bare\"\nhours = 1\n[[profile]]\nkind = \"growth\"\nhours = 2\nrate_mm_per_h = 5\n[[profile]]\nkind = \"plateau\"\nhours = 1\n[[profile]]\nkind = \"shedding\"\nhours = 1\nto_mm = 1\n[[profile]]\nkind = \"growth\"\nhours = 1\nrate_mm_per_h = 2\n"
        ))
        .expect("valid");
        assert_eq!(s.frames(), 6 * 6 + 1);
        assert_eq!(s.thickness_mm(1800.0), 0.0);
        assert!((s.thickness_mm(2.0 * 3600.0) - 5.0).abs() < 1e-9);
        assert!((s.thickness_mm(3.5 * 3600.0) - 10.0).abs() < 1e-9);
        assert!((s.thickness_mm(4.5 * 3600.0) - 1.0).abs() < 1e-9);
        assert!((s.thickness_mm(6.0 * 3600.0) - 3.0).abs() < 1e-9);
        let f = s.frame(21);
        assert!((f.diameter_mm - (28.14 + 2.0 * f.thickness_mm)).abs() < 1e-9);
        assert_eq!(f.scene.width, 320);
    }

    #[test]
    fn weather_applies_within_its_episode() {
        let s = spec(&format!("{BASE}[[profile]]\nkind = \"bare\"\nhours = 2\n[[weather]]\nkind = \"night\"\nfrom_h = 1\nhours = 0.5\nlevel = 0.3\n[[weather]]\nkind = \"dropout\"\nfrom_h = 1.5\nhours = 0.1\n")).expect("valid");
        assert_eq!(s.frame(5).scene.gain, 1.0);
        assert_eq!((s.frame(6).scene.gain, s.frame(6).noise_sigma), (0.3, 6.0));
        assert!(s.frame(9).dropout && !s.frame(10).dropout);
    }

    #[test]
    fn bad_files_name_the_key() {
        let bad = [
            (format!("{BASE}[[profile]]\nkind = \"melt\"\nhours = 1\n"), "melt"),
            (format!("{BASE}colour = 1\n[[profile]]\nkind = \"bare\"\nhours = 1\n"), "colour"),
            (format!("{BASE}[[profile]]\nkind = \"growth\"\nhours = 1\nrate_mm_per_h = 80\n"), "rate_mm_per_h"),
            (format!("{BASE}[[profile]]\nkind = \"bare\"\nhours = -1\n"), "hours"),
            (BASE.to_string(), "profile"),
            (format!("{BASE}[[profile]]\nkind = \"bare\"\nhours = 1\n[[weather]]\nkind = \"fog\"\nfrom_h = 0\nhours = 1\nlevel = 9\n"), "level"),
        ];
        for (text, key) in bad {
            let e = spec(&text).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn random_events_are_valid() {
        for seed in 0..50 {
            let s = EventSpec::random(seed);
            assert!(s.validate().is_ok(), "seed {seed}: {:?}", s.validate());
        }
    }

    #[test]
    fn random_events_draw_rig_and_look_from_the_randomized_generator() {
        use crate::synth::SectionKind;
        let mut looks = std::collections::BTreeSet::new();
        let (mut field, mut vertical) = (0, 0);
        for seed in 1..=20 {
            let s = EventSpec::random(seed);
            let c = s.base_scene();
            assert_eq!(s.preset, SceneConfig::random(seed, None).preset);
            // The event's size (quarter of the preset), the drawn rig fitted to the bare line.
            assert_eq!((c.width, c.height), if s.preset == Preset::Lab { (320, 240) } else { (480, 272) }, "seed {seed}");
            assert!(c.focal_px * s.bare_diameter_mm / 1000.0 / c.distance_m >= crate::synth::random::MIN_WIDTH_PX - 1e-9, "seed {seed}");
            assert_eq!(c.shape.section, SectionKind::Circle);
            assert_eq!((c.shape.icicles_per_m, c.noise_sigma, c.snow_flakes), (0.0, 0.0, 0));
            assert!(c.validate().is_ok(), "seed {seed}: {:?}", c.validate());
            field += usize::from(s.preset == Preset::Field);
            vertical += usize::from(c.vertical_baseline);
            looks.insert(format!("{:?} {:.3} {:.3}", c.background, c.ice_texture_scale, c.gain));
        }
        assert_eq!(looks.len(), 20, "every event its own look");
        assert!(field > 0 && field < 20 && vertical > 0 && vertical < 20, "field {field}, vertical {vertical}");
        // Without `randomize` the rig is the preset's, as before.
        let fixed = EventSpec { randomize: None, distance_m: Some(0.8), preset: Preset::Lab, ..EventSpec::random(3) };
        let c = fixed.base_scene();
        assert_eq!((c.width, c.focal_px, c.background), (320, 325.0, crate::synth::Background::Sky));
    }
}
