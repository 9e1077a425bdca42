//! Safety of scenario input: the rule for a scenario's `name` (it becomes a
//! directory name), the flags that override a scenario's keys with their
//! exact types (`--seed`, `--steps`, `--snapshots`, `--scale`), the reference
//! table that `--set` checks keys against, the smallest `scale.agents` that
//! keeps a defense agent, and the clipping of echoed input in error messages.

use crate::scenario::Scenario;

/// Longest scenario `name`, in bytes (UTF-8).
pub const NAME_MAX_BYTES: usize = 100;

/// Longest quoted line of the input (the parser's snippet) in a message, in characters.
pub const QUOTE_MAX_CHARS: usize = 200;

/// Longest line of a message other than a quoted line, in characters.
const LINE_MAX_CHARS: usize = 1000;

/// Longest `backtick`-quoted key or value inside a message line, in characters.
const SPAN_MAX_CHARS: usize = 80;

/// The rule a scenario `name` must follow, as said in error messages.
pub const NAME_RULE: &str = "one plain file-name component of 1 to 100 bytes: no `/` or `\\`, not `.` or `..`, \
     no NUL or other control characters";

/// Checks that `name` is one plain file-name component (see [`NAME_RULE`]);
/// returns what is wrong with it.
pub fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("it is empty".into());
    }
    if name.len() > NAME_MAX_BYTES {
        return Err(format!("it has {} bytes", name.len()));
    }
    if name == "." || name == ".." {
        return Err(format!("`{name}` names a directory, not a new one"));
    }
    if let Some(c) = name.chars().find(|&c| c == '/' || c == '\\') {
        return Err(format!("it contains the separator `{c}`"));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(format!("it contains the control character {c:?}"));
    }
    // On platforms with drive prefixes or other special components, the path
    // library is the judge: the name must be exactly one normal component.
    let mut comps = std::path::Path::new(name).components();
    match (comps.next(), comps.next()) {
        (Some(std::path::Component::Normal(c)), None) if c == name => Ok(()),
        _ => Err("it is not a plain file name on this platform".into()),
    }
}

/// Overrides given by flags (`--seed`, `--steps`, `--snapshots`, `--scale`) and
/// `--set`. Flags are applied with their exact types to the deserialized
/// scenario, after `--set` and before validation, so a seed may use the whole
/// `u64` range and snapshots are checked against the overridden step count.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `--overlay FILE`s, merged over the scenario file in order before `--set`.
    pub overlays: Vec<std::path::PathBuf>,
    /// `--set key=value` overrides, in order.
    pub set: Vec<String>,
    /// `--seed`: the seed of the run.
    pub seed: Option<u64>,
    /// `--steps`: the step count. Without `--snapshots`, the file's snapshots
    /// after the last step are dropped (with a note).
    pub steps: Option<u32>,
    /// `--snapshots`: the snapshot steps, replacing the file's.
    pub snapshots: Option<Vec<u32>>,
    /// `--scale`: `scale.agents`.
    pub scale: Option<u64>,
}

impl Overrides {
    /// Overrides made of `--set` arguments only.
    pub fn from_set(set: &[String]) -> Self {
        Self { set: set.to_vec(), ..Self::default() }
    }

    /// Moves `seed=N` out of `--set` into [`Overrides::seed`], so `--set seed=N`
    /// takes the whole `u64` range too (TOML integers stop at 2^63 - 1).
    pub(crate) fn take_seed_sets(&mut self) {
        let mut kept = Vec::with_capacity(self.set.len());
        for arg in std::mem::take(&mut self.set) {
            match arg.split_once('=') {
                Some((k, v)) if k.trim() == "seed" && v.trim().parse::<u64>().is_ok() => {
                    self.seed = v.trim().parse().ok();
                }
                _ => kept.push(arg),
            }
        }
        self.set = kept;
    }

    /// Applies the flags to `sc`; returns the keys they set, each with its flag
    /// (for error messages), and notes for the user.
    pub(crate) fn apply_flags(&self, sc: &mut Scenario) -> (Vec<(String, &'static str)>, Vec<String>) {
        let mut keys = Vec::new();
        let mut notes = Vec::new();
        if let Some(s) = self.seed {
            sc.seed = s;
            keys.push(("seed".to_string(), "--seed"));
        }
        if let Some(s) = self.steps {
            sc.steps = s;
            keys.push(("steps".to_string(), "--steps"));
            if self.snapshots.is_none() {
                // A shorter run keeps the snapshots that fall inside it.
                let before = sc.output.snapshots.len();
                sc.output.snapshots.retain(|&x| x <= s);
                if sc.output.snapshots.len() < before {
                    notes.push(format!("--steps {s} drops the scenario's snapshots after step {s}"));
                }
            }
        }
        if let Some(list) = &self.snapshots {
            sc.output.snapshots = list.clone();
            keys.push(("output.snapshots".to_string(), "--snapshots"));
        }
        if let Some(n) = self.scale {
            sc.scale.agents = n;
            keys.push(("scale.agents".to_string(), "--scale"));
        }
        (keys, notes)
    }
}

/// The table `--set` checks keys against: the default scenario with every
/// optional key present (an absent `Option` field is no key in TOML).
pub(crate) fn reference_table() -> toml::Table {
    let mut sc = Scenario::default();
    // Every `Option` field of the scenario types, given a value of its type.
    sc.render.camera_center = Some(crate::params::Point::xy(0.0, 0.0));
    // A key left out of written scenarios at its default.
    sc.scale.threat_path = crate::scenario::ThreatPath::KeepGap;
    // The `[sensing]` table, left out of written scenarios at its defaults.
    sc.sensing.noise_sigma = 1.0;
    // `threats[g].key` overrides: each [[threats]] table has the keys of [threat].
    sc.threats = vec![sc.threat.clone()];
    // `obstacles[i].key` overrides: an [[obstacles]] table with every shape's key,
    // and the [obstacle] table, left out of written scenarios at its defaults.
    let p = crate::params::Point::xy(0.0, 0.0);
    sc.obstacles = vec![crate::params::ObstacleParams {
        center: Some(p),
        radius: Some(1.0),
        a: Some(p),
        b: Some(p),
        vertices: Some(vec![p]),
        min: Some(p),
        max: Some(p),
        ..Default::default()
    }];
    sc.obstacle.c1 += 1.0;
    // The [sensing] table, left out of written scenarios at its defaults.
    sc.sensing.line_of_sight = true;
    // `[network]` is left out of written scenarios while ideal.
    sc.network.loss = 0.5;
    toml::Table::try_from(sc).expect("the default scenario serializes to TOML")
}

/// Smallest `scale.agents` that leaves at least one defense agent after
/// scaling `sc` (unscaled), or `None` when no count does (no defense agents).
pub(crate) fn min_scale_agents(sc: &Scenario) -> Option<u64> {
    let c_max = sc.defense.counts.iter().copied().max().unwrap_or(0);
    if c_max == 0 {
        return None;
    }
    let n0 = (sc.n_defense() + sc.n_threat()) as f64;
    // The largest class rounds to 1 from c_max n / n0 >= 1/2; start just below
    // that estimate and step up to the first count that really works.
    let mut n = ((n0 / (2.0 * c_max as f64)).floor() as u64).saturating_sub(1).max(1);
    let defense_after = |n: u64| {
        let mut t = sc.clone();
        t.scale_to(n as usize);
        t.n_defense()
    };
    while defense_after(n) == 0 {
        n += 1;
    }
    Some(n)
}

/// Bounds the echo of the input in a parser's message: a quoted line of the
/// file (`12 | text`) longer than [`QUOTE_MAX_CHARS`] is cut to a window
/// about the column the caret line below it points at (with `…` where text
/// was cut and the column named); `backtick` spans over 80 characters and any
/// other line over 1,000 characters are cut too.
pub fn clip_message(msg: &str) -> String {
    let msg = humane(msg);
    let lines: Vec<&str> = msg.lines().collect();
    let mut out: Vec<String> = Vec::with_capacity(lines.len());
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        if let Some((prefix, text)) = split_quoted(line) {
            if text.chars().count() > QUOTE_MAX_CHARS {
                let caret = lines.get(i + 1).and_then(|l| split_caret(l));
                let col = caret.map_or(0, |(_, c)| c.chars().position(|ch| ch == '^').unwrap_or(0));
                let (a, b, total) = window(text, col);
                out.push(format!("{prefix}{}{}{}", ell(a > 0), slice(text, a, b), ell(b < total)));
                if let Some((cp, ctext)) = caret {
                    let cb = b.min(ctext.chars().count());
                    out.push(format!("{cp}{}{}", if a > 0 { " " } else { "" }, slice(ctext, a.min(cb), cb)));
                    i += 1;
                }
                out.push(format!(
                    "  (line of {total} characters cut to characters {}..{}; the error is at column {})",
                    a + 1,
                    b,
                    col + 1
                ));
                i += 1;
                continue;
            }
        }
        out.push(clip_line(line));
        i += 1;
    }
    out.join("\n")
}

/// The parser's words for the user: a type as what to write (`expected f32`
/// becomes `expected a number`), and an unknown key with the known key it
/// most likely meant (`did you mean `v_max`?`).
pub fn humane(msg: &str) -> String {
    let mut out = msg.to_string();
    for (rust, plain) in [
        ("f32", "a number"),
        ("f64", "a number"),
        ("u8", "a whole number of 0 or more"),
        ("u16", "a whole number of 0 or more"),
        ("u32", "a whole number of 0 or more"),
        ("u64", "a whole number of 0 or more"),
        ("usize", "a whole number of 0 or more"),
        ("i32", "a whole number"),
        ("i64", "a whole number"),
        ("a boolean", "true or false"),
    ] {
        for end in [",", "\n", ")", ""] {
            let from = format!("expected {rust}{end}");
            if end.is_empty() {
                if out.ends_with(&format!("expected {rust}")) {
                    let cut = out.len() - from.len();
                    out = format!("{}expected {plain}", &out[..cut]);
                }
            } else {
                out = out.replace(&from, &format!("expected {plain}{end}"));
            }
        }
    }
    suggest_in(&out)
}

/// Appends "did you mean `k`?" to a line `unknown field `x`, expected one of `a`, `b`` (the
/// parser's) or `unknown key `x`; known keys here: a, b` (`--set`'s) when a known key is close.
fn suggest_in(msg: &str) -> String {
    let lines: Vec<String> = msg
        .lines()
        .map(|line| {
            let (marker, list_from) = if let Some(i) = line.find("unknown field `") {
                (i + "unknown field `".len(), line.find("expected one of ").map(|j| j + "expected one of ".len()))
            } else if let Some(i) = line.find("unknown key `") {
                (i + "unknown key `".len(), line.find("known keys here: ").map(|j| j + "known keys here: ".len()))
            } else {
                return line.to_string();
            };
            let Some(from) = list_from else { return line.to_string() };
            let Some(end) = line[marker..].find('`') else { return line.to_string() };
            let typed = &line[marker..marker + end];
            let known: Vec<&str> =
                line[from..].split(',').map(|k| k.trim().trim_matches('`')).filter(|k| !k.is_empty()).collect();
            match closest(typed, &known) {
                Some(k) => format!("{line}; did you mean `{k}`?"),
                None => line.to_string(),
            }
        })
        .collect();
    lines.join("\n")
}

/// The known key closest to `typed` by edit distance, if it is close: at most
/// 2 edits, and fewer than half the typed key's length (so `a` suggests nothing).
pub fn closest<'a>(typed: &str, known: &[&'a str]) -> Option<&'a str> {
    let typed_l = typed.to_lowercase();
    known
        .iter()
        .map(|k| (edit_distance(&typed_l, &k.to_lowercase()), *k))
        .filter(|&(d, _)| d <= 2 && 2 * d < typed.chars().count())
        .min_by_key(|&(d, _)| d)
        .map(|(_, k)| k)
}

/// Levenshtein distance, counting a swap of two neighbouring characters as one edit.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1).min(d[i][j - 1] + 1).min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// Cuts one line of a message: long `backtick` spans, then the line itself.
pub fn clip_line(line: &str) -> String {
    let mut s = String::new();
    for (k, part) in line.split('`').enumerate() {
        if k > 0 {
            s.push('`');
        }
        let n = part.chars().count();
        if k % 2 == 1 && n > SPAN_MAX_CHARS {
            s.push_str(&slice(part, 0, SPAN_MAX_CHARS));
            s.push_str(&format!("… ({n} characters)"));
        } else {
            s.push_str(part);
        }
    }
    let n = s.chars().count();
    if n > LINE_MAX_CHARS {
        format!("{}… ({n} characters)", slice(&s, 0, LINE_MAX_CHARS))
    } else {
        s
    }
}

/// A parser's quoted source line `  12 | text`: (prefix with the bar, text).
fn split_quoted(line: &str) -> Option<(&str, &str)> {
    let bar = line.find(" | ")?;
    let num = line[..bar].trim();
    (!num.is_empty() && num.bytes().all(|b| b.is_ascii_digit())).then(|| line.split_at(bar + 3))
}

/// A parser's caret line `   | ^^^`: (prefix with the bar, the rest).
fn split_caret(line: &str) -> Option<(&str, &str)> {
    let bar = line.find("| ")?;
    (line[..bar].trim().is_empty() && line[bar + 2..].contains('^')).then(|| line.split_at(bar + 2))
}

/// Window of [`QUOTE_MAX_CHARS`] characters of `text` about column `col`: (start, end, length).
fn window(text: &str, col: usize) -> (usize, usize, usize) {
    let total = text.chars().count();
    let a = col.saturating_sub(QUOTE_MAX_CHARS / 2).min(total.saturating_sub(QUOTE_MAX_CHARS));
    (a, (a + QUOTE_MAX_CHARS).min(total), total)
}

/// Characters `a..b` of `s`.
fn slice(s: &str, a: usize, b: usize) -> String {
    s.chars().skip(a).take(b.saturating_sub(a)).collect()
}

fn ell(cut: bool) -> &'static str {
    if cut {
        "…"
    } else {
        ""
    }
}

/// A name as shown in a message: quoted with escapes, cut to 80 characters.
pub(crate) fn show_name(name: &str) -> String {
    let q = format!("{name:?}");
    if q.chars().count() > SPAN_MAX_CHARS {
        format!("{}… ({} bytes)", slice(&q, 0, SPAN_MAX_CHARS), name.len())
    } else {
        q
    }
}

/// Most grid cells a neighbour query's radius may span (the cell edge times
/// this bounds every query radius). A query visits up to `(2 R / cell + 1)^2`
/// cells when the agents are too spread out for the dense table, so an
/// unbounded ratio can stall a step; 32 allows at most 65^2 cells, and the
/// paper's radii use about 7 (`rho_threat` 90 over the 13.2 default cell).
pub const MAX_QUERY_CELLS: f32 = 32.0;

/// The largest radius a neighbour query of `sc` uses on the grid, with its
/// key: perception radii and detection radii of the classes present, the
/// threat's range, and the barrier's repulsion cut-off (adaptive model).
pub(crate) fn widest_query(sc: &Scenario) -> (String, f32) {
    use crate::params::{DefenseModel, NUM_CLASSES};
    let d = &sc.defense;
    let mut best = (String::from("defense.safety_radius"), 0.0f32);
    let mut consider = |key: String, r: f32| {
        if r > best.1 {
            best = (key, r);
        }
    };
    let adaptive = sc.model == DefenseModel::Adaptive;
    for k in (0..NUM_CLASSES).filter(|&k| d.counts[k] > 0) {
        consider(format!("defense.safety_radius[{k}]"), d.perception_radius(k));
        if adaptive {
            consider(format!("response.rho_threat[{k}]"), sc.response.rho_threat[k]);
        }
    }
    for (g, t) in sc.threat_groups().iter().enumerate().filter(|(_, t)| t.count > 0) {
        consider(format!("{}.r", sc.threat_key(g)), t.r);
    }
    if adaptive {
        consider("response.repel_cutoff".into(), sc.response.repel_cutoff);
    }
    best
}
