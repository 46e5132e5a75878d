//! The rendered twin's worlds: a 2.5-D grid of floor, walls, windows and furniture, with rooms,
//! lamps and daylight. Both the built-in lab and worlds grown around real COLD trajectories are
//! rasterised into the same grid, so one renderer serves both.

use std::collections::VecDeque;

use crate::rng::{hash64, lattice};

/// Grid resolution in metres: fine enough that 0.1 m walls and 0.4 m shelves keep their shape.
pub const CELL: f64 = 0.05;
/// Ceiling height in metres.
pub const CEILING: f32 = 2.6;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Outside,
    Free,
    Wall,
    Window,
    Furniture,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Furniture {
    Desk,
    Shelf,
    Cabinet,
    Counter,
    Fridge,
    Printer,
    Stall,
    Sink,
    Step,
    Bench,
}

impl Furniture {
    pub fn depth(self) -> f64 {
        match self {
            Furniture::Desk => 0.7,
            Furniture::Shelf => 0.4,
            Furniture::Cabinet => 0.45,
            Furniture::Counter => 0.6,
            Furniture::Fridge => 0.65,
            Furniture::Printer => 0.65,
            Furniture::Stall => 1.1,
            Furniture::Sink => 0.5,
            Furniture::Step => 1.2,
            Furniture::Bench => 0.4,
        }
    }
    pub fn height(self) -> f32 {
        match self {
            Furniture::Desk => 0.74,
            Furniture::Shelf => 1.9,
            Furniture::Cabinet => 1.1,
            Furniture::Counter => 0.9,
            Furniture::Fridge => 1.8,
            Furniture::Printer => 1.05,
            Furniture::Stall => 2.0,
            Furniture::Sink => 0.85,
            Furniture::Step => 0.17,
            Furniture::Bench => 0.45,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    pub kind: Kind,
    pub room: u8,
    pub furniture: Furniture,
    pub height: f32,
}

impl Cell {
    const OUTSIDE: Cell = Cell {
        kind: Kind::Outside,
        room: 0,
        furniture: Furniture::Desk,
        height: CEILING,
    };
}

/// How a room looks; rooms of one style look alike on purpose (visual aliasing as in COLD).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Corridor,
    Printer,
    Kitchen,
    LargeOffice,
    Office,
    Stairs,
    Toilet,
    Generic,
}

impl Style {
    /// From a COLD room label such as `2PO1-A` or `CR-B`.
    pub fn from_label(label: &str) -> Self {
        let code = label.split('-').next().unwrap_or("");
        match code {
            "CR" => Style::Corridor,
            "PA" => Style::Printer,
            "KT" => Style::Kitchen,
            "LO" => Style::LargeOffice,
            c if c.starts_with("1PO") || c.starts_with("2PO") || c.ends_with("PO") => Style::Office,
            "ST" => Style::Stairs,
            "TL" => Style::Toilet,
            _ => Style::Generic,
        }
    }
    /// Areas that open onto the corridor without a wall in an open-plan building.
    fn open_to_corridor(self) -> bool {
        matches!(self, Style::Corridor | Style::Printer | Style::Stairs)
    }
    fn has_windows(self) -> bool {
        !matches!(self, Style::Corridor | Style::Toilet)
    }
    /// Floors of polished linoleum or tiles, which give back the lamps (`Profile::floor_gloss`).
    pub(super) fn hard_floor(self) -> bool {
        matches!(
            self,
            Style::Corridor | Style::Printer | Style::Stairs | Style::Kitchen | Style::Toilet
        )
    }
    /// Half-width of the room grown around a path in trajectory worlds.
    fn reach(self) -> f64 {
        match self {
            Style::Corridor => 1.1,
            Style::Toilet => 1.4,
            Style::LargeOffice => 2.6,
            _ => 2.0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Room {
    pub label: String,
    pub style: Style,
    /// Ceiling lamps (x, y), metres.
    pub lamps: Vec<[f64; 2]>,
    /// A small per-room colour shift, so alike rooms are not pixel-identical.
    pub tint: [f32; 3],
    /// Free cells far from furniture, where people walk and chairs stand.
    pub open_cells: Vec<u32>,
}

#[derive(Debug, Clone)]
pub struct World {
    pub x0: f64,
    pub y0: f64,
    pub nx: usize,
    pub ny: usize,
    pub cells: Vec<Cell>,
    pub rooms: Vec<Room>,
    /// Daylight factor per cell in [0, 1]: falls off with walking distance from a window.
    pub daylight: Vec<f32>,
    /// Floor cells the sun reaches through a window (sunny condition).
    pub sunlit: Vec<bool>,
    /// Distance (m) from each cell to the nearest non-free cell.
    pub clearance: Vec<f32>,
    /// Nominal chair positions (x, y); where exactly each chair stands is drawn per seed.
    pub chairs: Vec<[f64; 2]>,
    /// Light from the room's lamps at each floor cell, at heights 0, CEILING/2 and CEILING (the
    /// renderer interpolates): precomputed because summing the lamps per pixel was half the render.
    pub lamp_light: Vec<[f32; 3]>,
}

/// Light at (x, y, z) from a room's ceiling lamps: inverse-square-like falloff, saturating.
pub fn lamp_sum(lamps: &[[f64; 2]], x: f64, y: f64, z: f64) -> f32 {
    let mut sum = 0.0;
    for l in lamps {
        let d2 = (x - l[0]).powi(2) + (y - l[1]).powi(2) + (f64::from(CEILING) - z).powi(2);
        sum += 1.0 / (1.0 + d2 / 2.0);
    }
    (sum as f32).min(2.0)
}

impl World {
    fn empty(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        let nx = ((x1 - x0) / CELL).ceil() as usize + 1;
        let ny = ((y1 - y0) / CELL).ceil() as usize + 1;
        Self {
            x0,
            y0,
            nx,
            ny,
            cells: vec![Cell::OUTSIDE; nx * ny],
            rooms: Vec::new(),
            daylight: Vec::new(),
            sunlit: Vec::new(),
            clearance: Vec::new(),
            chairs: Vec::new(),
            lamp_light: Vec::new(),
        }
    }

    #[inline]
    pub fn index(&self, x: f64, y: f64) -> Option<usize> {
        let gx = (x - self.x0) / CELL;
        let gy = (y - self.y0) / CELL;
        // Checked before truncating, so `as usize` is floor here (and no libm call).
        if !(gx >= 0.0 && gy >= 0.0 && gx < self.nx as f64 && gy < self.ny as f64) {
            None
        } else {
            Some(gy as usize * self.nx + gx as usize)
        }
    }

    #[inline]
    pub fn cell_at(&self, x: f64, y: f64) -> Cell {
        self.index(x, y).map_or(Cell::OUTSIDE, |i| self.cells[i])
    }

    pub fn center(&self, i: usize) -> (f64, f64) {
        (
            self.x0 + ((i % self.nx) as f64 + 0.5) * CELL,
            self.y0 + ((i / self.nx) as f64 + 0.5) * CELL,
        )
    }

    /// The index of grid cell (`a`, `b`) (columns, rows), None beyond the grid.
    fn grid_index(&self, a: isize, b: isize) -> Option<usize> {
        (a >= 0 && b >= 0 && (a as usize) < self.nx && (b as usize) < self.ny)
            .then(|| b as usize * self.nx + a as usize)
    }

    /// The kind of grid cell (`a`, `b`): beyond the grid is outside, as [`World::cell_at`] has it.
    pub fn grid_kind(&self, a: isize, b: isize) -> Kind {
        self.grid_index(a, b)
            .map_or(Kind::Outside, |i| self.cells[i].kind)
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let (x, y) = ((i % self.nx) as isize, (i / self.nx) as isize);
        [(-1, 0), (1, 0), (0, -1), (0, 1)]
            .into_iter()
            .filter_map(move |(dx, dy)| self.grid_index(x + dx, y + dy))
    }

    /// Breadth-first distances (in metres, 4-connected steps) from `sources` through cells `pass` allows.
    fn bfs(
        &self,
        sources: impl Iterator<Item = usize>,
        pass: impl Fn(usize) -> bool,
        limit: f64,
    ) -> Vec<f32> {
        let mut dist = vec![f32::INFINITY; self.cells.len()];
        let mut queue = VecDeque::new();
        for s in sources {
            dist[s] = 0.0;
            queue.push_back(s);
        }
        let limit = limit as f32;
        while let Some(i) = queue.pop_front() {
            let d = dist[i] + CELL as f32;
            if d > limit {
                continue;
            }
            for n in self.neighbours(i) {
                if dist[n].is_infinite() && pass(n) {
                    dist[n] = d;
                    queue.push_back(n);
                }
            }
        }
        dist
    }

    fn fill_rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, mut f: impl FnMut(&mut Cell)) {
        for gy in 0..self.ny {
            let y = self.y0 + (gy as f64 + 0.5) * CELL;
            if y < y0 || y >= y1 {
                continue;
            }
            for gx in 0..self.nx {
                let x = self.x0 + (gx as f64 + 0.5) * CELL;
                if x >= x0 && x < x1 {
                    f(&mut self.cells[gy * self.nx + gx]);
                }
            }
        }
    }

    /// Windows, furniture, lamps, daylight and clearance, derived from rooms and walls alike for
    /// every world. `keep_free` marks cells (doors, the robot's path) that must stay walkable.
    fn finish(&mut self, keep_free: &[bool], layout: Option<Layout>, furnishing: Furnishing) {
        self.place_windows(furnishing.facade_windows);
        self.furnish(keep_free, layout, furnishing);
        self.place_lamps();
        self.lamp_light = (0..self.cells.len())
            .map(|i| {
                let c = self.cells[i];
                match (c.kind, self.rooms.get(c.room as usize)) {
                    (Kind::Free | Kind::Furniture, Some(room)) => {
                        let (x, y) = self.center(i);
                        [0.0, f64::from(CEILING) / 2.0, f64::from(CEILING)]
                            .map(|z| lamp_sum(&room.lamps, x, y, z))
                    }
                    _ => [0.0; 3],
                }
            })
            .collect();
        let windows = (0..self.cells.len()).filter(|&i| self.cells[i].kind == Kind::Window);
        let cells = &self.cells;
        let d = self.bfs(
            windows,
            |n| matches!(cells[n].kind, Kind::Free | Kind::Furniture),
            9.0,
        );
        self.daylight = d
            .iter()
            .map(|&d| if d.is_finite() { (-d / 3.0).exp() } else { 0.0 })
            .collect();
        self.sunlit = self.compute_sunlit();
        let obstacles = (0..self.cells.len()).filter(|&i| self.cells[i].kind != Kind::Free);
        let cells = &self.cells;
        self.clearance = self.bfs(obstacles, |n| cells[n].kind == Kind::Free, 3.0);
        for room in 0..self.rooms.len() {
            let open: Vec<u32> = (0..self.cells.len())
                .filter(|&i| {
                    self.cells[i].kind == Kind::Free
                        && self.cells[i].room as usize == room
                        && self.clearance[i] >= 0.5
                })
                .map(|i| i as u32)
                .collect();
            self.rooms[room].open_cells = open;
        }
        self.place_chairs(furnishing.chairs);
    }

    /// Exterior walls of rooms that have windows get a window every 2.1 m (1.3 m wide); with
    /// `facade_only`, only the walls of each room's facade (see [`World::facades`]).
    fn place_windows(&mut self, facade_only: bool) {
        let facades = if facade_only {
            self.facades()
        } else {
            vec![None; self.rooms.len()]
        };
        let mut windows: Vec<Vec<usize>> = vec![Vec::new(); self.rooms.len()];
        let mut exterior: Vec<Vec<usize>> = vec![Vec::new(); self.rooms.len()];
        for i in 0..self.cells.len() {
            if self.cells[i].kind != Kind::Wall {
                continue;
            }
            let room = self.cells[i].room as usize;
            let style = self.rooms.get(room).map_or(Style::Generic, |r| r.style);
            if !style.has_windows() {
                continue;
            }
            // Exterior: Outside within 2 cells, on one axis; u runs along the wall.
            let (x, y) = ((i % self.nx) as isize, (i / self.nx) as isize);
            let outside = |(dx, dy): (isize, isize)| {
                (1..=2).any(|k| self.grid_kind(x + dx * k, y + dy * k) == Kind::Outside)
            };
            let (cx, cy) = self.center(i);
            let u = if outside((0, 1)) || outside((0, -1)) {
                cx
            } else if outside((1, 0)) || outside((-1, 0)) {
                cy
            } else {
                continue;
            };
            if (u / 2.1).rem_euclid(1.0) >= 1.3 / 2.1 {
                continue;
            }
            exterior[room].push(i);
            // The facade's own wall: the outside beyond it, the room just inside it (not a side
            // wall running up to the facade's corner).
            let inside = |(dx, dy): (isize, isize)| self.grid_kind(x - dx, y - dy) == Kind::Free;
            if facades[room].is_none_or(|f| outside(f) && inside(f)) {
                windows[room].push(i);
            }
        }
        for (room, mut cells) in windows.into_iter().enumerate() {
            // A room whose facade has no exterior wall keeps the windows of its other walls.
            if cells.is_empty() {
                cells = std::mem::take(&mut exterior[room]);
            }
            for i in cells {
                self.cells[i].kind = Kind::Window;
            }
        }
    }

    /// Each room's facade: the outward axis direction opposite to where the room opens onto
    /// other rooms (its doorways, or the open side of an open-plan area), seen from the room's
    /// middle. None for a room that opens onto no other.
    fn facades(&self) -> Vec<Option<(isize, isize)>> {
        let n = self.rooms.len();
        let mut middle = vec![(0.0, 0.0, 0.0); n];
        let mut opening = vec![(0.0, 0.0, 0.0); n];
        for i in 0..self.cells.len() {
            let cell = self.cells[i];
            if cell.kind != Kind::Free || cell.room as usize >= n {
                continue;
            }
            let room = cell.room as usize;
            let (x, y) = self.center(i);
            let add = |acc: &mut (f64, f64, f64)| *acc = (acc.0 + x, acc.1 + y, acc.2 + 1.0);
            add(&mut middle[room]);
            if self
                .neighbours(i)
                .any(|nb| self.cells[nb].kind == Kind::Free && self.cells[nb].room != cell.room)
            {
                add(&mut opening[room]);
            }
        }
        middle
            .iter()
            .zip(&opening)
            .map(|(m, o)| {
                if o.2 == 0.0 {
                    return None;
                }
                let (dx, dy) = (o.0 / o.2 - m.0 / m.2, o.1 / o.2 - m.1 / m.2);
                let away = |d: f64| if d > 0.0 { -1 } else { 1 };
                Some(if dx.abs() > dy.abs() {
                    (away(dx), 0)
                } else {
                    (0, away(dy))
                })
            })
            .collect()
    }

    /// Furniture along the walls by room style, in 1.6 m segments chosen by a hash of room and place.
    fn furnish(&mut self, keep_free: &[bool], layout: Option<Layout>, furnishing: Furnishing) {
        let shared_furniture = furnishing.shared;
        let cells = &self.cells;
        let keep_sources = (0..cells.len()).filter(|&i| keep_free[i]);
        let near_keep = self.bfs(keep_sources, |_| true, 0.9);
        // Nearest wall cell for every free cell, by BFS through free cells.
        let mut from = vec![u32::MAX; cells.len()];
        let mut dist = vec![f32::INFINITY; cells.len()];
        let mut queue = VecDeque::new();
        for i in 0..cells.len() {
            if matches!(cells[i].kind, Kind::Wall | Kind::Window) {
                from[i] = i as u32;
                dist[i] = 0.0;
                queue.push_back(i);
            }
        }
        while let Some(i) = queue.pop_front() {
            let d = dist[i] + CELL as f32;
            if d > 1.3 {
                continue;
            }
            for n in self.neighbours(i) {
                if dist[n].is_infinite() && cells[n].kind == Kind::Free {
                    dist[n] = d;
                    from[n] = from[i];
                    queue.push_back(n);
                }
            }
        }
        let mut updates = Vec::new();
        for i in 0..cells.len() {
            let c = cells[i];
            if c.kind != Kind::Free || from[i] == u32::MAX || near_keep[i] < 0.75 {
                continue;
            }
            let Some(room) = self.rooms.get(c.room as usize) else {
                continue;
            };
            let (wx, wy) = self.center(from[i] as usize);
            let u = wx + wy;
            let segment = (u / 1.6).floor() as i64;
            let salt = 0xF0F0 ^ (from[i] as u64 / 97);
            let mut pick = lattice(segment, c.room as i64, salt);
            if let Some(l) = layout {
                if lattice(segment, c.room as i64, hash64(salt ^ l.seed ^ 0x5EA7)) < l.share {
                    pick = lattice(segment, c.room as i64, hash64(salt ^ l.seed));
                }
            }
            let shared = shared_furniture > 0.0
                && !matches!(room.style, Style::Toilet | Style::Stairs)
                && !(furnishing.printer_area_own && room.style == Style::Printer)
                && lattice(segment, c.room as i64, salt ^ 0x5A4E) < shared_furniture;
            let choice = match room.style {
                // What every room of an office building has along its walls.
                _ if shared => match pick {
                    p if p < 0.3 => Some(Furniture::Desk),
                    p if p < 0.55 => Some(Furniture::Shelf),
                    p if p < 0.75 => Some(Furniture::Cabinet),
                    _ => None,
                },
                Style::Office | Style::LargeOffice => match pick {
                    p if p < 0.45 => Some(Furniture::Desk),
                    p if p < 0.7 => Some(Furniture::Shelf),
                    p if p < 0.8 => Some(Furniture::Cabinet),
                    _ => None,
                },
                Style::Kitchen => match pick {
                    p if p < 0.55 => Some(Furniture::Counter),
                    p if p < 0.75 => Some(Furniture::Fridge),
                    _ => None,
                },
                Style::Printer => match pick {
                    p if p < 0.4 => Some(Furniture::Printer),
                    p if p < 0.75 => Some(Furniture::Shelf),
                    _ => None,
                },
                Style::Corridor => match pick {
                    p if p < 0.12 => Some(Furniture::Cabinet),
                    p if p < 0.2 => Some(Furniture::Bench),
                    _ => None,
                },
                Style::Toilet => match pick {
                    p if p < 0.5 => Some(Furniture::Stall),
                    p if p < 0.8 => Some(Furniture::Sink),
                    _ => None,
                },
                Style::Stairs => (pick < 0.7).then_some(Furniture::Step),
                Style::Generic => (pick < 0.3).then_some(Furniture::Cabinet),
            };
            let Some(kind) = choice else { continue };
            // Leave a gap between segments so pieces read as separate objects.
            let along = (u / 1.6).rem_euclid(1.0);
            if !(0.06..0.94).contains(&along) || f64::from(dist[i]) > kind.depth() {
                continue;
            }
            let height = match kind {
                // Stairs rise along the wall, one 0.17 m step per 0.3 m.
                Furniture::Step => 0.17 * (1 + ((along * 1.6) / 0.3) as i32) as f32,
                Furniture::Desk if (u / 0.8).rem_euclid(1.0) < 0.5 && f64::from(dist[i]) < 0.25 => {
                    1.05
                } // monitors
                // Shelves and cabinets of one kind differ in height from segment to segment,
                // as real ones do: a place's outline is its own, a room's average is not.
                k @ (Furniture::Shelf | Furniture::Cabinet)
                    if furnishing.height_variation > 0.0 =>
                {
                    let v = lattice(segment, c.room as i64, salt ^ 0x4E16) - 0.5;
                    (k.height() * (1.0 + furnishing.height_variation * v)).min(CEILING - 0.3)
                }
                k => k.height(),
            };
            updates.push((i, kind, height));
        }
        for (i, kind, height) in updates {
            let c = &mut self.cells[i];
            c.kind = Kind::Furniture;
            c.furniture = kind;
            c.height = height;
        }
    }

    /// Lamps on a 2.4 m grid (a line along corridors), on cells that belong to the room.
    fn place_lamps(&mut self) {
        for r in 0..self.rooms.len() {
            let mut bbox = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
            for i in 0..self.cells.len() {
                let c = self.cells[i];
                if c.room as usize == r && matches!(c.kind, Kind::Free | Kind::Furniture) {
                    let (x, y) = self.center(i);
                    bbox = [
                        bbox[0].min(x),
                        bbox[1].min(y),
                        bbox[2].max(x),
                        bbox[3].max(y),
                    ];
                }
            }
            if bbox[0] > bbox[2] {
                continue;
            }
            let spacing = 2.4;
            let mut lamps = Vec::new();
            let steps = |lo: f64, hi: f64| {
                let n = ((hi - lo) / spacing).floor().max(0.0) as usize + 1;
                let off = lo + (hi - lo - (n - 1) as f64 * spacing) / 2.0;
                (0..n).map(move |k| off + k as f64 * spacing)
            };
            for y in steps(bbox[1], bbox[3]) {
                for x in steps(bbox[0], bbox[2]) {
                    let c = self.cell_at(x, y);
                    if c.room as usize == r && matches!(c.kind, Kind::Free | Kind::Furniture) {
                        lamps.push([x, y]);
                    }
                }
            }
            self.rooms[r].lamps = lamps;
        }
    }

    /// Floor cells the fixed sun ([`FIXED_SUN`]) reaches through a window: where its beam's band
    /// of lit heights reaches the floor.
    fn compute_sunlit(&self) -> Vec<bool> {
        let (azimuth, elevation) = FIXED_SUN;
        self.sun_bands(azimuth.to_radians(), elevation.to_radians())
            .iter()
            .zip(&self.cells)
            .map(|(&[lo, hi], c)| c.kind == Kind::Free && lo <= 0.0 && 0.0 <= hi)
            .collect()
    }

    /// Where the sun's beam through the windows passes each cell, for the sun at `azimuth` and
    /// `elevation` (radians): the band of heights (m) it lights there, `[lo, hi]`, or an empty band
    /// (lo > hi). The floor is lit where the band reaches 0, a wall or piece of furniture where it
    /// spans the face's height; the beam through the window band 0.9..2.3 m falls as it goes in.
    pub fn sun_bands(&self, azimuth: f64, elevation: f64) -> Vec<[f32; 2]> {
        const NONE: [f32; 2] = [1.0, 0.0];
        let tan = elevation.tan().max(0.05);
        let (dx, dy) = (azimuth.cos(), azimuth.sin());
        let far = 2.3 / tan;
        (0..self.cells.len())
            .map(|i| {
                if !matches!(self.cells[i].kind, Kind::Free | Kind::Furniture) {
                    return NONE;
                }
                let (x, y) = self.center(i);
                let mut s = CELL;
                while s <= far {
                    match self.cell_at(x + dx * s, y + dy * s).kind {
                        Kind::Window => {
                            return [(0.9 - s * tan) as f32, (2.3 - s * tan) as f32];
                        }
                        Kind::Wall | Kind::Outside => return NONE,
                        _ => {}
                    }
                    s += CELL;
                }
                NONE
            })
            .collect()
    }

    /// A chair in front of a desk segment, nominally 0.5 m out from the desk, at a share `share`
    /// of them (the same desks every day).
    fn place_chairs(&mut self, share: f32) {
        let mut seen = std::collections::BTreeSet::new();
        for i in 0..self.cells.len() {
            let c = self.cells[i];
            if c.kind != Kind::Furniture || c.furniture != Furniture::Desk {
                continue;
            }
            let (x, y) = self.center(i);
            let key = ((x / 1.6).floor() as i64, (y / 1.6).floor() as i64);
            if !seen.insert(key) || lattice(key.0, key.1, 0xC4A1) >= share {
                continue;
            }
            // Step out of the desk towards open floor.
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let (px, py) = (x + dx * 0.9, y + dy * 0.9);
                if let Some(j) = self.index(px, py) {
                    if self.cells[j].kind == Kind::Free {
                        self.chairs.push([px, py]);
                        break;
                    }
                }
            }
        }
    }
}

fn tint_for(label: &str) -> [f32; 3] {
    let h = label.bytes().fold(0x51u64, |h, b| hash64(h ^ u64::from(b)));
    let f = |k: u32| 1.0 + ((h >> (k * 8)) & 0xFF) as f32 / 255.0 * 0.08 - 0.04;
    [f(0), f(1), f(2)]
}

fn new_room(label: &str) -> Room {
    Room {
        label: label.to_string(),
        style: Style::from_label(label),
        lamps: Vec::new(),
        tint: tint_for(label),
        open_cells: Vec::new(),
    }
}

/// A room of the built-in lab: its floor rectangle and the door or opening to the corridor.
#[derive(Debug, Clone)]
pub struct LabRoom {
    pub label: &'static str,
    pub rect: [f64; 4],
    /// Door rectangle (x0, y0, x1, y1) carved through the wall to the corridor.
    pub door: Option<[f64; 4]>,
}

impl LabRoom {
    pub fn door_center(&self) -> Option<(f64, f64)> {
        self.door
            .map(|d| ((d[0] + d[2]) / 2.0, (d[1] + d[3]) / 2.0))
    }
}

/// The built-in lab, modelled on COLD Freiburg part A: a 25 m corridor, five rooms to the north
/// (one- and two-person offices, a large office, a kitchen) and printer area, bathroom and stairs
/// area to the south. Metres, in the same frame as the real Freiburg trajectories (start at x=0.2).
pub fn freiburg_rooms() -> Vec<LabRoom> {
    let n = |x: f64, w: f64| Some([x - w / 2.0, 0.85, x + w / 2.0, 1.15]);
    let s = |x: f64, w: f64| Some([x - w / 2.0, -1.15, x + w / 2.0, -0.85]);
    vec![
        LabRoom {
            label: "CR-A",
            rect: [-1.0, -1.0, 24.0, 1.0],
            door: None,
        },
        LabRoom {
            label: "1PO-A",
            rect: [-1.0, 1.0, 3.0, 5.5],
            door: n(1.6, 0.95),
        },
        LabRoom {
            label: "2PO1-A",
            rect: [3.0, 1.0, 7.5, 5.5],
            door: n(5.1, 0.95),
        },
        LabRoom {
            label: "2PO2-A",
            rect: [7.5, 1.0, 12.0, 5.5],
            door: n(9.6, 0.95),
        },
        LabRoom {
            label: "LO-A",
            rect: [12.0, 1.0, 19.0, 6.0],
            door: n(15.4, 1.1),
        },
        LabRoom {
            label: "KT-A",
            rect: [19.0, 1.0, 24.0, 5.0],
            door: n(21.0, 0.95),
        },
        LabRoom {
            label: "PA-A",
            rect: [1.0, -5.0, 6.0, -1.0],
            door: s(3.5, 3.0),
        },
        LabRoom {
            label: "TL-A",
            rect: [6.0, -4.5, 9.0, -1.0],
            door: s(7.6, 0.9),
        },
        LabRoom {
            label: "ST-A",
            rect: [16.0, -6.0, 22.0, -1.0],
            door: s(19.0, 4.0),
        },
    ]
}

/// The sun's azimuth and elevation (degrees) when it does not move with the time of day: 35 degrees
/// high in the south-south-west.
pub const FIXED_SUN: (f64, f64) = (-100.0, 35.0);

/// How rooms are furnished: the chance per wall segment of the building's common furniture
/// instead of the room style's own, and how much shelves and cabinets vary in height (a share of
/// their height, either way half of it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Furnishing {
    pub shared: f32,
    pub height_variation: f32,
    /// The printer area keeps its printers and shelves, not the rooms' common pieces.
    pub printer_area_own: bool,
    /// Share of desks with a chair at them ([`Profile::chairs`](super::profile::Profile::chairs)).
    pub chairs: f32,
    /// Windows in the facade only ([`Profile::facade_windows`](super::profile::Profile::facade_windows)).
    pub facade_windows: bool,
}

/// Furniture drawn anew for one recording: each segment with chance `share`, by `seed`.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub seed: u64,
    pub share: f32,
}

/// Rasterises the built-in lab.
pub fn builtin_lab() -> World {
    builtin_lab_laid_out(None, Furnishing::default(), false)
}

/// The built-in lab with furniture rearranged per `layout`, furnished per `furnishing` (the
/// building's common furniture instead of the room style's, shelves of varied heights); `open_plan`
/// opens the printer and stairs areas onto the corridor along their whole width.
pub fn builtin_lab_laid_out(
    layout: Option<Layout>,
    furnishing: Furnishing,
    open_plan: bool,
) -> World {
    let mut rooms = freiburg_rooms();
    if open_plan {
        for r in &mut rooms {
            if let Some(door) = &mut r.door {
                if Style::from_label(r.label).open_to_corridor() {
                    door[0] = r.rect[0] + 0.15;
                    door[2] = r.rect[2] - 0.15;
                }
            }
        }
    }
    let mut w = World::empty(-2.0, -7.0, 25.0, 7.0);
    w.rooms = rooms.iter().map(|r| new_room(r.label)).collect();
    let half = 0.06;
    for (k, r) in rooms.iter().enumerate() {
        let [x0, y0, x1, y1] = r.rect;
        w.fill_rect(x0, y0, x1, y1, |c| {
            *c = Cell {
                kind: Kind::Free,
                room: k as u8,
                ..Cell::OUTSIDE
            }
        });
    }
    for (k, r) in rooms.iter().enumerate() {
        let [x0, y0, x1, y1] = r.rect;
        let wall = |c: &mut Cell| {
            *c = Cell {
                kind: Kind::Wall,
                room: k as u8,
                ..Cell::OUTSIDE
            }
        };
        w.fill_rect(x0 - half, y0 - half, x1 + half, y0 + half, wall);
        w.fill_rect(x0 - half, y1 - half, x1 + half, y1 + half, wall);
        w.fill_rect(x0 - half, y0 - half, x0 + half, y1 + half, wall);
        w.fill_rect(x1 - half, y0 - half, x1 + half, y1 + half, wall);
    }
    let mut keep = vec![false; w.cells.len()];
    for (k, r) in rooms.iter().enumerate() {
        if let Some([x0, y0, x1, y1]) = r.door {
            let nx = w.nx;
            let (ox, oy) = (w.x0, w.y0);
            for (i, cell) in w.cells.iter_mut().enumerate() {
                let (cx, cy) = (
                    ox + ((i % nx) as f64 + 0.5) * CELL,
                    oy + ((i / nx) as f64 + 0.5) * CELL,
                );
                if cx >= x0 && cx < x1 && cy >= y0 && cy < y1 {
                    // The corridor owns the doorway's corridor half.
                    let in_corridor = cy.abs() < 1.0;
                    *cell = Cell {
                        kind: Kind::Free,
                        room: if in_corridor { 0 } else { k as u8 },
                        ..Cell::OUTSIDE
                    };
                    keep[i] = true;
                }
            }
        }
    }
    // The robot's lane along the corridor stays clear of benches.
    for (i, k) in keep.iter_mut().enumerate() {
        let (x, y) = w.center(i);
        if y.abs() < 0.45 && (-1.0..24.0).contains(&x) {
            *k = true;
        }
    }
    w.finish(&keep, layout, furnishing);
    w
}

/// A labelled point of a real trajectory.
#[derive(Debug, Clone, Copy)]
pub struct PathPoint {
    pub x: f64,
    pub y: f64,
    pub room: usize,
}

/// Grows rooms around labelled trajectories: each cell within a room's reach of the path belongs to
/// the room of the nearest path point; walls separate rooms and close them off, except in doorways
/// where the path passes from one room to the next. `paths` are separate trajectories in one frame.
/// `open_plan`: the corridor, printer area and stairs area are one open space (no walls between
/// them), as in COLD Freiburg; otherwise every room is walled.
pub fn grown_world(
    labels: &[String],
    paths: &[Vec<PathPoint>],
    layout: Option<Layout>,
    open_plan: bool,
    furnishing: Furnishing,
) -> World {
    let all = paths.iter().flatten();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in all.clone() {
        x0 = x0.min(p.x);
        y0 = y0.min(p.y);
        x1 = x1.max(p.x);
        y1 = y1.max(p.y);
    }
    let margin = 3.2;
    let mut w = World::empty(x0 - margin, y0 - margin, x1 + margin, y1 + margin);
    w.rooms = labels.iter().map(|l| new_room(l)).collect();
    // Densify the paths so every cell they cross is a seed.
    let mut seeds: Vec<(usize, usize)> = Vec::new(); // (cell, room)
    let mut doors: Vec<(f64, f64)> = Vec::new();
    for path in paths {
        for pair in path.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let len = (b.x - a.x).hypot(b.y - a.y);
            let steps = (len / (CELL / 2.0)).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                let room = if t < 0.5 { a.room } else { b.room };
                if let Some(i) = w.index(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t) {
                    seeds.push((i, room));
                }
            }
            if a.room != b.room {
                doors.push(((a.x + b.x) / 2.0, (a.y + b.y) / 2.0));
            }
        }
        if let [p] = path.as_slice() {
            if let Some(i) = w.index(p.x, p.y) {
                seeds.push((i, p.room));
            }
        }
    }
    // Approximate nearest-seed labelling by breadth-first growth, bounded by each room's reach.
    let n = w.cells.len();
    let mut owner = vec![u32::MAX; n];
    let mut seed_xy = vec![(0.0, 0.0); n];
    let mut queue = VecDeque::new();
    for &(i, room) in &seeds {
        if owner[i] == u32::MAX {
            owner[i] = room as u32;
            seed_xy[i] = w.center(i);
            queue.push_back(i);
        }
    }
    let reach: Vec<f64> = w.rooms.iter().map(|r| r.style.reach()).collect();
    while let Some(i) = queue.pop_front() {
        let room = owner[i] as usize;
        let (sx, sy) = seed_xy[i];
        let nbrs: Vec<usize> = w.neighbours(i).collect();
        for nb in nbrs {
            if owner[nb] != u32::MAX {
                continue;
            }
            let (cx, cy) = w.center(nb);
            if (cx - sx).hypot(cy - sy) <= reach[room] {
                owner[nb] = room as u32;
                seed_xy[nb] = (sx, sy);
                queue.push_back(nb);
            }
        }
    }
    for (cell, &room) in w.cells.iter_mut().zip(&owner).take(n) {
        if room != u32::MAX {
            *cell = Cell {
                kind: Kind::Free,
                room: room as u8,
                ..Cell::OUTSIDE
            };
        }
    }
    // Cells near the path never become walls; cells near a room change become doorways.
    let path_cells = seeds.iter().map(|s| s.0);
    let near_path = w.bfs(path_cells, |_| true, 0.35);
    let door_cells: Vec<usize> = doors.iter().filter_map(|&(x, y)| w.index(x, y)).collect();
    let near_door = w.bfs(door_cells.into_iter(), |_| true, 0.6);
    let mut walls = Vec::new();
    for i in 0..n {
        if w.cells[i].kind != Kind::Free || near_path[i] <= 0.3 || near_door[i] <= 0.55 {
            continue;
        }
        let room = w.cells[i].room;
        let style = |r: u8| w.rooms.get(r as usize).map(|r| r.style);
        let open = |r: u8| open_plan && style(r).is_some_and(Style::open_to_corridor);
        let boundary = w.neighbours(i).any(|nb| {
            let other = w.cells[nb].room;
            w.cells[nb].kind == Kind::Outside || (other != room && !(open(room) && open(other)))
        }) || w.neighbours(i).count() < 4;
        if boundary {
            walls.push(i);
        }
    }
    for i in walls {
        w.cells[i].kind = Kind::Wall;
    }
    let keep: Vec<bool> = (0..n)
        .map(|i| near_path[i] <= 0.35 || near_door[i] <= 0.6)
        .collect();
    w.finish(&keep, layout, furnishing);
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_lab_has_nine_rooms_with_lamps_and_windows() {
        let w = builtin_lab();
        assert_eq!(w.rooms.len(), 9);
        assert!(
            w.rooms.iter().all(|r| !r.lamps.is_empty()),
            "a room without lamps"
        );
        assert!(w.cells.iter().any(|c| c.kind == Kind::Window));
        assert!(w
            .cells
            .iter()
            .any(|c| c.kind == Kind::Furniture && c.furniture == Furniture::Step));
        // Doors are open: the cell in each doorway is free.
        for r in freiburg_rooms() {
            if let Some((x, y)) = r.door_center() {
                assert_eq!(
                    w.cell_at(x, y).kind,
                    Kind::Free,
                    "door of {} closed",
                    r.label
                );
            }
        }
        assert!(w.sunlit.iter().any(|&s| s), "no sun patch anywhere");
    }
}
