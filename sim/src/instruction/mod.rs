//! English instructions written from the path itself: the rooms it passes in order, the
//! turns it makes relative to the robot's heading (from the start yaw, so a path that starts
//! behind the robot begins with "turn around"), landmarks passed and on which side, and a
//! stop condition that names the goal object and its room. [`styles`] writes the other ways
//! people ask (the goal alone, part of the route, a landmark, a casual register).

pub mod styles;

use crate::furnish::Object;
use crate::grid::Cell;
use crate::house::House;
use crate::rooms::RoomKind;
use navone_runtime::categories::category;
use navone_runtime::geometry::{wrap_angle, yaw_of_direction};
use rand::Rng;

/// Categories worth naming as landmarks or goals.
pub const LANDMARKS: &[u8] = &[
    3, 5, 7, 10, 11, 13, 14, 15, 18, 22, 23, 25, 26, 27, 28, 31, 33, 34, 35, 36, 37, 38, 19, 20, 21,
];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Dir {
    Left,
    Right,
}

impl Dir {
    fn word(self) -> &'static str {
        match self {
            Dir::Left => "left",
            Dir::Right => "right",
        }
    }
    fn of(angle: f64) -> Dir {
        if angle > 0.0 {
            Dir::Left
        } else {
            Dir::Right
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Event {
    /// Entering a room (the room that the path is in from here on).
    Enter(RoomKind),
    /// A turn of `angle` radians (positive: left).
    Turn(f64),
    /// Passing an object, on the given side.
    Pass(u8, Dir),
}

/// Everything the writer needs about one route, computed once and reused for every
/// instruction of a trajectory.
pub struct Route {
    start_turn: f64,
    start_room: RoomKind,
    /// Events with their arc position in cells.
    events: Vec<(f64, Event)>,
    goal_category: u8,
    goal_room: RoomKind,
    /// The goal is the only object of its category in the house (its name alone says it).
    goal_alone: bool,
}

/// Ramer–Douglas–Peucker simplification of a cell path; returns indices of kept points.
fn rdp(path: &[Cell], eps: f64) -> Vec<usize> {
    fn rec(path: &[Cell], lo: usize, hi: usize, eps: f64, keep: &mut Vec<usize>) {
        let (a, b) = (path[lo], path[hi]);
        let (dr, dc) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
        let len = dr.hypot(dc).max(1e-9);
        let (mut worst, mut at) = (0.0, lo);
        for (i, p) in path.iter().enumerate().take(hi).skip(lo + 1) {
            let d = ((p.0 - a.0) as f64 * dc - (p.1 - a.1) as f64 * dr).abs() / len;
            if d > worst {
                worst = d;
                at = i;
            }
        }
        if worst > eps {
            rec(path, lo, at, eps, keep);
            keep.push(at);
            rec(path, at, hi, eps, keep);
        }
    }
    let mut keep = vec![0];
    if path.len() > 1 {
        rec(path, 0, path.len() - 1, eps, &mut keep);
        keep.push(path.len() - 1);
    }
    keep
}

/// Yaw of the direction from cell `a` to cell `b` (rows are +Z, columns +X).
fn yaw(a: Cell, b: Cell) -> f64 {
    yaw_of_direction((b.1 - a.1) as f64, (b.0 - a.0) as f64)
}

/// The clause templates: `{r}` a room, `{o}` an object, `{d}` a direction, `{s}` a side.
mod templates {
    pub const TURN_AROUND: &[&str] = &[
        "turn around",
        "turn around to face the other way",
        "do a u-turn",
        "turn back",
    ];
    pub const FACE: &[&str] = &["turn {d}", "face {d}", "turn to your {d}", "turn {d} first"];
    pub const AHEAD: &[&str] = &[
        "walk forward",
        "go straight ahead",
        "head forward",
        "move ahead",
    ];
    pub const ALONG_HALL: &[&str] = &["walk down the {r}", "go along the {r}", "follow the {r}"];
    pub const EXIT: &[&str] = &[
        "exit the {r}",
        "leave the {r}",
        "walk out of the {r}",
        "head out of the {r}",
        "step out of the {r}",
    ];
    pub const ENTER_LAST: &[&str] = &[
        "enter the {r}",
        "walk into the {r}",
        "go into the {r}",
        "step into the {r}",
        "head into the {r}",
        "continue into the {r}",
    ];
    pub const INTO_HALL: &[&str] = &[
        "walk down the {r}",
        "go along the {r}",
        "follow the {r}",
        "go into the {r}",
    ];
    pub const THROUGH: &[&str] = &[
        "walk through the {r}",
        "go through the {r}",
        "pass through the {r}",
        "cross the {r}",
        "continue through the {r}",
    ];
    pub const TURN_INTO: &[&str] = &[
        "turn {d} into the {r}",
        "take a {d} into the {r}",
        "make a {d} and enter the {r}",
    ];
    pub const BEAR: &[&str] = &["bear {d}", "veer {d}", "curve slightly {d}"];
    pub const SHARP: &[&str] = &["make a sharp {d}", "turn sharply {d}"];
    pub const TURN: &[&str] = &["turn {d}", "make a {d}", "take a {d}", "go {d}"];
    pub const PASS: &[&str] = &[
        "walk past the {o}",
        "pass the {o}",
        "go by the {o}",
        "keep the {o} on your {s}",
        "pass the {o} on your {s}",
    ];
    pub const STOP: &[&str] = &[
        "stop next to the {o} in the {r}",
        "wait by the {o} in the {r}",
        "stop beside the {o} in the {r}",
        "stop in front of the {o} in the {r}",
        "your goal is the {o} in the {r}",
        "stop once you reach the {o} in the {r}",
        "halt near the {o} of the {r}",
        "wait in the {r} next to the {o}",
        "stop when you get to the {o} in the {r}",
    ];
}

/// Arc length (cells) at every point of a cell path.
fn arc_lengths(path: &[Cell]) -> Vec<f64> {
    let mut arc = vec![0.0f64; path.len()];
    for i in 1..path.len() {
        let (a, b) = (path[i - 1], path[i]);
        arc[i] = arc[i - 1] + ((b.0 - a.0) as f64).hypot((b.1 - a.1) as f64);
    }
    arc
}

/// The rooms a path is in, as runs `(room id, first index, last index)`; runs under 0.5 m
/// (clipping a door frame) are dropped and neighbours of one room merged.
fn room_runs(house: &House, rooms: &[i16], path: &[Cell], arc: &[f64]) -> Vec<(i16, usize, usize)> {
    let w = house.plan.width;
    let mut runs: Vec<(i16, usize, usize)> = Vec::new();
    for (i, &(r, c)) in path.iter().enumerate() {
        let id = rooms[(r * w + c) as usize];
        match runs.last_mut() {
            Some(last) if last.0 == id => last.2 = i,
            _ => runs.push((id, i, i)),
        }
    }
    runs.retain(|run| arc[run.2] - arc[run.1] >= 10.0 || run.1 == 0);
    runs.dedup_by(|b, a| {
        if a.0 == b.0 {
            a.2 = b.2;
            true
        } else {
            false
        }
    });
    runs
}

/// Turns at the corners of the simplified path, worth a word: quick jogs dropped, at least
/// 35°, away from both ends. `(arc position, angle)`.
fn turns(path: &[Cell], arc: &[f64], total: f64) -> Vec<(f64, f64)> {
    let corners = rdp(path, 6.0);
    let mut turns: Vec<(f64, f64)> = Vec::new();
    for k in 1..corners.len().saturating_sub(1) {
        let (a, b, c) = (path[corners[k - 1]], path[corners[k]], path[corners[k + 1]]);
        let t = wrap_angle(yaw(b, c) - yaw(a, b));
        let s = arc[corners[k]];
        match turns.last_mut() {
            Some(last) if s - last.0 < 20.0 && last.1.signum() == t.signum() => last.1 += t,
            _ => turns.push((s, t)),
        }
    }
    // A quick left-right jog (around a door frame) is not worth a word.
    let mut i = 0;
    while i + 1 < turns.len() {
        let (a, b) = (turns[i], turns[i + 1]);
        if b.0 - a.0 < 20.0 && a.1.signum() != b.1.signum() && a.1.abs() < 1.2 && b.1.abs() < 1.2 {
            turns.drain(i..i + 2);
        } else {
            i += 1;
        }
    }
    turns.retain(|t| t.1.abs() >= 35f64.to_radians() && t.0 > 8.0 && t.0 < total - 8.0);
    turns
}

/// Landmarks within 0.8 m of the path, away from both ends, one per category, with the
/// side they are passed on. `(arc position, category, side)`.
fn landmarks(house: &House, path: &[Cell], arc: &[f64], goal: &Object) -> Vec<(f64, u8, Dir)> {
    let total = *arc.last().unwrap_or(&0.0);
    let mut passed: Vec<(f64, u8, Dir)> = Vec::new();
    for o in house
        .objects
        .iter()
        .filter(|o| o.on_top_of.is_none() && o.id != goal.id)
    {
        if !LANDMARKS.contains(&o.category) {
            continue;
        }
        let (cr, cc) = o.rect.center();
        let best = path
            .iter()
            .enumerate()
            .map(|(i, p)| (o.rect.distance_to(p.0 as f64 + 0.5, p.1 as f64 + 0.5), i))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((d, i)) = best else { continue };
        if d > 16.0 || arc[i] < 20.0 || arc[i] > total - 30.0 {
            continue;
        }
        let (a, b) = (path[i.saturating_sub(5)], path[(i + 5).min(path.len() - 1)]);
        // Forward f = (dx, dz); its left is (fz, −fx).
        let (fx, fz) = ((b.1 - a.1) as f64, (b.0 - a.0) as f64);
        let (vx, vz) = (cc - path[i].1 as f64, cr - path[i].0 as f64);
        let side = if vx * fz - vz * fx > 0.0 {
            Dir::Left
        } else {
            Dir::Right
        };
        if !passed.iter().any(|p| p.1 == o.category) {
            passed.push((arc[i], o.category, side));
        }
    }
    passed
}

/// The words chosen for one instruction: one name per room kind for the whole of it
/// ("lounge" stays "lounge").
struct Words {
    names: Vec<usize>,
}

impl Words {
    fn new(rng: &mut impl Rng) -> Self {
        let names = RoomKind::ALL
            .iter()
            .map(|k| rng.random_range(0..k.spoken().len()))
            .collect();
        Self { names }
    }

    fn room(&self, k: RoomKind) -> String {
        let i = RoomKind::ALL.iter().position(|&a| a == k).unwrap_or(0);
        k.spoken()[self.names[i]].to_owned()
    }
}

fn object(rng: &mut impl Rng, c: u8) -> String {
    pick(rng, category(c).map(|c| c.spoken).unwrap_or(&["object"])).to_owned()
}

impl Route {
    /// Analyses a dense cell path (start first) in `house` with room ids per cell `rooms`.
    pub fn analyse(
        house: &House,
        rooms: &[i16],
        path: &[Cell],
        start_yaw: f64,
        goal: &Object,
    ) -> Route {
        let kind = |id: i16| house.plan.rooms[id as usize].kind;
        let arc = arc_lengths(path);
        let total = *arc.last().unwrap_or(&0.0);
        let runs = room_runs(house, rooms, path, &arc);
        let start_room = kind(runs.first().map(|r| r.0).unwrap_or(0).max(0));
        let mut events: Vec<(f64, Event)> = runs
            .iter()
            .skip(1)
            .filter(|r| r.0 >= 0)
            .map(|r| (arc[r.1], Event::Enter(kind(r.0))))
            .collect();
        events.extend(
            turns(path, &arc, total)
                .into_iter()
                .map(|(s, t)| (s, Event::Turn(t))),
        );
        let passed = landmarks(house, path, &arc, goal);
        events.extend(passed.into_iter().map(|(s, c, d)| (s, Event::Pass(c, d))));
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Initial heading: towards the point about 1 m along the path.
        let ahead = path
            .iter()
            .position(|&p| ((p.0 - path[0].0) as f64).hypot((p.1 - path[0].1) as f64) >= 20.0);
        let start_turn = ahead
            .map(|j| wrap_angle(yaw(path[0], path[j]) - start_yaw))
            .unwrap_or(0.0);
        Route {
            start_turn,
            start_room,
            events,
            goal_category: goal.category,
            goal_room: house.plan.rooms[goal.room].kind,
            goal_alone: house
                .objects
                .iter()
                .filter(|o| o.category == goal.category)
                .count()
                == 1,
        }
    }

    /// Writes one instruction. `detail` in 0..=2 decides how many landmarks and slight turns
    /// are spoken; the words and the order of clauses vary with `rng`.
    pub fn describe(&self, rng: &mut impl Rng, detail: u8) -> String {
        use templates::*;
        let words = Words::new(rng);
        let mut clauses: Vec<String> = Vec::new();
        clauses.extend(self.opening(rng));
        let enters: Vec<usize> = self
            .events
            .iter()
            .enumerate()
            .filter(|(_, e)| matches!(e.1, Event::Enter(_)))
            .map(|(i, _)| i)
            .collect();
        if !enters.is_empty() {
            let kinds = if self.start_room == RoomKind::Hallway {
                ALONG_HALL
            } else {
                EXIT
            };
            clauses.push(pick(rng, kinds).replace("{r}", &words.room(self.start_room)));
        }
        let last_enter = enters.last().copied();
        let mut skip_next_enter = false;
        for (i, (_, e)) in self.events.iter().enumerate() {
            let clause = match e {
                Event::Enter(_) if std::mem::take(&mut skip_next_enter) => None,
                Event::Enter(k) => {
                    let kinds = if Some(i) == last_enter {
                        ENTER_LAST
                    } else if *k == RoomKind::Hallway {
                        INTO_HALL
                    } else {
                        THROUGH
                    };
                    Some(pick(rng, kinds).replace("{r}", &words.room(*k)))
                }
                Event::Turn(t) => self.turn(rng, &words, i, *t, detail, &mut skip_next_enter),
                Event::Pass(c, side) => {
                    if detail == 0 || (detail == 1 && rng.random_bool(0.5)) {
                        None
                    } else {
                        let o = object(rng, *c);
                        let t = pick(rng, PASS);
                        Some(t.replace("{o}", &o).replace("{s}", side.word()))
                    }
                }
            };
            clauses.extend(clause);
        }
        let o = object(rng, self.goal_category);
        let r = words.room(self.goal_room);
        clauses.push(pick(rng, STOP).replace("{o}", &o).replace("{r}", &r));
        join(rng, &clauses)
    }

    /// The first clause: the turn from the robot's heading onto the path, if any.
    fn opening(&self, rng: &mut impl Rng) -> Option<String> {
        use templates::*;
        let a = self.start_turn.abs();
        if a > 135f64.to_radians() {
            Some(pick(rng, TURN_AROUND).into())
        } else if a > 45f64.to_radians() {
            let d = Dir::of(self.start_turn).word();
            Some(pick(rng, FACE).replace("{d}", d))
        } else if rng.random_bool(0.4) {
            Some(pick(rng, AHEAD).into())
        } else {
            None
        }
    }

    /// The clause of turn event `i` (angle `t`): slight turns only with detail, a turn right
    /// before a room entry often spoken together with it (which then skips the entry).
    fn turn(
        &self,
        rng: &mut impl Rng,
        words: &Words,
        i: usize,
        t: f64,
        detail: u8,
        skip_next_enter: &mut bool,
    ) -> Option<String> {
        use templates::*;
        let (d, a) = (Dir::of(t).word(), t.abs());
        if a < 60f64.to_radians() && detail == 0 {
            return None;
        }
        let s = self.events[i].0;
        if let Some((s2, Event::Enter(k))) = self.events.get(i + 1) {
            if s2 - s < 24.0 && a >= 60f64.to_radians() && rng.random_bool(0.6) {
                let r = words.room(*k);
                *skip_next_enter = true;
                return Some(pick(rng, TURN_INTO).replace("{d}", d).replace("{r}", &r));
            }
        }
        let kinds = if a < 60f64.to_radians() {
            BEAR
        } else if a > 135f64.to_radians() {
            SHARP
        } else {
            TURN
        };
        Some(pick(rng, kinds).replace("{d}", d))
    }

    /// Writes an instruction whose length is near R2R's (aiming at 18–40 words), trying more
    /// or less detail.
    pub fn write(&self, rng: &mut impl Rng) -> String {
        let mut detail = rng.random_range(0..=2u8);
        let mut text = self.describe(rng, detail);
        for _ in 0..3 {
            let n = text.split_whitespace().count();
            if n < 18 && detail < 2 {
                detail += 1;
            } else if n > 40 && detail > 0 {
                detail -= 1;
            } else {
                break;
            }
            text = self.describe(rng, detail);
        }
        text
    }
}

/// One of `items`, uniformly.
fn pick<T: Copy>(rng: &mut (impl Rng + ?Sized), items: &[T]) -> T {
    items[rng.random_range(0..items.len())]
}

/// Joins clauses into sentences of one to three clauses each.
fn join(rng: &mut impl Rng, clauses: &[String]) -> String {
    let mut out = String::new();
    let mut i = 0;
    while i < clauses.len() {
        let n = rng.random_range(1..=3).min(clauses.len() - i);
        let mut sentence = String::new();
        for (k, c) in clauses[i..i + n].iter().enumerate() {
            if k > 0 {
                sentence.push_str(pick(rng, &[", then ", " and ", ", ", " and then "]));
            } else if i > 0 && rng.random_bool(0.25) {
                sentence.push_str(pick(rng, &["then ", "next, ", "after that, "]));
            }
            sentence.push_str(c);
        }
        let mut chars = sentence.chars();
        if let Some(f) = chars.next() {
            if !out.is_empty() {
                out.push(' ');
            }
            out.extend(f.to_uppercase());
            out.push_str(chars.as_str());
            out.push('.');
        }
        i += n;
    }
    out
}
