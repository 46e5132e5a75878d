//! How hard the twin is: the renderer's profile, what differs between recordings beyond light.
//!
//! The first renderer drew every recording of a world with the same furniture, closed doors, a sun
//! fixed in the sky that only lit floors, and a camera with a fixed gain: its images were 11 to 24
//! points easier than real COLD for the method's parameter-free baseline (issue 13). The first
//! calibration (`cold-v1`) matched that one figure per light and was 3-9x off real COLD's
//! position errors under night and sun (issue 39): it changed too much between days and hid
//! where in a room the robot was. The `cold` profile is calibrated on the method's own
//! protocol against every published figure (`omniloc bench --twin-difficulty`, docs/twin.md).
//! `clean` is the first renderer, byte for byte; `cold-v1` the first calibration, byte for byte.

/// A named profile (`simulate --profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ProfileName {
    /// Calibrated on the method's own protocol against real COLD Freiburg (`bench
    /// --twin-difficulty`): rooms furnished alike but each place its own outline, walls and
    /// furniture with detail of their own, a chair at every other desk, a printer area with its
    /// printers, an open-plan corridor, windows in each room's facade, a few pieces of furniture
    /// and a few doors and posters changed between days, the robot's own way along a real route,
    /// people who step aside, lamps off by day, burnt-out windows by day and grey glass at night,
    /// polished floors in the corridor and the shared rooms that give back the lamps, the sun
    /// where the time of day puts it, the camera's auto-exposure and longer shutter at night,
    /// blooming, soft optics, and the robot's rocking.
    #[default]
    Cold,
    /// The first calibration (issue 13): held to one figure per light, the nearest
    /// representative's room hit. Under night and sun its positions were 3-9x real COLD's
    /// errors: furniture half rearranged between days, every door and a third of the posters
    /// drawn anew, people beside the robot, dim daylight windows. Kept for comparison.
    #[value(name = "cold-v1")]
    ColdV1,
    /// The first renderer: the same furniture in every recording, doors shut, a fixed sun on the
    /// floor only, a fixed-gain sharp camera. Easier than COLD; kept for comparison.
    Clean,
}

impl ProfileName {
    pub fn name(self) -> &'static str {
        match self {
            ProfileName::Cold => "cold",
            ProfileName::ColdV1 => "cold-v1",
            ProfileName::Clean => "clean",
        }
    }

    pub fn profile(self) -> Profile {
        match self {
            ProfileName::Clean => Profile::CLEAN,
            ProfileName::Cold => Profile::COLD,
            ProfileName::ColdV1 => Profile::COLD_V1,
        }
    }
}

/// The knobs of a profile. Every effect is off at zero (or `false`), which is the clean renderer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    /// Share of furniture segments drawn anew for each recording (from the room style's menu:
    /// moved, swapped for another piece or taken away), as people rearrange offices between days.
    pub rearranged: f32,
    /// Chance that a door along the corridor stands open.
    pub doors_open: f32,
    /// Chance per recording that a door's state is drawn anew (1: every door, every recording;
    /// below, the others keep the building's state).
    pub doors_changed: f32,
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
    /// Real trajectories: each recording drives the route its own way, off the given poses by a
    /// smooth offset of this standard deviation (m) in x and in y, drawn from the seed,
    /// correlated over [`ROUTE_CORRELATION_M`] of path (two real COLD runs of one route differ
    /// by twice its variance).
    pub route_sigma: f32,
    /// Chance that each of a room's people (two in the corridor, one elsewhere) is about in a
    /// recording, walking to and fro.
    pub people: f64,
    /// People keep this far (m) from the robot: they step aside, as people do around a robot.
    pub people_keep_away: f32,
    /// How far (m, either way in x and y) each chair stands from its desk in a recording.
    pub chairs_moved: f64,
    /// Daylight through the windows as the camera sees it, a multiple of the clean renderer's:
    /// a real camera exposed for the room sees the sky burnt out white, its edge sharp against
    /// the wall by day as it is dark against the lit wall at night.
    pub window_gain: f32,
    /// Shelves and cabinets differ in height from segment to segment by up to this share of
    /// their height (either way, half of it).
    pub furniture_heights: f32,
    /// The printer area keeps what it is for, printers and shelves, instead of the rooms'
    /// common furniture (`shared_furniture`): on real COLD at night it is taken for the corridor
    /// it opens onto, not for an office down the building.
    pub printer_area_own: bool,
    /// The shutter time at night (s; by day [`super::DAY_EXPOSURE_S`]): the camera exposes
    /// longer in the dark, so a turn smears the image further. No COLD shutter time is at
    /// hand; the `cold` profile's is calibrated (docs/twin.md).
    pub night_exposure_s: f64,
    /// Share of desks with a chair at them. The first renderer put one at every 1.6 m of desk, so
    /// an office lined with desks was a ring of chairs around the robot, each moved between days;
    /// a real office has a chair for each person who works there.
    pub chairs: f32,
    /// Detail that stays between days on walls and furniture: their albedo varied by up to this
    /// share either way, in features of about 17 cm. Real walls and furniture are not flat paint,
    /// so a moved chair is a smaller share of what an image holds.
    pub detail: f32,
    /// Windows only in each room's facade, the exterior wall away from where the room opens onto
    /// the others, as offices along a corridor have them (otherwise every exterior wall has them).
    pub facade_windows: bool,
    /// What the windows give back at night, added to their black: the glass reflects the lit
    /// room, and street lights shine outside. Real night windows are grey, not black, in an image
    /// exposed for the room.
    pub night_window: f32,
    /// How much of a ceiling lamp's light the hard floors (corridor, printer area, stairs,
    /// kitchen, toilet) give back toward the camera: polished linoleum and tiles show the lamps.
    pub floor_gloss: f32,
}

/// The distance along the path over which a run's sideways offset from the route decorrelates
/// (m; measured between real COLD Freiburg seq1 and seq2, where they share the route: the
/// correlation of their offset falls to 0.35 over 1 m).
pub const ROUTE_CORRELATION_M: f64 = 1.0;

impl Profile {
    pub fn furnishing(&self) -> super::world::Furnishing {
        super::world::Furnishing {
            shared: self.shared_furniture,
            height_variation: self.furniture_heights,
            printer_area_own: self.printer_area_own,
            chairs: self.chairs,
            facade_windows: self.facade_windows,
        }
    }

    pub const CLEAN: Profile = Profile {
        rearranged: 0.0,
        doors_open: 0.0,
        doors_changed: 0.0,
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
        route_sigma: 0.0,
        people: 0.45,
        people_keep_away: 0.0,
        chairs_moved: 0.35,
        window_gain: 1.0,
        furniture_heights: 0.0,
        printer_area_own: false,
        night_exposure_s: super::DAY_EXPOSURE_S,
        chairs: 1.0,
        detail: 0.0,
        facade_windows: false,
        night_window: 0.0,
        floor_gloss: 0.0,
    };

    /// Calibrated on the method's own protocol (`bench --twin-difficulty`, docs/twin.md):
    /// what stays between days stays (3 % of the furniture moved, doors and posters mostly as
    /// they were), people step aside, the robot drives the route its own way, windows are burnt
    /// out by day, rooms furnished alike differ place by place in their outline, walls and
    /// furniture have detail of their own, a chair stands at every other desk, the printer area
    /// has its printers, windows are in each room's facade and grey at night, polished floors
    /// give back the lamps, and the camera exposes longer at night.
    pub const COLD: Profile = Profile {
        // What stays between days stays: a few days apart, a piece of furniture in thirty moved.
        rearranged: 0.03,
        doors_changed: 0.15,
        posters_changed: 0.05,
        lights_off: 0.15,
        // Rooms alike in paint, each place its own outline.
        room_tint: 0.2,
        style_contrast: 0.1,
        furniture_heights: 0.8,
        // The open area by the corridor is what it is for, not one more office.
        printer_area_own: true,
        // Another day's run of the route; people step aside; chairs stay near their desks.
        route_sigma: 0.083,
        people_keep_away: 1.2,
        chairs_moved: 0.25,
        // Daylight windows burnt out, as the camera exposed for the room sees them.
        window_gain: 2.0,
        // An eighth of a second in the dark (0.07 by day): a turn smears the night's images.
        night_exposure_s: 0.12,
        // A chair at every other desk; walls and furniture with detail of their own.
        chairs: 0.5,
        detail: 0.15,
        // Offices along a corridor have their windows in the facade, not in every wall the
        // grown world leaves on the outside; at night the glass gives back the lit room.
        facade_windows: true,
        night_window: 0.22,
        // Polished floors give back the lamps, by day and at night alike.
        floor_gloss: 0.25,
        ..Profile::COLD_V1
    };

    pub const COLD_V1: Profile = Profile {
        rearranged: 0.5,
        doors_open: 0.5,
        doors_changed: 1.0,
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
        // What came later is the first renderer's.
        ..Profile::CLEAN
    };
}
