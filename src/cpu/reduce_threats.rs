//! Pass `reduce_threats`: the reductions that feed the threat analysis, of
//! fixed size whatever N (counts and sums). Sums run sequentially in id order
//! in f64, so the result is independent of the thread count.

use glam::{DVec2, Vec2};

use crate::params::OUTER;

/// First reduction: counts and the sum of perceived threat positions.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThreatSums {
    /// `N_p`: number of perceived threats.
    pub n_perceived: u32,
    /// Sum of the perceived threats' positions.
    pub sum_pos: DVec2,
    /// Alerted defense agents.
    pub n_alerted: u32,
    /// Alerted defense agents of the outer class.
    pub n_alerted_outer: u32,
}

/// Second reduction: spread of the perceived threats about their centre `p_c`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpreadSums {
    /// Sum of `|p_j - p_c|`.
    pub sum_dist: f64,
    /// Sum of `|p_j - p_c|^2`.
    pub sum_dist2: f64,
}

/// Counts and position sum over `perceived` threats and `alert`ed defenders.
pub fn reduce_threats(pos: &[Vec2], class: &[u32], alert: &[u32], perceived: &[u32], n_defense: usize) -> ThreatSums {
    let mut s = ThreatSums::default();
    for i in 0..n_defense {
        if alert[i] != 0 {
            s.n_alerted += 1;
            if class[i] as usize == OUTER {
                s.n_alerted_outer += 1;
            }
        }
    }
    for j in n_defense..pos.len() {
        if perceived[j] != 0 {
            s.n_perceived += 1;
            s.sum_pos += pos[j].as_dvec2();
        }
    }
    s
}

/// Distances of the perceived threats to `p_c`.
pub fn reduce_spread(pos: &[Vec2], perceived: &[u32], n_defense: usize, p_c: Vec2) -> SpreadSums {
    let mut s = SpreadSums::default();
    for j in n_defense..pos.len() {
        if perceived[j] != 0 {
            let d = (pos[j] - p_c).length() as f64;
            s.sum_dist += d;
            s.sum_dist2 += d * d;
        }
    }
    s
}
