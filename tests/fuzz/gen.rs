//! The fuzz harness's seeded generator: a SplitMix64 stream, the leaf keys
//! of a resolved scenario, mutations of one key (wrong type, NaN, ±inf, 0,
//! negative, huge, empty and over-long arrays, unknown and duplicate keys),
//! and generated flag combinations.

use toml::{Table, Value};

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, seeded, good enough to pick cases.
pub struct Rng(u64);

impl Rng {
    /// A stream from `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }

    /// One item of `items`.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// One step of a key path.
#[derive(Clone, Debug)]
pub enum Seg {
    /// A table key.
    Key(String),
    /// An array index.
    Index(usize),
}

/// The `--set` spelling of a key path: `defense.safety_radius[1]`.
pub fn dotted(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Every key path of `table` whose value is not a table: scalars, arrays and
/// (recursively) array items.
pub fn leaves(table: &Table) -> Vec<Vec<Seg>> {
    fn walk(v: &Value, path: Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
        match v {
            Value::Table(t) => {
                for (k, v) in t {
                    let mut p = path.clone();
                    p.push(Seg::Key(k.clone()));
                    walk(v, p, out);
                }
            }
            Value::Array(a) => {
                out.push(path.clone());
                for (i, v) in a.iter().enumerate() {
                    let mut p = path.clone();
                    p.push(Seg::Index(i));
                    walk(v, p, out);
                }
            }
            _ => out.push(path),
        }
    }
    let mut out = Vec::new();
    walk(&Value::Table(table.clone()), Vec::new(), &mut out);
    out
}

/// The value at `path` (mutable), if it exists.
fn slot<'a>(table: &'a mut Table, path: &[Seg]) -> Option<&'a mut Value> {
    let (first, rest) = path.split_first()?;
    let Seg::Key(k) = first else { return None };
    let mut v = table.get_mut(k)?;
    for seg in rest {
        v = match seg {
            Seg::Key(k) => v.as_table_mut()?.get_mut(k)?,
            Seg::Index(i) => v.as_array_mut()?.get_mut(*i)?,
        };
    }
    Some(v)
}

/// A bad or extreme value for a key whose current value is `old`.
pub fn bad_value(rng: &mut Rng, old: &Value) -> Value {
    let f = |x: f64| Value::Float(x);
    let i = |x: i64| Value::Integer(x);
    match rng.below(24) {
        0 => Value::String("x".into()),
        1 => Value::Boolean(true),
        2 => Value::Table(Table::new()),
        3 => Value::Array(vec![old.clone()]),
        4 => f(f64::NAN),
        5 => f(f64::INFINITY),
        6 => f(f64::NEG_INFINITY),
        7 => i(0),
        8 => f(0.0),
        9 => i(-1),
        10 => f(-1e30),
        11 => f(1e30),
        12 => f(1e39), // beyond f32: deserializes to inf
        13 => i(4_294_967_296),
        14 => i(i64::MAX),
        15 => i(i64::MIN),
        16 => f(1e-45),
        17 => Value::Array(Vec::new()),
        18 => Value::Array(vec![f(1.0); 1 + rng.below(1000)]),
        19 => match old {
            // One item too many.
            Value::Array(a) => Value::Array(a.iter().cloned().chain(a.first().cloned()).collect()),
            _ => f(0.5),
        },
        20 => i(1 + rng.below(200_000_000) as i64),
        // Small and large positive values, in range for many keys (cell sizes, radii).
        21 => f(*rng.pick(&[0.1, 0.5, 2.0])),
        22 => f(*rng.pick(&[1e3, 1e4, 9e5])),
        _ => f((rng.below(2001) as f64 - 1000.0) / 7.0),
    }
}

/// A value of the same type as `old`, scaled by a power of ten or moved by a
/// little: mostly still in range, so that it passes validation and exercises
/// the extremes the checks allow.
pub fn near_value(rng: &mut Rng, old: &Value) -> Value {
    let k = rng.below(13) as i32 - 6;
    let factor = 10f64.powi(k);
    match old {
        Value::Float(x) => Value::Float(match rng.below(4) {
            0 => x * factor,
            1 => -x,
            2 => x + 1e-3,
            _ => x * (1.0 + (rng.below(200) as f64 - 100.0) / 100.0),
        }),
        Value::Integer(x) => Value::Integer(match rng.below(3) {
            0 => (*x as f64 * factor).round() as i64,
            1 => x + 1,
            _ => (x - 1).max(0),
        }),
        Value::Array(a) if !a.is_empty() => {
            let i = rng.below(a.len());
            let mut a = a.clone();
            a[i] = near_value(rng, &a[i]);
            Value::Array(a)
        }
        other => other.clone(),
    }
}

/// What one mutation did, for the failure report.
pub type Change = String;

/// Mutates `table` once: an unknown key, or at one leaf a value near the old
/// one (with probability `near`) or a bad one.
pub fn mutate(rng: &mut Rng, table: &mut Table, leaves: &[Vec<Seg>], near: f64) -> Change {
    let path = leaves[rng.below(leaves.len())].clone();
    if rng.chance(0.08) {
        // An unknown key next to the chosen one.
        let mut parent = path.clone();
        while matches!(parent.last(), Some(Seg::Index(_))) {
            parent.pop();
        }
        parent.pop();
        let name = if rng.chance(0.5) { "bogus_key".to_string() } else { "k".repeat(1 + rng.below(5000)) };
        let t = if parent.is_empty() { Some(&mut *table) } else { slot(table, &parent).and_then(|v| v.as_table_mut()) };
        if let Some(t) = t {
            t.insert(name.clone(), Value::Integer(1));
        }
        return format!("unknown key {}.{}", dotted(&parent), &name[..name.len().min(20)]);
    }
    let Some(v) = slot(table, &path) else { return "nothing".into() };
    let new = if rng.chance(near) { near_value(rng, v) } else { bad_value(rng, v) };
    let shown = short(&new);
    *v = new;
    format!("{} = {shown}", dotted(&path))
}

/// A value as TOML text, cut for reports.
pub fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        format!("{}... ({} bytes)", &s[..40], s.len())
    } else {
        s
    }
}

/// The text of `table` with, sometimes, one line written twice (a duplicate key or table).
pub fn render(rng: &mut Rng, table: &Table, changes: &mut Vec<Change>) -> String {
    let text = toml::to_string(table).expect("a table of plain values serializes");
    if !rng.chance(0.05) {
        return text;
    }
    let lines: Vec<&str> = text.lines().collect();
    let k = rng.below(lines.len());
    changes.push(format!("line {} written twice: {}", k + 1, &lines[k][..lines[k].len().min(40)]));
    let mut out = String::new();
    for (n, l) in lines.iter().enumerate() {
        out.push_str(l);
        out.push('\n');
        if n == k {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

/// A `--set key=value` argument: a real key (or a made-up one) with a bad or
/// plain value (or no `=`).
pub fn set_arg(rng: &mut Rng, leaves: &[Vec<Seg>]) -> String {
    let key = match rng.below(12) {
        0 => "defense.bogus".to_string(),
        1 => "render.camera_center".to_string(),
        2 => "steps[0]".to_string(),
        3 => "defense..a".to_string(),
        4 => "defense.counts[99]".to_string(),
        5 => "skin.r_target[x]".to_string(),
        _ => dotted(&leaves[rng.below(leaves.len())]),
    };
    let value = match rng.below(8) {
        0 => "[0, 0]".to_string(),
        1 => "traditional".to_string(),
        2 => String::new(),
        3 => "{ a = 1 }".to_string(),
        _ => {
            let v = bad_value(rng, &Value::Float(1.0));
            v.to_string()
        }
    };
    if rng.chance(0.03) {
        key
    } else {
        format!("{key}={value}")
    }
}

/// Flags common to `validate` and `run` in the library's form.
#[derive(Clone, Debug, Default)]
pub struct Flags {
    /// `--set` arguments.
    pub set: Vec<String>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--steps`.
    pub steps: Option<u32>,
    /// `--snapshots`.
    pub snapshots: Option<Vec<u32>>,
    /// `--scale`.
    pub scale: Option<u64>,
}

/// Random flags; `run` flags keep runs short and small (few steps, few agents)
/// and their `--set`s mostly near the values of `table`.
pub fn flags(rng: &mut Rng, table: &Table, leaves: &[Vec<Seg>], for_run: bool) -> Flags {
    let mut f = Flags::default();
    if for_run {
        if rng.chance(0.3) {
            let path = &leaves[rng.below(leaves.len())];
            let mut t = table.clone();
            if let Some(v) = slot(&mut t, path) {
                f.set.push(format!("{}={}", dotted(path), near_value(rng, v)));
            }
        }
    } else {
        for _ in 0..rng.below(3) {
            f.set.push(set_arg(rng, leaves));
        }
    }
    if rng.chance(0.3) {
        let r = rng.next_u64();
        f.seed = Some(*rng.pick(&[0, 1, u64::MAX, 1 << 63, r]));
    }
    f.steps = if for_run {
        Some(1 + rng.below(5) as u32)
    } else if rng.chance(0.3) {
        let r = rng.next_u64() as u32;
        Some(*rng.pick(&[0, 1, 7, 400, u32::MAX, r]))
    } else {
        None
    };
    if rng.chance(0.3) {
        let n = rng.below(5);
        let top = f.steps.unwrap_or(300) as usize + 3;
        f.snapshots = Some((0..n).map(|_| rng.below(top) as u32).collect());
    }
    f.scale = if for_run {
        Some(3 + rng.below(60) as u64)
    } else if rng.chance(0.3) {
        Some(*rng.pick(&[0, 1, 2, 3, 100, 100_000_000, 100_000_001, u64::MAX]))
    } else {
        None
    };
    f
}

impl Flags {
    /// The flags as command-line arguments.
    pub fn args(&self) -> Vec<String> {
        let mut a = Vec::new();
        for s in &self.set {
            a.push("--set".to_string());
            a.push(s.clone());
        }
        if let Some(s) = self.seed {
            a.extend(["--seed".to_string(), s.to_string()]);
        }
        if let Some(s) = self.steps {
            a.extend(["--steps".to_string(), s.to_string()]);
        }
        if let Some(list) = &self.snapshots {
            if !list.is_empty() {
                let l: Vec<String> = list.iter().map(u32::to_string).collect();
                a.extend(["--snapshots".to_string(), l.join(",")]);
            }
        }
        if let Some(n) = self.scale {
            a.extend(["--scale".to_string(), n.to_string()]);
        }
        a
    }
}
