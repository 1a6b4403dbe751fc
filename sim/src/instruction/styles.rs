//! The ways people ask a robot to go somewhere, beyond R2R's full route description: the goal
//! alone in four shapes (imperative, polite, a bare noun phrase, a question), part of the
//! route (the first room, then the goal), a landmark then the goal, and a casual register
//! (lower case, contractions, fillers, a typo now and then) over one of those. Each names
//! the goal by its category and its room's kind, a pair the episode sampler keeps unique in
//! the house ([`crate::episodes::identifiable`]), or by its category alone when no other
//! object in the house has it, so the words used pick out exactly the goal.

use super::{object, pick, templates, Event, Route, Words};
use crate::rooms::RoomKind;
use rand::Rng;

/// One style of instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Style {
    /// R2R's full route description.
    Route,
    GoalImperative,
    GoalPolite,
    GoalNoun,
    GoalQuestion,
    /// The first room, then the goal.
    Partial,
    /// A landmark passed on the way, then the goal.
    Landmark,
    /// Lower case, contractions, fillers, now and then a typo, over a route, a partial route
    /// or a goal request.
    Casual,
}

/// Each style's share of a mixed dataset's instructions (they sum to 1).
pub const SHARES: [(Style, f64); 8] = [
    (Style::Route, 0.40),
    (Style::GoalImperative, 0.075),
    (Style::GoalPolite, 0.075),
    (Style::GoalNoun, 0.075),
    (Style::GoalQuestion, 0.075),
    (Style::Partial, 0.10),
    (Style::Landmark, 0.10),
    (Style::Casual, 0.10),
];

impl Style {
    pub const ALL: [Style; 8] = [
        Style::Route,
        Style::GoalImperative,
        Style::GoalPolite,
        Style::GoalNoun,
        Style::GoalQuestion,
        Style::Partial,
        Style::Landmark,
        Style::Casual,
    ];

    /// The name in episode files (`instruction.style`) and reports.
    pub fn name(self) -> &'static str {
        match self {
            Style::Route => "route",
            Style::GoalImperative => "goal_imperative",
            Style::GoalPolite => "goal_polite",
            Style::GoalNoun => "goal_noun",
            Style::GoalQuestion => "goal_question",
            Style::Partial => "partial",
            Style::Landmark => "landmark",
            Style::Casual => "casual",
        }
    }

    /// Whether the instruction names only the goal.
    pub fn goal_only(self) -> bool {
        matches!(
            self,
            Style::GoalImperative | Style::GoalPolite | Style::GoalNoun | Style::GoalQuestion
        )
    }

    fn draw(rng: &mut impl Rng) -> Style {
        let mut u: f64 = rng.random();
        for (s, share) in SHARES {
            if u < share {
                return s;
            }
            u -= share;
        }
        Style::Route
    }
}

/// Which styles a dataset's instructions come in.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum StyleMix {
    /// R2R's full route descriptions only (what the first checkpoint was trained on).
    Route,
    /// Every style, in the shares of [`SHARES`] (the default dataset).
    #[default]
    Mixed,
}

/// The words that name the goal: its category's and, when spoken, its room's.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GoalWords {
    pub object: String,
    pub room: Option<String>,
}

/// A written instruction, its style and (except for full routes, which the path itself
/// disambiguates) the words that name its goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    pub text: String,
    pub style: Style,
    pub goal: Option<GoalWords>,
}

mod shapes {
    /// `{o}` the goal object, `{r}` its room; `{or}` is "the {o} in the {r}" or, when the
    /// object's name alone singles it out, sometimes just "the {o}".
    pub const IMPERATIVE: &[&str] = &[
        "go to {or}",
        "take me to {or}",
        "find {or}",
        "head to {or}",
        "navigate to {or}",
        "bring me to {or}",
    ];
    pub const POLITE: &[&str] = &[
        "please go to {or}",
        "could you take me to {or}, please",
        "please take me to {or}",
        "i'd like to go to {or}, please",
        "{or}, please",
    ];
    pub const NOUN: &[&str] = &["{or}", "{or} please", "to {or}"];
    /// The room's name before the object's, as people type it: `{ro}` is "{r} {o}".
    pub const COMPACT: &[&str] = &["{ro} please", "{ro}", "{ro}, please"];
    pub const QUESTION: &[&str] = &[
        "can you take me to {or}?",
        "could you go to {or}?",
        "would you bring me to {or}?",
        "can you find {or}?",
    ];
    pub const TO_GOAL: &[&str] = &["go to {or}", "stop at {or}", "find {or}", "head to {or}"];
    pub const LANDMARK: &[&str] = &[
        "go past the {l} and stop at {or}",
        "walk past the {l}, then stop by {or}",
        "head past the {l} to {or}",
        "pass the {l} and find {or}",
    ];
    pub const FILLERS: &[&str] = &["ok so ", "um, ", "alright, ", "hey, ", "so ", "uh "];
    pub const CONTRACTIONS: &[(&str, &str)] = &[
        ("you are", "you're"),
        ("do not", "don't"),
        ("i would", "i'd"),
        ("let us", "let's"),
        ("that is", "that's"),
        ("going to", "gonna"),
    ];
}

impl Route {
    /// Writes one instruction: a full route description for [`StyleMix::Route`] (drawing
    /// exactly what [`Route::write`] draws, so such datasets stay as they were), else a style
    /// drawn by [`SHARES`].
    pub fn write_in(&self, rng: &mut impl Rng, mix: StyleMix) -> Written {
        let style = match mix {
            StyleMix::Route => Style::Route,
            StyleMix::Mixed => Style::draw(rng),
        };
        self.write_style(rng, style)
    }

    /// Writes one instruction in `style` (a landmark-led one without a landmark on the way
    /// becomes a partial route; a partial route that starts in the goal's room, a goal
    /// request).
    pub fn write_style(&self, rng: &mut impl Rng, style: Style) -> Written {
        match style {
            Style::Route => Written {
                text: self.write(rng),
                style,
                goal: None,
            },
            Style::Casual => self.casual(rng),
            Style::GoalImperative => self.goal_request(rng, style, shapes::IMPERATIVE),
            Style::GoalPolite => self.goal_request(rng, style, shapes::POLITE),
            Style::GoalNoun => self.goal_request(rng, style, shapes::NOUN),
            Style::GoalQuestion => self.goal_request(rng, style, shapes::QUESTION),
            Style::Partial if self.start_room == self.goal_room => {
                self.write_style(rng, Style::GoalImperative)
            }
            Style::Partial => self.partial(rng),
            Style::Landmark => match self.landmark() {
                Some(l) => self.via_landmark(rng, l),
                None => self.write_style(rng, Style::Partial),
            },
        }
    }

    /// A goal request in one of `shapes`; a noun phrase or polite request is a third of the
    /// time the compact "bedroom wardrobe please".
    fn goal_request(&self, rng: &mut impl Rng, style: Style, shapes: &[&str]) -> Written {
        let words = Words::new(rng);
        let compact = matches!(style, Style::GoalNoun | Style::GoalPolite) && rng.random_bool(0.33);
        if compact {
            let (o, r) = (object(rng, self.goal_category), words.room(self.goal_room));
            let text = pick(rng, shapes::COMPACT).replace("{ro}", &format!("{r} {o}"));
            let goal = GoalWords {
                object: o,
                room: Some(r),
            };
            return Written {
                text: sentence(&text),
                style,
                goal: Some(goal),
            };
        }
        let (or, goal) = self.goal_phrase(rng, &words);
        Written {
            text: sentence(&pick(rng, shapes).replace("{or}", &or)),
            style,
            goal: Some(goal),
        }
    }

    /// "the {o} in the {r}", or "the {o}" (half the time) when no other object has its name.
    fn goal_phrase(&self, rng: &mut impl Rng, words: &Words) -> (String, GoalWords) {
        let o = object(rng, self.goal_category);
        if self.goal_alone && rng.random_bool(0.5) {
            let goal = GoalWords {
                object: o.clone(),
                room: None,
            };
            return (format!("the {o}"), goal);
        }
        let r = words.room(self.goal_room);
        let phrase = format!("the {o} in the {r}");
        (
            phrase,
            GoalWords {
                object: o,
                room: Some(r),
            },
        )
    }

    fn partial(&self, rng: &mut impl Rng) -> Written {
        let words = &Words::new(rng);
        let leave = match self.start_room {
            RoomKind::Hallway => templates::ALONG_HALL,
            _ => templates::EXIT,
        };
        let first = pick(rng, leave).replace("{r}", &words.room(self.start_room));
        let (or, goal) = self.goal_phrase(rng, words);
        let then = pick(rng, shapes::TO_GOAL).replace("{or}", &or);
        let joint = pick(rng, &[" and ", ", then ", " and then "]);
        Written {
            text: sentence(&format!("{first}{joint}{then}")),
            style: Style::Partial,
            goal: Some(goal),
        }
    }

    /// The first object passed on the way.
    fn landmark(&self) -> Option<u8> {
        self.events.iter().find_map(|(_, e)| match e {
            Event::Pass(c, _) => Some(*c),
            _ => None,
        })
    }

    fn via_landmark(&self, rng: &mut impl Rng, l: u8) -> Written {
        let words = Words::new(rng);
        let (or, goal) = self.goal_phrase(rng, &words);
        let text = pick(rng, shapes::LANDMARK)
            .replace("{l}", &object(rng, l))
            .replace("{or}", &or);
        Written {
            text: sentence(&text),
            style: Style::Landmark,
            goal: Some(goal),
        }
    }

    /// A route, a partial route or a goal request, as people type it.
    fn casual(&self, rng: &mut impl Rng) -> Written {
        let base = pick(rng, &[Style::Route, Style::Partial, Style::GoalImperative]);
        let w = self.write_style(rng, base);
        let mut text = w.text.to_lowercase();
        for (long, short) in shapes::CONTRACTIONS {
            text = text.replace(long, short);
        }
        let text = text.trim_end_matches(['.', '?']).replace(". ", ", ");
        let mut text = format!(
            "{}{text}",
            match rng.random_bool(0.5) {
                true => pick(rng, shapes::FILLERS),
                false => "",
            }
        );
        if rng.random_bool(0.3) {
            text = typo(rng, &text, self.goal_category);
        }
        Written {
            text,
            style: Style::Casual,
            goal: w.goal,
        }
    }
}

/// Upper-cases the first letter and ends with a full stop (unless a question).
fn sentence(s: &str) -> String {
    let mut chars = s.chars();
    let mut out: String = chars
        .next()
        .map(|c| c.to_uppercase().collect())
        .unwrap_or_default();
    out.push_str(chars.as_str());
    if !out.ends_with('?') {
        out.push('.');
    }
    out
}

/// Swaps two inner letters of one long word that is no part of a name of the goal's category
/// or of any room, so the goal stays named as it was.
fn typo(rng: &mut impl Rng, text: &str, goal_category: u8) -> String {
    let names = navone_runtime::categories::category(goal_category)
        .map(|c| c.spoken)
        .unwrap_or(&[]);
    let rooms = RoomKind::ALL.iter().flat_map(|k| k.spoken().iter());
    let named: Vec<&str> = names
        .iter()
        .chain(rooms)
        .flat_map(|n| n.split(' '))
        .collect();
    let protected = |w: &str| named.iter().any(|n| w.trim_matches(',') == *n);
    let words: Vec<&str> = text.split(' ').collect();
    let candidates: Vec<usize> = (0..words.len())
        .filter(|&i| words[i].len() >= 5 && words[i].chars().all(|c| c.is_ascii_lowercase()))
        .filter(|&i| !protected(words[i]))
        .collect();
    let Some(&i) = candidates.get(rng.random_range(0..candidates.len().max(1))) else {
        return text.to_string();
    };
    let mut b = words[i].as_bytes().to_vec();
    let k = rng.random_range(1..b.len() - 2);
    b.swap(k, k + 1);
    let swapped = String::from_utf8(b).unwrap_or_else(|_| words[i].to_string());
    let mut out: Vec<String> = words.iter().map(|w| w.to_string()).collect();
    out[i] = swapped;
    out.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episodes::sample;
    use crate::grid::Clearance;
    use crate::house::House;
    use navone_runtime::categories::category;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Routes of a few generated houses, with their houses.
    fn routes() -> Vec<(House, Vec<(Route, usize)>)> {
        (0..4)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(100 + i);
                let house = House::generate(&mut rng, "h");
                let raster = house.rasterize();
                let clear = Clearance::of(&raster.map);
                let trajs = sample(&mut rng, &house, &raster.rooms, &clear, 12);
                let routes = trajs
                    .iter()
                    .map(|t| {
                        let goal = &house.objects[t.goal.object];
                        let r = Route::analyse(&house, &raster.rooms, &t.dense, t.yaw, goal);
                        (r, t.goal.object)
                    })
                    .collect();
                (house, routes)
            })
            .collect()
    }

    #[test]
    fn styles_are_drawn_in_their_documented_shares() {
        assert!((SHARES.iter().map(|s| s.1).sum::<f64>() - 1.0).abs() < 1e-12);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let mut counts = std::collections::BTreeMap::new();
        for _ in 0..n {
            *counts.entry(Style::draw(&mut rng)).or_insert(0usize) += 1;
        }
        for (style, share) in SHARES {
            let got = counts[&style] as f64 / n as f64;
            assert!(
                (got - share).abs() < 0.01,
                "{}: {got:.3} against {share}",
                style.name()
            );
        }
        // A route-only mix draws nothing for the style: its datasets stay as they were.
        let (_, routes) = &routes()[0];
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(1), ChaCha8Rng::seed_from_u64(1));
        assert_eq!(
            routes[0].0.write_in(&mut a, StyleMix::Route).text,
            routes[0].0.write(&mut b)
        );
    }

    #[test]
    fn every_style_names_its_goal_and_nothing_else_in_the_house() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut seen = std::collections::BTreeSet::new();
        for (house, routes) in routes() {
            for (route, goal) in &routes {
                for style in Style::ALL.into_iter().filter(|&s| s != Style::Route) {
                    for _ in 0..3 {
                        let w = route.write_style(&mut rng, style);
                        seen.insert(w.style);
                        let Some(words) = &w.goal else {
                            // A casual full route: the path names the goal.
                            assert_eq!((w.style, style), (Style::Casual, Style::Casual));
                            continue;
                        };
                        let text = w.text.to_lowercase();
                        assert!(text.contains(&words.object), "{words:?}: {}", w.text);
                        let matching: Vec<usize> = house
                            .objects
                            .iter()
                            .filter(|o| {
                                category(o.category)
                                    .is_some_and(|c| c.spoken.contains(&words.object.as_str()))
                            })
                            .filter(|o| {
                                words.room.as_ref().is_none_or(|r| {
                                    assert!(text.contains(r.as_str()), "{r}: {}", w.text);
                                    house.plan.rooms[o.room].kind.spoken().contains(&r.as_str())
                                })
                            })
                            .map(|o| o.id)
                            .collect();
                        assert_eq!(
                            matching,
                            [house.objects[*goal].id],
                            "{}: {}",
                            style.name(),
                            w.text
                        );
                    }
                }
            }
        }
        assert!(seen.len() >= 7, "styles written: {seen:?}");
    }
}
