//! How hard the twin is: the renderer's profile, what differs between recordings beyond light.
//!
//! The first renderer drew every recording of a world with the same furniture, closed doors, a sun
//! fixed in the sky that only lit floors, and a camera with a fixed gain: its images were 11 to 24
//! points easier than real COLD for the method's parameter-free baseline (issue 13). The `cold`
//! profile adds what makes real recordings hard: rooms that look alike and run into each other,
//! what changes between days, and the camera; each effect was measured by `omniloc bench
//! --twin-difficulty` (the README's calibration table). `clean` is the first renderer, byte for
//! byte.

/// A named profile (`simulate --profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ProfileName {
    /// Calibrated against real COLD Freiburg (`bench --twin-difficulty`): rooms furnished alike,
    /// an open-plan corridor, furniture, doors and posters changed between recordings, lamps off
    /// by day, bounce light at night, the sun where the time of day puts it (walls and furniture
    /// too), the camera's auto-exposure, blooming, soft optics, and the robot's rocking.
    #[default]
    Cold,
    /// The first renderer: the same furniture in every recording, doors shut, a fixed sun on the
    /// floor only, a fixed-gain sharp camera. Easier than COLD; kept for comparison.
    Clean,
}

impl ProfileName {
    pub fn name(self) -> &'static str {
        match self {
            ProfileName::Cold => "cold",
            ProfileName::Clean => "clean",
        }
    }

    pub fn profile(self) -> Profile {
        match self {
            ProfileName::Clean => Profile::CLEAN,
            ProfileName::Cold => Profile::COLD,
        }
    }
}

/// The knobs of a profile. Every effect is off at zero (or `false`), which is the clean renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    /// Share of furniture segments drawn anew for each recording (from the room style's menu:
    /// moved, swapped for another piece or taken away), as people rearrange offices between days.
    pub rearranged: f32,
    /// Chance that a door along the corridor stands open in a recording.
    pub doors_open: f32,
    /// Share of the posters and boards on the walls replaced between recordings.
    pub posters_changed: f32,
    /// How far the per-room colour shift is kept (1: as drawn; 0: rooms of one style share one
    /// colour): offices of one kind look alike, as in COLD.
    pub room_tint: f32,
    /// How far each room style keeps its own wall paint and floor (1: as drawn; 0: the whole
    /// building shares one paint and one floor, textures and furniture still by style).
    pub style_contrast: f32,
    /// Chance per wall segment that a room has the building's common furniture (desks, shelves,
    /// cabinets) instead of its style's own: rooms of different kinds look alike.
    pub shared_furniture: f32,
    /// The corridor, printer area and stairs area are one open space, not walled rooms (as in
    /// COLD Freiburg), so each sees into the others.
    pub open_plan: bool,
    /// Night: the light the lamps bounce off walls and ceiling into every corner (the clean
    /// renderer's 0.04 leaves what no lamp reaches black).
    pub night_ambient: f32,
    /// Daylight recordings: chance that a room's lamps are switched off (at night they are on).
    pub lights_off: f32,
    /// The robot rocks as it drives: the mirror's axis tilts by up to this many degrees, in a
    /// direction drawn per frame (the unwarp assumes it upright).
    pub tilt_degrees: f32,
    /// Sunny: the sun stands where a time of day drawn per recording puts it (azimuth and
    /// elevation), instead of one fixed direction.
    pub sun_moves: bool,
    /// Sunny: the sun lights walls and furniture in its beam, not only the floor.
    pub sun_on_walls: bool,
    /// Sunny: the strength of direct sun, as a multiple of the clean renderer's.
    pub sun_gain: f32,
    /// The camera's auto-exposure, 0 (fixed gain) to 1 (the mean of the mirror ring always lands
    /// on `exposure_target`); sensor noise grows with the gain.
    pub auto_exposure: f32,
    pub exposure_target: f32,
    /// Light above saturation spread around bright areas (windows in the sun, lamps at night), as a
    /// share of the excess; radius in pixels of a 640 x 480 image.
    pub bloom: f32,
    pub bloom_radius: f32,
    /// The softness of the 2006 camera's optics and Bayer interpolation: box blur radius, pixels.
    pub optics_blur: f32,
    /// Sensor noise as a multiple of the clean renderer's.
    pub noise: f32,
}

impl Profile {
    pub const CLEAN: Profile = Profile {
        rearranged: 0.0,
        doors_open: 0.0,
        posters_changed: 0.0,
        room_tint: 1.0,
        style_contrast: 1.0,
        shared_furniture: 0.0,
        open_plan: false,
        night_ambient: 0.04,
        lights_off: 0.0,
        tilt_degrees: 0.0,
        sun_moves: false,
        sun_on_walls: false,
        sun_gain: 1.0,
        auto_exposure: 0.0,
        exposure_target: 0.45,
        bloom: 0.0,
        bloom_radius: 0.0,
        optics_blur: 0.0,
        noise: 1.0,
    };

    pub const COLD: Profile = Profile {
        rearranged: 0.5,
        doors_open: 0.5,
        posters_changed: 0.3,
        room_tint: 0.5,
        style_contrast: 0.4,
        shared_furniture: 0.9,
        open_plan: true,
        night_ambient: 0.26,
        lights_off: 0.3,
        tilt_degrees: 1.5,
        sun_moves: true,
        sun_on_walls: true,
        sun_gain: 2.5,
        auto_exposure: 0.8,
        exposure_target: 0.45,
        bloom: 0.5,
        bloom_radius: 8.0,
        optics_blur: 1.0,
        noise: 1.0,
    };
}
