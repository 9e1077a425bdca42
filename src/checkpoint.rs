//! Checkpoints: the whole state of a single run at a step, so that a killed or
//! interrupted run can be continued (`run --resume DIR`) with the same result.
//!
//! `DIR/checkpoint.bin` holds the agents (in their current, possibly
//! renumbered, order), the leaders, the metric accumulators behind DSR, CAIP,
//! TDT and CT, every metrics row so far, the snapshots and frames already
//! written (with the digests of their files), the step index, and the identity of the scenario (a hash of the
//! resolved scenario with what does not change the trajectory left out, and
//! its text) and of the binary. Every float is stored as its bits, so a resumed CPU run continues
//! exactly where the straight run would be. The file is written atomically and
//! ends with a checksum of its content, so a torn or foreign file is refused.
//!
//! Layout (little-endian): the magic `SKSWCKPT`, the format version (u32),
//! then the fields in the order of [`Checkpoint::encode`], then the FNV-1a 64
//! hash of everything before it.

use std::path::{Path, PathBuf};

pub use crate::codec::{fnv1a64, Reader, Truncated, Writer};
use crate::error::{Error, Result};
use crate::metrics::{MetricSpace, MetricsTracker, StepMetrics};
use crate::params::{MAX_CLUSTERS, MAX_THREAT_GROUPS, NUM_CLASSES, THREAT_CLASS};
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders, ThreatLeader};
use glam::Vec2;

/// Name of the checkpoint file in a run's output directory.
pub const FILE: &str = "checkpoint.bin";
const MAGIC: &[u8; 8] = b"SKSWCKPT";
const VERSION: u32 = 4;

/// The state of a single run after `step` steps, in the space of `V` (2-D:
/// the format's bytes as before; 3-D: the same fields with three components
/// per vector, the space named by the embedded scenario's `dim`).
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint<V: MetricSpace = Vec2> {
    /// Steps completed.
    pub step: u32,
    /// [`scenario_identity`] of the run's scenario.
    pub scenario_hash: u64,
    /// The resolved scenario as TOML (what the run was started with).
    pub scenario_toml: String,
    /// `crate_version git_commit` of the binary that wrote it.
    pub binary: String,
    /// Backend that ran the steps (`cpu` or `gpu`).
    pub backend: String,
    /// Agents after `step` steps.
    pub agents: Agents<V>,
    /// Leaders after `step` steps.
    pub leaders: Leaders<V>,
    /// The metric accumulators.
    pub tracker: MetricsTracker<V>,
    /// Every metrics row so far (steps 1..=step).
    pub rows: Vec<StepMetrics>,
    /// Snapshot steps already written.
    pub snapshots_written: Vec<u32>,
    /// Frames already written.
    pub frames_written: usize,
    /// Seconds of stepping so far.
    pub wall_time_s: f64,
    /// The snapshots and frames written so far, as paths relative to the run's
    /// directory with the digests of their bytes ([`crate::ledger::digest`]):
    /// what a resumed run checks before it goes on.
    pub outputs: Vec<(String, String)>,
    /// The constrained network's reductions in flight to the threat analysis
    /// (`network.delay_steps` > 0 only; else empty): the words of
    /// `Engine::report_rings`.
    pub reports: Vec<u8>,
}

/// The identity of the binary (`crate_version git_commit`).
pub fn binary_identity() -> String {
    format!("{} {}", env!("CARGO_PKG_VERSION"), env!("SKINSWARM_GIT_COMMIT"))
}

/// The resolved scenario as TOML with what does not change the trajectory
/// left out (the step count, so a resumed run may go further; the snapshot
/// steps, the rendering, the name and description), and its hash.
pub fn scenario_identity(sc: &Scenario) -> (String, u64) {
    let mut s = sc.clone();
    s.steps = 1;
    s.output = Default::default();
    s.render = Default::default();
    s.name.clear();
    s.description.clear();
    let text = toml::to_string(&s).unwrap_or_default();
    let h = fnv1a64(text.as_bytes());
    (text, h)
}

impl<V: MetricSpace> Checkpoint<V> {
    /// The file's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let per_agent = crate::state::AgentArray::bytes_per_agent::<V>();
        let mut w = Writer(Vec::with_capacity(64 + self.agents.len() * per_agent + self.rows.len() * 80));
        w.0.extend_from_slice(MAGIC);
        w.u32(VERSION);
        w.u32(self.step);
        w.u64(self.scenario_hash);
        w.str(&self.scenario_toml);
        w.str(&self.binary);
        w.str(&self.backend);
        // The agents: the defense count, then the checkpointed arrays of the
        // buffer table in its order (version 2: pos, vel, class, alert,
        // barrier, orig_id, and from version 4 sensed_since; a test keeps the two equal).
        w.u64(self.agents.n_defense as u64);
        self.agents.encode_arrays(&mut w);
        let l = &self.leaders;
        // q_d, p_d, then each threat group's q_r, p_r; each group's waypoint
        // index with its remaining wait in the high word (one group, no wait:
        // the bytes of the one-leader format).
        let mut lv = vec![l.q_d, l.p_d];
        lv.extend(l.threats().iter().flat_map(|t| [t.q, t.p]));
        V::put(&mut w, &lv);
        for t in l.threats() {
            w.u64(t.next_waypoint as u64 | (t.wait as u64) << 32);
        }
        self.tracker.encode(&mut w);
        w.u64(self.rows.len() as u64);
        self.rows.iter().for_each(|r| r.encode(&mut w));
        w.u32s(&self.snapshots_written);
        w.u64(self.frames_written as u64);
        w.f64(self.wall_time_s);
        w.u64(self.outputs.len() as u64);
        for (rel, d) in &self.outputs {
            w.str(rel);
            w.str(d);
        }
        // Several threat groups only (one group: the one-group bytes): the
        // first detections and each row's per-group counts.
        let fd = &self.tracker.first_detected;
        if !fd.is_empty() {
            w.u32(fd.len() as u32);
            fd.iter().for_each(|&f| w.opt_u32(f));
            for r in &self.rows {
                for g in 0..fd.len() {
                    w.u32(r.groups.core[g]);
                    w.u32(r.groups.perceived[g]);
                }
            }
        }
        // The clustered analysis only: its tag, then each row's fronts.
        if self.rows.first().is_some_and(|r| r.n_fronts.is_some()) {
            w.u32(FRONTS_SECTION);
            self.rows.iter().for_each(|r| w.u32(r.n_fronts.unwrap_or(0)));
        }
        // A delayed network only: its tag, then the reports in flight (words).
        if !self.reports.is_empty() {
            w.u32(NETWORK_SECTION);
            w.u32s(
                &self.reports.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>(),
            );
        }
        let h = fnv1a64(&w.0);
        w.u64(h);
        w.0
    }

    /// Parses a checkpoint file's bytes (`path` names it in errors).
    pub fn decode(bytes: &[u8], path: &Path) -> Result<Self> {
        let bad = |why: &str| Error::Checkpoint { path: path.to_path_buf(), message: why.to_string() };
        if bytes.len() < MAGIC.len() + 12 || &bytes[..8] != MAGIC {
            return Err(bad("not a skinswarm checkpoint (bad magic)"));
        }
        let Some((body, tail)) = bytes.split_last_chunk::<8>() else {
            return Err(bad("truncated"));
        };
        if fnv1a64(body) != u64::from_le_bytes(*tail) {
            return Err(bad("the checksum does not match: the file is truncated or damaged"));
        }
        let mut r = Reader::new(body, 8);
        let version = r.u32().map_err(|_| bad("truncated"))?;
        if version != VERSION {
            return Err(bad(&format!("format version {version}; this binary reads version {VERSION}")));
        }
        let ck = Self::decode_fields(&mut r).map_err(|_| bad("truncated or inconsistent fields"))?;
        let dim = toml::from_str::<toml::Table>(&ck.scenario_toml)
            .ok()
            .and_then(|t| t.get("dim").and_then(|d| d.as_integer()))
            .unwrap_or(2);
        if dim != V::DIM as i64 {
            return Err(bad(&format!("it holds a run of dim = {dim}, read as dim = {}", V::DIM)));
        }
        ck.check_fields().map_err(|why| bad(&format!("{why}; the file was damaged or edited")))?;
        Ok(ck)
    }

    /// Checks every decoded field's range before anything runs on it: the
    /// classes (defense first, then the threat groups), the original ids as a
    /// permutation, finite positions, velocities, leaders, accumulators and
    /// metric rows, the rows' steps, the snapshots and the wall time.
    fn check_fields(&self) -> std::result::Result<(), String> {
        let a = &self.agents;
        let n = a.len();
        let n_groups = self.leaders.n_groups as u32;
        for i in 0..n {
            let c = a.class[i];
            let ok = if i < a.n_defense {
                (c as usize) < NUM_CLASSES
            } else {
                (THREAT_CLASS..THREAT_CLASS + n_groups).contains(&c)
            };
            if !ok {
                let allowed = if i < a.n_defense {
                    format!("0 to {} for a defense agent", NUM_CLASSES - 1)
                } else {
                    format!("{THREAT_CLASS} to {} for a threat agent", THREAT_CLASS + n_groups - 1)
                };
                return Err(format!("agent {i} has class {c} (allowed {allowed})"));
            }
            if a.alert[i] > 1 {
                return Err(format!("agent {i} has alert flag {} (allowed 0 or 1)", a.alert[i]));
            }
            if a.barrier[i] as usize > MAX_CLUSTERS {
                return Err(format!("agent {i} has barrier front {} (allowed 0 to {MAX_CLUSTERS})", a.barrier[i]));
            }
            if !(a.pos[i].is_finite() && a.vel[i].is_finite()) {
                return Err(format!("agent {i} has a non-finite position or velocity"));
            }
        }
        let mut seen = vec![false; n];
        for (i, &id) in a.orig_id.iter().enumerate() {
            match seen.get_mut(id as usize) {
                None => return Err(format!("agent {i} has original id {id}, outside 0 to {}", n.saturating_sub(1))),
                Some(true) => return Err(format!("original id {id} appears twice (the ids must be a permutation)")),
                Some(s) => *s = true,
            }
            // Renumbering keeps the defense first: a defense id sits among the defense.
            if (i < a.n_defense) != ((id as usize) < a.n_defense) {
                return Err(format!(
                    "agent {i} has original id {id} on the wrong side of the {} defense agents",
                    a.n_defense
                ));
            }
        }
        let l = &self.leaders;
        let mut lv = vec![l.q_d, l.p_d];
        lv.extend(l.threats().iter().flat_map(|t| [t.q, t.p]));
        if lv.iter().any(|v| !v.is_finite()) {
            return Err("a leader's position or velocity is not finite".into());
        }
        if !self.tracker.is_finite() {
            return Err("a metric accumulator is not finite".into());
        }
        for (k, r) in self.rows.iter().enumerate() {
            if r.step as usize != k + 1 {
                return Err(format!(
                    "metrics row {} says step {} (the rows are steps 1 to {})",
                    k + 1,
                    r.step,
                    self.step
                ));
            }
            if let Some(c) = r.first_non_finite() {
                return Err(format!("metrics row of step {} has a non-finite {c}", r.step));
            }
            row_in_range(r, a.n_defense as u32, (n - a.n_defense) as u32)
                .map_err(|why| format!("metrics row of step {} has {why}", r.step))?;
        }
        if self.tracker.ct.is_some_and(|c| c > self.step) {
            return Err(format!("CT is step {:?}, after the checkpoint's step {}", self.tracker.ct, self.step));
        }
        if !(0.0..=1.0).contains(&self.tracker.max_rho_perception) {
            return Err(format!("max rho_perception is {} (allowed 0 to 1)", self.tracker.max_rho_perception));
        }
        if !(self.wall_time_s.is_finite() && self.wall_time_s >= 0.0) {
            return Err(format!(
                "the wall time is {} (allowed a finite number of seconds, 0 or more)",
                self.wall_time_s
            ));
        }
        let sw = &self.snapshots_written;
        if sw.windows(2).any(|w| w[0] >= w[1]) || sw.last().is_some_and(|&s| s > self.step) {
            return Err(format!("the snapshots written {sw:?} are not increasing steps up to {}", self.step));
        }
        if self.frames_written as u64 > self.step as u64 + 1 {
            return Err(format!("it lists {} frames for {} steps", self.frames_written, self.step));
        }
        self.check_outputs()
    }

    /// The snapshots and frames listed with their digests: one entry per
    /// snapshot written and one per frame written, each a file the run writes
    /// at a step it reached, with a digest of the ledger's form.
    fn check_outputs(&self) -> std::result::Result<(), String> {
        let mut snaps = Vec::new();
        let mut frames = 0usize;
        let mut names = std::collections::BTreeSet::new();
        for (rel, d) in &self.outputs {
            let step = |pre: &str, ext: &str| {
                rel.strip_prefix(pre)?.strip_suffix(ext).filter(|s| s.len() == 6).and_then(|s| s.parse::<u32>().ok())
            };
            let hex = d.strip_prefix("fnv1a64:").filter(|h| h.len() == 16 && h.bytes().all(|b| b.is_ascii_hexdigit()));
            if hex.is_none() {
                return Err(format!("the output {rel} has digest `{d}` (allowed `fnv1a64:` and 16 hex digits)"));
            }
            if !names.insert(rel.as_str()) {
                return Err(format!("the output {rel} is listed twice"));
            }
            match (step("snapshots/step_", ".csv"), step("frames/frame_", ".png")) {
                (Some(s), _) if s <= self.step => snaps.push(s),
                (_, Some(s)) if s <= self.step => frames += 1,
                _ => {
                    return Err(format!(
                        "it lists the output `{rel}` (allowed: snapshots/step_NNNNNN.csv and frames/frame_NNNNNN.png                          of steps 0 to {})",
                        self.step
                    ))
                }
            }
        }
        snaps.sort_unstable();
        if snaps != self.snapshots_written || frames != self.frames_written {
            return Err(format!(
                "it lists {} snapshot and {frames} frame files, but {} snapshots and {} frames written",
                snaps.len(),
                self.snapshots_written.len(),
                self.frames_written
            ));
        }
        Ok(())
    }

    /// Checks the checkpoint's sizes against the scenario it resumes: the
    /// defense and threat counts, the threat groups, their waypoints and the
    /// tracker's per-agent headings.
    fn check_sizes(&self, sc: &Scenario) -> std::result::Result<(), String> {
        let a = &self.agents;
        let (nd, nt) = (sc.n_defense(), sc.n_threat());
        if a.n_defense != nd || a.len() != nd + nt {
            return Err(format!(
                "it holds {} defense and {} threat agents, the scenario has {nd} and {nt}",
                a.n_defense,
                a.len() - a.n_defense
            ));
        }
        let groups = sc.threat_groups();
        if self.leaders.n_groups != groups.len() {
            return Err(format!("it has {} threat groups, the scenario {}", self.leaders.n_groups, groups.len()));
        }
        for (g, (t, p)) in self.leaders.threats().iter().zip(groups).enumerate() {
            if t.next_waypoint > p.waypoints.len() {
                return Err(format!(
                    "threat group {g} heads for waypoint {} of {}",
                    t.next_waypoint,
                    p.waypoints.len()
                ));
            }
        }
        if !self.tracker.fits(nt, groups.len()) {
            return Err(format!("its metric accumulators do not fit {nt} threat agents in {} groups", groups.len()));
        }
        Ok(())
    }

    fn decode_fields(r: &mut Reader<'_>) -> std::result::Result<Self, Truncated> {
        let step = r.u32()?;
        let scenario_hash = r.u64()?;
        let scenario_toml = r.str()?;
        let binary = r.str()?;
        let backend = r.str()?;
        let n_defense = usize::try_from(r.u64()?).map_err(|_| Truncated)?;
        let agents = Agents::decode_arrays(r, n_defense)?;
        let lv = V::get(r)?;
        let n_groups = lv.len().checked_sub(2).map(|n| n / 2).ok_or(Truncated)?;
        if lv.len() % 2 != 0 || n_groups == 0 || n_groups > MAX_THREAT_GROUPS {
            return Err(Truncated);
        }
        let mut threat = [ThreatLeader::default(); MAX_THREAT_GROUPS];
        for (g, t) in threat.iter_mut().take(n_groups).enumerate() {
            let word = r.u64()?;
            let next_waypoint = usize::try_from(word & 0xffff_ffff).map_err(|_| Truncated)?;
            *t = ThreatLeader { q: lv[2 + 2 * g], p: lv[3 + 2 * g], next_waypoint, wait: (word >> 32) as u32 };
        }
        let leaders = Leaders { q_d: lv[0], p_d: lv[1], threat, n_groups };
        let tracker = MetricsTracker::decode(r)?;
        let n_rows = r.len(4)?;
        let rows = (0..n_rows).map(|_| StepMetrics::decode(r)).collect::<std::result::Result<Vec<_>, _>>()?;
        let snapshots_written = r.u32s()?;
        let frames_written = usize::try_from(r.u64()?).map_err(|_| Truncated)?;
        let wall_time_s = r.f64()?;
        let n_outputs = r.len(16)?;
        let outputs = (0..n_outputs).map(|_| Ok((r.str()?, r.str()?))).collect::<std::result::Result<Vec<_>, _>>()?;
        let (mut tracker, mut rows, mut reports) = (tracker, rows, Vec::new());
        // The optional sections: the threat groups' (led by their number, 2 to
        // 4), then the clustered analysis' (led by its tag).
        while !r.at_end() {
            match r.u32()? {
                FRONTS_SECTION => {
                    for row in rows.iter_mut() {
                        row.n_fronts = Some(r.u32()?);
                    }
                }
                NETWORK_SECTION => reports = r.u32s()?.iter().flat_map(|w| w.to_le_bytes()).collect(),
                n => decode_groups(n as usize, r, &mut tracker, &mut rows)?,
            }
        }
        if !r.at_end() || rows.len() != step as usize {
            return Err(Truncated);
        }
        Ok(Checkpoint {
            step,
            scenario_hash,
            scenario_toml,
            binary,
            backend,
            agents,
            leaders,
            tracker,
            rows,
            snapshots_written,
            frames_written,
            wall_time_s,
            outputs,
            reports,
        })
    }

    /// Writes `dir/checkpoint.bin` atomically.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join(FILE);
        crate::output::write_atomic(&path, &self.encode())?;
        Ok(path)
    }

    /// Reads `dir/checkpoint.bin`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(FILE);
        let bytes = crate::infile::read_bytes(&path, u64::MAX / 2)?;
        Self::decode(&bytes, &path)
    }

    /// Refuses to continue `sc` from this checkpoint unless it is the same
    /// scenario (step count aside) and goes at least as far.
    pub fn check_matches(&self, sc: &Scenario, path: &Path) -> Result<()> {
        let bad = |why: String| Error::Checkpoint { path: path.to_path_buf(), message: why };
        // Another scenario first (its sizes differ too, for a reason the user can act on); the
        // same scenario with other sizes is a file that was damaged or edited.
        let (text, h) = scenario_identity(sc);
        if h != self.scenario_hash {
            let first = text
                .lines()
                .zip(self.scenario_toml.lines())
                .find(|(a, b)| a != b)
                .map(|(a, b)| format!(" (first difference: the checkpoint has `{b}`, this run `{a}`)"))
                .unwrap_or_default();
            return Err(bad(format!(
                "it was written for another scenario{first}; resume with the same scenario file, --set and --seed \
                 (only --steps may differ)"
            )));
        }
        self.check_sizes(sc).map_err(|why| bad(format!("{why}; the file was damaged or edited")))?;
        if sc.steps < self.step {
            return Err(bad(format!(
                "it is at step {} but the run asks for {} steps; give --steps {} or more",
                self.step, sc.steps, self.step
            )));
        }
        Ok(())
    }
}

/// Whether a metrics row's fractions are in [0, 1] and its counts within the
/// run's `n_defense` defense and `n_threat` threat agents (a row of a real run always is).
fn row_in_range(r: &StepMetrics, n_defense: u32, n_threat: u32) -> std::result::Result<(), String> {
    let fractions = [
        ("lqi", r.lqi),
        ("lqi_strict", r.lqi_strict),
        ("rho_perception", r.rho_perception),
        ("dsr", r.dsr),
        ("caip", r.caip),
        ("drur", r.drur),
    ];
    if let Some((c, x)) = fractions.iter().find(|(_, x)| !(0.0..=1.0).contains(x)) {
        return Err(format!("{c} = {x} (allowed 0 to 1)"));
    }
    let g = &r.groups;
    let k = g.n_groups as usize;
    let threats = [("n_perceived", r.n_perceived), ("core_intrusion", r.core_intrusion)]
        .into_iter()
        .chain(g.core[..k].iter().map(|&c| ("a group's core_intrusion", c)))
        .chain(g.perceived[..k].iter().map(|&c| ("a group's n_perceived", c)));
    for (c, x) in threats {
        if x > n_threat {
            return Err(format!("{c} = {x} (allowed 0 to the {n_threat} threat agents)"));
        }
    }
    if r.n_barrier > n_defense {
        return Err(format!("n_barrier = {} (allowed 0 to the {n_defense} defense agents)", r.n_barrier));
    }
    if r.tdt < 0.0 {
        return Err(format!("tdt = {} (allowed 0 or more)", r.tdt));
    }
    Ok(())
}

/// The tag of the checkpoint's section of the clustered analysis' per-row
/// fronts (after the threat groups' section, whose first word is 2 to 4).
const FRONTS_SECTION: u32 = 0x4652_4f4e;
/// The tag of the network's section ("NETW").
const NETWORK_SECTION: u32 = 0x4e45_5457;

/// Reads the checkpoint's threat-group section (several groups only): the
/// tracker's first detections and each row's per-group values.
fn decode_groups<V: MetricSpace>(
    n: usize,
    r: &mut Reader<'_>,
    tracker: &mut MetricsTracker<V>,
    rows: &mut [StepMetrics],
) -> std::result::Result<(), Truncated> {
    if !(2..=MAX_THREAT_GROUPS).contains(&n) {
        return Err(Truncated);
    }
    tracker.first_detected = (0..n).map(|_| r.opt_u32()).collect::<std::result::Result<_, _>>()?;
    // Each row's first detections follow from the rows before it.
    let mut first = [None; MAX_THREAT_GROUPS];
    for row in rows.iter_mut() {
        row.groups.n_groups = n as u32;
        for (g, f) in first.iter_mut().enumerate().take(n) {
            row.groups.core[g] = r.u32()?;
            row.groups.perceived[g] = r.u32()?;
            if f.is_none() && row.groups.perceived[g] > 0 {
                *f = Some(row.step);
            }
        }
        row.groups.first_detected = first;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::AgentArray;

    /// The agent arrays a checkpoint of [`VERSION`] holds, in order. The buffer
    /// table decides what is stored (its `checkpoint` rows); a row added to or
    /// taken from them changes the format: change this list with it and raise
    /// [`VERSION`] (files of the old version are then refused by their version
    /// number, with this binary's).
    const ARRAYS: &[&str] = &["pos", "vel", "class", "alert", "barrier", "orig_id", "sensed_since"];

    #[test]
    fn the_format_version_follows_the_checkpointed_arrays() {
        let stored: Vec<&str> = AgentArray::ALL.iter().filter(|a| a.checkpointed()).map(|a| a.name()).collect();
        assert_eq!(
            stored, ARRAYS,
            "the buffer table's checkpointed arrays changed: update checkpoint::ARRAYS and raise checkpoint::VERSION"
        );
        // Version 3 (issue 19) added the digests of the snapshots and frames written;
        // version 4 (issue 22) the agent array sensed_since (and the optional
        // network section).
        assert_eq!(VERSION, 4);
    }
}
